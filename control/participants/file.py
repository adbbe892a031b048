"""The participants file: what participants did, recorded or scripted, as samples.

World frame, metres, one row per participant per sample; the participants in a sample are those
present then, so one missing from a later sample has left::

    t,participant,head_x,head_y,head_z,right_hand_x,right_hand_y,right_hand_z
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError

from .table import ParticipantsSample

PARTICIPANT_COLUMNS: tuple[str, ...] = (
    "t",
    "participant",
    "head_x",
    "head_y",
    "head_z",
    "right_hand_x",
    "right_hand_y",
    "right_hand_z",
)


@dataclass(frozen=True)
class ParticipantsRecording:
    """A participants file in memory: the samples in time order, each a
    :class:`ParticipantsSample`; consecutive samples with the same ids share one ``ids`` tuple."""

    samples: tuple[ParticipantsSample, ...]
    times: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        times = np.array([s.t for s in self.samples], dtype=float)
        if np.any(np.diff(times) <= 0):
            raise InputError("ParticipantsRecording: sample times must increase")
        object.__setattr__(self, "times", times)

    def sample(self, t: float) -> ParticipantsSample:
        """The latest sample at or before ``t`` (nobody before the first one), re-stamped ``t``."""
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        if k < 0:
            return ParticipantsSample.empty(t)
        s = self.samples[k]
        return ParticipantsSample(t, s.ids, s.head, s.right_hand)

    @property
    def ids(self) -> tuple[str, ...]:
        """Every participant id in the file, in order of first appearance."""
        seen: dict[str, None] = {}
        for s in self.samples:
            seen.update(dict.fromkeys(s.ids))
        return tuple(seen)


def read_participants_csv(path: str | Path) -> ParticipantsRecording:
    """Read a participants file (see the module docstring).

    Rows may come in any order (by time, by participant ...). Raises :class:`InputError` with
    one line naming the file, line and field for a missing file, a missing column, a malformed
    or non-finite number, an empty id, or a participant twice at one time.
    """
    path = Path(path)
    rows: list[tuple[float, int, str, list[float]]] = []
    for line_no, fields in rows_by_column(path, PARTICIPANT_COLUMNS, "participants file"):
        values = []
        for name, text in zip(PARTICIPANT_COLUMNS, fields, strict=True):
            if name == "participant":
                continue
            try:
                v = float(text)
            except ValueError:
                raise InputError(f"{path}:{line_no}: {name} is not a number: {text!r}") from None
            if not math.isfinite(v):
                raise InputError(f"{path}:{line_no}: {name} must be finite, got {text!r}")
            values.append(v)
        pid = fields[PARTICIPANT_COLUMNS.index("participant")].strip()
        if not pid:
            raise InputError(f"{path}:{line_no}: participant id is empty")
        rows.append((values[0], line_no, pid, values[1:]))
    # Any row order is valid (grouped by participant, by time ...): samples are the rows of
    # each time, in file order within it.
    rows.sort(key=lambda row: (row[0], row[1]))
    groups: list[tuple[float, list[str], list[list[float]]]] = []
    for t, line_no, pid, xyz in rows:
        if not groups or t > groups[-1][0]:
            groups.append((t, [], []))
        if pid in groups[-1][1]:
            raise InputError(f"{path}:{line_no}: participant {pid!r} twice at t={t}")
        groups[-1][1].append(pid)
        groups[-1][2].append(xyz)
    samples = []
    last_ids: tuple[str, ...] = ()
    for t, ids, vals in groups:
        tids = tuple(ids)
        if tids == last_ids:
            tids = last_ids
        a = np.array(vals, dtype=float).reshape(-1, 6)
        samples.append(ParticipantsSample(t, tids, a[:, 0:3], a[:, 3:6]))
        last_ids = tids
    return ParticipantsRecording(tuple(samples))


def participant_rows(t: float, sample: ParticipantsSample) -> Iterator[tuple[object, ...]]:
    """The participants-file rows of ``sample`` stamped ``t``, every number at full precision
    (``repr``: reading it back gives the same floats)."""
    values = np.concatenate([sample.head, sample.right_hand], axis=1).tolist()
    stamp = repr(float(t))
    return ((stamp, pid, *map(repr, v)) for pid, v in zip(sample.ids, values, strict=True))


def write_participants_csv(path: str | Path, samples: Sequence[ParticipantsSample]) -> None:
    """Write samples as a participants file (the format :func:`read_participants_csv` reads)."""
    with Path(path).open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PARTICIPANT_COLUMNS)
        for s in samples:
            w.writerows(participant_rows(s.t, s))
