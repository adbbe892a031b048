"""The performer's calibration in a live recording: ``calibration.json`` beside the video.

A show writes its calibration into its recording folder once it is frozen (or, started from a
saved one with ``--calibration``, that one at the start), in the format of
:mod:`fanfive.pose.body.calibration_file`: a restarted show reuses it with ``--calibration
DIR/calibration.json``, and :func:`replay_calibration` gives replay the one the show used from
its first frame, so replay stays bit-exact.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fanfive.pose.body.body_calibration import BodyCalibration
from fanfive.pose.body.calibration_file import read_calibration, write_calibration

from .session import SessionSettings

log = logging.getLogger(__name__)

CALIBRATION_FILE = "calibration.json"


def calibration_writer(record_dir: str | Path) -> Callable[[BodyCalibration], None]:
    """A pipeline's ``on_calibrated``: writes the calibration into the recording folder; a
    failed write is one warning (the show goes on, as with any recording file)."""
    path = Path(record_dir) / CALIBRATION_FILE

    def write(calibration: BodyCalibration) -> None:
        try:
            write_calibration(path, calibration, "recording")
        except Exception as exc:  # a full disk must not stop the show
            log.warning("recording: cannot write %s (%s)", path, exc)

    return write


def replay_calibration(record_dir: str | Path, settings: SessionSettings) -> BodyCalibration | None:
    """The calibration replay starts with: the recorded copy when the show itself started from
    a saved one, else None (replay calibrates from the same frames as the show did)."""
    if not settings.calibration:
        return None
    recorded = Path(record_dir) / CALIBRATION_FILE
    return read_calibration(recorded if recorded.is_file() else settings.calibration)


def check_replayed(record_dir: str | Path, calibration: BodyCalibration | None) -> None:
    """Warn when replay's calibration is not the one the show recorded."""
    recorded = Path(record_dir) / CALIBRATION_FILE
    if calibration is None or not recorded.is_file():
        return
    if not np.array_equal(
        read_calibration(recorded).skeleton.offsets, calibration.skeleton.offsets
    ):
        log.warning("replay: the skeleton differs from the recording's %s", CALIBRATION_FILE)
