"""Joint hints: where the pose model sees the shoulders, elbows, hips and knees, per frame.

The six points are the IK's targets; these eight joints, which markers never see, are hints
for it (segment lengths, the swivel of an elbow or knee). Each hint is the position of the joint
a Unity ``HumanBodyBones`` bone starts at, in the fixed order :data:`HINT_BONES`:

==============  ==================  ==================
bone            joint               BlazePose landmark
==============  ==================  ==================
LeftUpperArm    left shoulder       11
RightUpperArm   right shoulder      12
LeftLowerArm    left elbow          13
RightLowerArm   right elbow         14
LeftUpperLeg    left hip            23
RightUpperLeg   right hip           24
LeftLowerLeg    left knee           25
RightLowerLeg   right knee          26
==============  ==================  ==================

"Left" is the performer's own left, as everywhere in fanfive; BlazePose's ``left_*`` landmarks
are the subject's own left too (its image is not mirrored), so no swap is needed — checked on a
real video in the tests. The hips are BlazePose's hip landmarks, which sit near, not at, the
hip joint centres.

A frame's hints are an (8, 3) array of world positions in metres (y up, left-handed, from the
camera frame by :meth:`~fanfive.capture.camera_model.CameraModel.camera_to_world`) with NaN
rows where a joint is not seen, and (8,) confidences (the landmark's visibility; 0 where not
seen). ``fanfive track --method model`` writes them as a CSV beside ``points.csv``
(:func:`joint_hints_path`): header ``t`` then ``<Bone>_x,<Bone>_y,<Bone>_z,<Bone>_confidence``
for each bone in order, one row per row of ``points.csv`` with the same ``t``, unknown values
``nan``; the hints are the per-frame measurements, not filtered.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError
from fanfive.pose.body.joint_hints import HINT_BONES, N_HINTS, HintsTrack

HINT_LANDMARKS: tuple[int, ...] = (11, 12, 13, 14, 23, 24, 25, 26)
"""The BlazePose landmark of each hint, in :data:`HINT_BONES` order."""
_FIELDS = ("x", "y", "z", "confidence")
HINT_COLUMNS: tuple[str, ...] = ("t", *(f"{b}_{f}" for b in HINT_BONES for f in _FIELDS))
JOINTS_SUFFIX = ".joints.csv"


def joint_hints_path(points_path: str | Path) -> Path:
    """Where the joint hints of a points file are written by default: ``points.csv`` ->
    ``points.joints.csv`` beside it."""
    p = Path(points_path)
    return p.with_name(p.stem + JOINTS_SUFFIX)


def _check(positions: np.ndarray, confidence: np.ndarray, what: str) -> None:
    if not np.all((confidence >= 0) & (confidence <= 1)):  # False for NaN too
        raise InputError(f"{what}: confidence must be in [0, 1]")
    if np.any(~np.all(np.isfinite(positions), axis=-1) & (confidence > 0)):
        raise InputError(f"{what}: a joint with NaN position must have confidence 0")


def _as_float(a: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise InputError(f"{what} must have shape {shape}, got {arr.shape}")
    return arr


@dataclass(frozen=True)
class JointHints:
    """The eight joint hints at one time.

    Attributes:
        t: seconds (the frame's, as its six points').
        positions: (8, 3) metres, world frame, :data:`HINT_BONES` order; NaN rows where unseen.
        confidence: (8,) in [0, 1]; 0 where unseen.
    """

    t: float
    positions: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        p = _as_float(self.positions, (N_HINTS, 3), "JointHints.positions")
        c = _as_float(self.confidence, (N_HINTS,), "JointHints.confidence")
        _check(p, c, "JointHints")
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "confidence", c)

    @classmethod
    def unseen(cls, t: float) -> JointHints:
        """No joint seen: NaN with confidence 0."""
        return cls(t, np.full((N_HINTS, 3), np.nan), np.zeros(N_HINTS))


@dataclass(frozen=True)
class JointHintsTrack:
    """Joint hints over time.

    Attributes:
        t: (T,) seconds, non-decreasing.
        positions: (T, 8, 3) metres, world frame, :data:`HINT_BONES` order.
        confidence: (T, 8).
    """

    t: np.ndarray
    positions: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).ravel()
        p = _as_float(self.positions, (t.size, N_HINTS, 3), "JointHintsTrack.positions")
        c = _as_float(self.confidence, (t.size, N_HINTS), "JointHintsTrack.confidence")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise InputError("JointHintsTrack.t must be finite and not decrease")
        _check(p, c, "JointHintsTrack")
        for name, v in (("t", t), ("positions", p), ("confidence", c)):
            object.__setattr__(self, name, v)

    def __len__(self) -> int:
        return int(self.t.size)

    def for_ik(self) -> HintsTrack:
        """The hints as the body solver takes them (rows in this track's order)."""
        return HintsTrack(self.positions, self.confidence)

    def __getitem__(self, i: int) -> JointHints:
        return JointHints(self.t[i], self.positions[i], self.confidence[i])

    @classmethod
    def from_samples(cls, samples: Iterable[JointHints]) -> JointHintsTrack:
        s = list(samples)
        return cls(
            np.array([x.t for x in s], dtype=float),
            np.array([x.positions for x in s], dtype=float).reshape(-1, N_HINTS, 3),
            np.array([x.confidence for x in s], dtype=float).reshape(-1, N_HINTS),
        )


class JointHintsWriter:
    """Writes a joint hints file row by row, flushing each row so nothing is lost on a stop."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(HINT_COLUMNS)
        self._file.flush()

    def write(self, hints: JointHints) -> None:
        values = np.concatenate([hints.positions, hints.confidence[:, None]], axis=1).ravel()
        row = ["nan" if not math.isfinite(v) else f"{v:.9g}" for v in values.tolist()]
        self._csv.writerow([repr(hints.t), *row])
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> JointHintsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_joint_hints_csv(path: str | Path) -> JointHintsTrack:
    """Read a joint hints file; a missing column or a bad value is an :class:`InputError`
    naming the file, the line and the column."""
    path = Path(path)
    rows: list[np.ndarray] = []
    for line_no, fields in rows_by_column(path, HINT_COLUMNS, "joint hints file"):
        values = []
        for column, text in zip(HINT_COLUMNS, fields, strict=True):
            try:
                values.append(float(text))
            except ValueError:
                raise InputError(f"{path}:{line_no}: {column} is not a number: {text!r}") from None
        row = np.array(values)
        joints = row[1:].reshape(N_HINTS, len(_FIELDS))
        try:
            _check(joints[:, :3], joints[:, 3], "joint hints")
        except InputError as exc:
            raise InputError(f"{path}:{line_no}: {exc}") from None
        if not math.isfinite(row[0]) or (rows and row[0] < rows[-1][0]):
            raise InputError(f"{path}:{line_no}: t must be finite and not decrease")
        rows.append(row)
    data = np.array(rows, dtype=float).reshape(-1, len(HINT_COLUMNS))
    per_joint = data[:, 1:].reshape(-1, N_HINTS, len(_FIELDS))
    return JointHintsTrack(data[:, 0], per_joint[:, :, :3], per_joint[:, :, 3])
