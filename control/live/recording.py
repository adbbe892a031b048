"""Loss-free recording of a live session, and reading it back for ``fanfive replay``.

A recording directory holds:

* ``video.mkv`` — every captured frame, lossless (HuffYUV in Matroska: a file cut short by a
  crash stays readable up to its last whole frame, and replay sees exactly the pixels the live
  session saw); ``video.timestamps.csv`` (``frame,t``) with each frame's own time in seconds;
* ``camera.yaml`` — the camera model;
* ``session.toml`` — the settings the session ran with;
* ``processed.csv`` — ``frame,clock``: which frames the live pipeline processed (a slow stage
  skips stale frames) and the session clock (seconds) at which it took them;
* ``messages.csv`` — ``clock,address,args``: every participant message as received (args as
  JSON);
* ``participants.csv`` — the participants each processed frame saw, in the participants-file
  format (``t`` is the session clock of that frame), so replay gives the controller exactly
  what the live session gave it;
* ``points.csv`` — the six points the live pipeline produced, one row per processed frame.

Every file is flushed as it is written; the capture thread writes the video, so a crash of a
later stage loses nothing captured.
"""

from __future__ import annotations

import csv
import json
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsWriter, SixPoints
from fanfive.control.participants.file import PARTICIPANT_COLUMNS, participant_rows
from fanfive.control.participants.table import ParticipantsSample

VIDEO_NAME = "video.mkv"
_FOURCC = "HFYU"


class _FlushedCsv:
    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self._file = path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._lock = threading.Lock()
        self.row(header)

    def row(self, values: Sequence[object]) -> None:
        with self._lock:
            self._csv.writerow(values)
            self._file.flush()

    def rows(self, rows: Iterable[Sequence[object]]) -> None:
        with self._lock:
            self._csv.writerows(rows)
            self._file.flush()

    def close(self) -> None:
        with self._lock:
            self._file.close()


class SessionRecorder:
    """Writes a recording directory as the session runs (see the module docstring)."""

    def __init__(self, out_dir: str | Path, camera: CameraModel, settings_toml: str) -> None:
        self.dir = Path(out_dir)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--record {out_dir}: cannot create ({exc.strerror})") from None
        camera.save(self.dir / "camera.yaml")
        (self.dir / "session.toml").write_text(settings_toml)
        w, h = camera.image_size
        self._video = cv2.VideoWriter(
            str(self.dir / VIDEO_NAME), cv2.VideoWriter.fourcc(*_FOURCC), 30.0, (w, h)
        )
        if not self._video.isOpened():
            raise InputError(f"--record {out_dir}: cannot write a {_FOURCC} video there")
        self._stamps = _FlushedCsv(self.dir / "video.timestamps.csv", ("frame", "t"))
        self._processed = _FlushedCsv(self.dir / "processed.csv", ("frame", "clock"))
        self._messages = _FlushedCsv(self.dir / "messages.csv", ("clock", "address", "args"))
        self._participants = _FlushedCsv(self.dir / "participants.csv", PARTICIPANT_COLUMNS)
        self._points = PointsWriter(self.dir / "points.csv")
        self._lock = threading.Lock()
        self.frames = 0
        self._closed = False

    def next_number(self) -> int:
        """The number the next recorded frame gets (frames are recorded in capture order)."""
        return self.frames

    def frame(self, frame: Frame, number: int | None = None) -> None:
        """Record a captured frame as frame ``number`` (default: the next one)."""
        with self._lock:
            if self._closed:
                return
            if number is not None and number != self.frames:
                raise ValueError(f"recording: frame {number} out of order (next is {self.frames})")
            self._video.write(frame.image)
            number = self.frames
            self.frames += 1
        self._stamps.row((number, repr(frame.t)))

    def processed(
        self,
        number: int,
        clock: float,
        points: SixPoints,
        participants: ParticipantsSample | None,
    ) -> None:
        """The live pipeline took recorded frame ``number`` at session ``clock`` seconds, saw
        ``participants`` and produced ``points``."""
        if participants is not None and len(participants.ids):
            self._participants.rows(participant_rows(clock, participants))
        self._processed.row((number, repr(clock)))
        self._points.write(points)

    def message(self, clock: float, address: str, args: Sequence[object]) -> None:
        """A participant message received at session ``clock`` seconds."""
        self._messages.row((repr(clock), address, json.dumps(list(args), allow_nan=True)))

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._video.release()
        for f in (self._stamps, self._processed, self._messages, self._participants, self._points):
            f.close()


@dataclass(frozen=True)
class Recording:
    """A recording directory read back."""

    dir: Path
    processed_frames: np.ndarray  # (K,) recorded frame numbers the live pipeline processed
    processed_clock: np.ndarray  # (K,) session clock at which it took each

    @property
    def video(self) -> Path:
        return self.dir / VIDEO_NAME

    @property
    def settings_toml(self) -> Path:
        return self.dir / "session.toml"


def read_recording(path: str | Path) -> Recording:
    """Read a recording directory; a missing or malformed file is named in the error."""
    d = Path(path)
    for name in (VIDEO_NAME, "video.timestamps.csv", "camera.yaml", "processed.csv"):
        if not (d / name).is_file():
            raise InputError(f"{d}: not a fanfive recording (no {name})")
    frames, clocks = [], []
    processed = d / "processed.csv"
    for line_no, (frame, clock) in rows_by_column(processed, ("frame", "clock"), "frames file"):
        try:
            frames.append(int(frame))
            clocks.append(float(clock))
        except ValueError:
            raise InputError(f"{processed}:{line_no}: malformed row") from None
    return Recording(d, np.array(frames, dtype=int), np.array(clocks))
