"""The participants file: what participants did, recorded or scripted, as samples.

World frame, metres, one row per participant per sample; the participants in a sample are those
present then, so one missing from a later sample has left::

    t,participant,head_x,head_y,head_z,right_hand_x,right_hand_y,right_hand_z[,interaction]

The optional ``interaction`` column names the participant's choice in that sample (one of
:data:`~fanfive.control.participants.table.INTERACTION_KINDS`; empty: the default).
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

from .table import INTERACTION_KINDS, ParticipantsSample, interaction_code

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
INTERACTION_COLUMN = "interaction"
"""The optional column of the participant's chosen interaction."""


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
        return self.samples[k].at(t)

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
    columns = PARTICIPANT_COLUMNS + ((INTERACTION_COLUMN,) if _has_interaction(path) else ())
    rows: list[tuple[float, int, str, list[float]]] = []
    for line_no, fields in rows_by_column(path, columns, "participants file"):
        values = []
        for name, text in zip(PARTICIPANT_COLUMNS, fields[: len(PARTICIPANT_COLUMNS)], strict=True):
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
        kind = fields[-1].strip() if len(fields) > len(PARTICIPANT_COLUMNS) else ""
        code = interaction_code(kind, f"{path}:{line_no}: interaction") if kind else -1
        rows.append((values[0], line_no, pid, [*values[1:], code]))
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
        a = np.array(vals, dtype=float).reshape(-1, 7)
        codes = a[:, 6].astype(np.int8)
        chosen = codes if np.any(codes >= 0) else None
        samples.append(ParticipantsSample(t, tids, a[:, 0:3], a[:, 3:6], interaction=chosen))
        last_ids = tids
    return ParticipantsRecording(tuple(samples))


def _has_interaction(path: Path) -> bool:
    """Whether the file's header has the optional ``interaction`` column (False when the file
    cannot be read: :func:`rows_by_column` then names the problem)."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            header = next(csv.reader(f), [])
    except (OSError, UnicodeDecodeError):
        return False
    return INTERACTION_COLUMN in (name.strip() for name in header)


def participant_rows(t: float, sample: ParticipantsSample) -> Iterator[tuple[object, ...]]:
    """The participants-file rows of ``sample`` stamped ``t``, every number at full precision
    (``repr``: reading it back gives the same floats)."""
    values = np.concatenate([sample.head, sample.right_hand], axis=1).tolist()
    stamp = repr(float(t))
    return ((stamp, pid, *map(repr, v)) for pid, v in zip(sample.ids, values, strict=True))


def write_participants_csv(path: str | Path, samples: Sequence[ParticipantsSample]) -> None:
    """Write samples as a participants file (the format :func:`read_participants_csv` reads),
    with the ``interaction`` column when a sample has a choice."""
    chosen = any(s.interaction is not None for s in samples)
    with Path(path).open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PARTICIPANT_COLUMNS + ((INTERACTION_COLUMN,) if chosen else ()))
        for s in samples:
            rows = participant_rows(s.t, s)
            if not chosen:
                w.writerows(rows)
                continue
            codes = s.interaction if s.interaction is not None else np.full(len(s.ids), -1)
            kinds = [INTERACTION_KINDS[c] if c >= 0 else "" for c in codes.tolist()]
            w.writerows((*r, k) for r, k in zip(rows, kinds, strict=True))
