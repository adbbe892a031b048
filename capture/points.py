"""The six tracked points: their names, one sample (:class:`SixPoints`), a time series
(:class:`PointsTrack`) and the points file ``points.csv`` every stage reads and writes.

The six points, always in this order: ``head, left_hand, right_hand, waist, left_foot,
right_foot``; "left" is the performer's own left. Positions are metres in the world frame
(y up, left-handed, floor at y = 0); rotations are quaternions (x, y, z, w) mapping the
point's own axes to world axes. A point not seen is NaN with confidence 0.

They live in ``capture`` because the ground-truth renderer produces them too, and imports only
point downward.

Points file: a header ``t`` then, for each point P in order,
``P_x,P_y,P_z,P_qx,P_qy,P_qz,P_qw,P_conf``; one row per sample; unknown values are ``nan``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .csv_columns import rows_by_column
from .errors import InputError

POINT_NAMES: tuple[str, ...] = (
    "head",
    "left_hand",
    "right_hand",
    "waist",
    "left_foot",
    "right_foot",
)
HEAD, LEFT_HAND, RIGHT_HAND, WAIST, LEFT_FOOT, RIGHT_FOOT = range(6)
N_POINTS = len(POINT_NAMES)
_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw", "conf")
POINTS_COLUMNS: tuple[str, ...] = (
    "t",
    *tuple(f"{name}_{f}" for name in POINT_NAMES for f in _FIELDS),
)


def _as_float(a: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise InputError(f"{what} must have shape {shape}, got {arr.shape}")
    return arr


def _check_missing(positions: np.ndarray, confidence: np.ndarray, what: str) -> None:
    if np.any(~np.isfinite(confidence)) or np.any((confidence < 0) | (confidence > 1)):
        raise InputError(f"{what}: confidence must be in [0, 1]")
    seen = np.all(np.isfinite(positions), axis=-1)
    if np.any(~seen & (confidence > 0)):
        raise InputError(f"{what}: a point with NaN position must have confidence 0")


def _check_sample(positions: np.ndarray, confidence: np.ndarray) -> None:
    """:func:`_check_missing` for one sample's six points, in plain floats: it runs every frame,
    where numpy's fixed cost per call would be most of the time."""
    conf = confidence.tolist()
    for c in conf:
        if not 0.0 <= c <= 1.0:  # False for NaN too
            raise InputError("SixPoints: confidence must be in [0, 1]")
    isfinite = math.isfinite
    for (x, y, z), c in zip(positions.tolist(), conf, strict=True):
        if c > 0.0 and not (isfinite(x) and isfinite(y) and isfinite(z)):
            raise InputError("SixPoints: a point with NaN position must have confidence 0")


@dataclass(frozen=True)
class SixPoints:
    """The six points at one time.

    Attributes:
        t: seconds.
        positions: (6, 3) metres, world frame; NaN rows for points not seen.
        rotations: (6, 4) quaternions (x, y, z, w), world frame; NaN where unknown.
        confidence: (6,) in [0, 1]; 0 for points not seen.
    """

    t: float
    positions: np.ndarray
    rotations: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(self.t))
        p = _as_float(self.positions, (N_POINTS, 3), "SixPoints.positions")
        q = _as_float(self.rotations, (N_POINTS, 4), "SixPoints.rotations")
        c = _as_float(self.confidence, (N_POINTS,), "SixPoints.confidence")
        _check_sample(p, c)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "rotations", q)
        object.__setattr__(self, "confidence", c)

    @classmethod
    def unseen(cls, t: float) -> SixPoints:
        """All six points missing: NaN with confidence 0."""
        return cls(t, np.full((6, 3), np.nan), np.full((6, 4), np.nan), np.zeros(6))


@dataclass(frozen=True)
class PointsTrack:
    """The six points over time.

    Attributes:
        t: (T,) seconds, non-decreasing.
        positions: (T, 6, 3) metres, world frame.
        rotations: (T, 6, 4) quaternions (x, y, z, w).
        confidence: (T, 6).
    """

    t: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).ravel()
        n = t.size
        p = _as_float(self.positions, (n, N_POINTS, 3), "PointsTrack.positions")
        q = _as_float(self.rotations, (n, N_POINTS, 4), "PointsTrack.rotations")
        c = _as_float(self.confidence, (n, N_POINTS), "PointsTrack.confidence")
        if not np.all(np.isfinite(t)):
            raise InputError("PointsTrack.t must be finite")
        if np.any(np.diff(t) < 0):
            raise InputError("PointsTrack.t must not decrease")
        _check_missing(p, c, "PointsTrack")
        for name, v in (("t", t), ("positions", p), ("rotations", q), ("confidence", c)):
            object.__setattr__(self, name, v)

    def __len__(self) -> int:
        return int(self.t.size)

    def __getitem__(self, i: int) -> SixPoints:
        return SixPoints(self.t[i], self.positions[i], self.rotations[i], self.confidence[i])

    @classmethod
    def from_samples(cls, samples: Iterable[SixPoints]) -> PointsTrack:
        s = list(samples)
        if not s:
            return cls(np.zeros(0), np.zeros((0, 6, 3)), np.zeros((0, 6, 4)), np.zeros((0, 6)))
        return cls(
            np.array([x.t for x in s]),
            np.stack([x.positions for x in s]),
            np.stack([x.rotations for x in s]),
            np.stack([x.confidence for x in s]),
        )


def _row(sample: SixPoints) -> list[str]:
    vals = np.concatenate(
        [sample.positions, sample.rotations, sample.confidence[:, None]], axis=1
    ).ravel()
    return [repr(sample.t)] + ["nan" if not math.isfinite(v) else f"{v:.9g}" for v in vals]


class PointsWriter:
    """Writes a points file row by row, flushing each row so nothing is lost on a stop."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(POINTS_COLUMNS)
        self._file.flush()

    def write(self, sample: SixPoints) -> None:
        self._csv.writerow(_row(sample))
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> PointsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_points_csv(path: str | Path, track: PointsTrack) -> None:
    """Write a whole track as a points file."""
    with PointsWriter(path) as w:
        for i in range(len(track)):
            w.write(track[i])


def read_points_csv(path: str | Path) -> PointsTrack:
    """Read a points file; a missing column or a bad value is an :class:`InputError` naming the
    file, the line and the column."""
    path = Path(path)
    rows, lines = [], []
    for line_no, fields in rows_by_column(path, POINTS_COLUMNS, "points file"):
        values = []
        for column, text in zip(POINTS_COLUMNS, fields, strict=True):
            try:
                values.append(float(text))
            except ValueError:
                raise InputError(f"{path}:{line_no}: {column} is not a number: {text!r}") from None
        rows.append(values)
        lines.append(line_no)
    data = np.array(rows, dtype=float).reshape(-1, len(POINTS_COLUMNS))
    _check_rows(path, data, lines)
    per_point = data[:, 1:].reshape(-1, N_POINTS, len(_FIELDS))
    return PointsTrack(data[:, 0], per_point[:, :, 0:3], per_point[:, :, 3:7], per_point[:, :, 7])


def _check_rows(path: Path, data: np.ndarray, lines: list[int]) -> None:
    """The file-level form of :class:`PointsTrack`'s checks: the first bad line and column."""
    t = data[:, 0]
    conf = data[:, 1:].reshape(-1, N_POINTS, len(_FIELDS))[:, :, 7]
    lost = np.isnan(data[:, 1:].reshape(-1, N_POINTS, len(_FIELDS))[:, :, 0:3]).any(axis=2)
    if not np.isfinite(t).all():
        r = int(np.argmax(~np.isfinite(t)))
        raise InputError(f"{path}:{lines[r]}: t must be finite, got {t[r]}")
    if (np.diff(t) < 0).any():
        r = int(np.argmax(np.diff(t) < 0)) + 1
        raise InputError(f"{path}:{lines[r]}: t goes backwards ({t[r]} after {t[r - 1]})")
    bad_conf = ~((conf >= 0) & (conf <= 1))
    if bad_conf.any():
        row, k = (int(i) for i in np.unravel_index(int(np.argmax(bad_conf)), bad_conf.shape))
        raise InputError(f"{path}:{lines[row]}: {POINT_NAMES[k]}_conf must be 0 to 1")
    unseen_but_sure = lost & (conf != 0)
    if unseen_but_sure.any():
        r, k = (int(i) for i in np.unravel_index(int(np.argmax(unseen_but_sure)), lost.shape))
        raise InputError(
            f"{path}:{lines[r]}: {POINT_NAMES[k]} has no position but {POINT_NAMES[k]}_conf is "
            f"{conf[r, k]:g} (an unseen point has confidence 0)"
        )
