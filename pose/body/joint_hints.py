"""Joint hints: where a pose model sees the shoulders, elbows, hips and knees.

The six points stay the IK's targets; hints only say which way each elbow and knee points (the
limb's swivel, :mod:`fanfive.pose.body.ik`), which way the chest and, without the waist's
rotation, the pelvis face (the line through the shoulders' hints, the hips'), and, over a
calibration, how long the segments are and where the shoulders and hips sit
(:mod:`fanfive.pose.body.calibration`).

Per frame: positions (8, 3) metres, world frame, NaN where not seen, and confidences (8,) in
0..1 (0 where not seen), in :data:`HINT_BONES` order: each bone's origin joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError

from .skeleton import BONE

HINT_BONES: tuple[str, ...] = (
    "LeftUpperArm",
    "RightUpperArm",
    "LeftLowerArm",
    "RightLowerArm",
    "LeftUpperLeg",
    "RightUpperLeg",
    "LeftLowerLeg",
    "RightLowerLeg",
)
"""The bones whose origins are hinted: shoulders, elbows, hips, knees (Unity names)."""
N_HINTS = len(HINT_BONES)
HINT_BONE_INDEX = np.array([BONE[b] for b in HINT_BONES])
"""Each hint's bone index in :data:`fanfive.pose.body.skeleton.BONE_NAMES`."""
MID_HINTS = np.array([2, 3, 6, 7])
"""The hint of each limb's middle joint (left elbow, right elbow, left knee, right knee), in
the IK's limb order (left arm, right arm, left leg, right leg)."""
SHOULDER_HINTS = np.array([0, 1])
"""The shoulders' hints (left, right): which way the chest faces (the IK's twist of it) ..."""
HIP_HINTS = np.array([4, 5])
"""... and the hips' (left, right): which way the pelvis faces, when the waist's rotation is
not known."""
MIN_CONFIDENCE = 0.5
"""A hint below this confidence is not used (BlazePose's own visibility threshold)."""


@dataclass(frozen=True)
class HintsTrack:
    """Joint hints over time.

    Attributes:
        positions: (T, 8, 3) metres, world frame, NaN where not seen.
        confidence: (T, 8) in 0..1, 0 where not seen.
    """

    positions: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=float)
        c = np.asarray(self.confidence, dtype=float)
        if p.ndim != 3 or p.shape[1:] != (N_HINTS, 3) or c.shape != p.shape[:2]:
            raise InputError(f"joint hints must be (T, {N_HINTS}, 3), confidences (T, {N_HINTS})")
        if np.any(~np.isfinite(c)) or np.any((c < 0) | (c > 1)):
            raise InputError("joint hints: confidence must be in [0, 1]")
        if np.any(~np.all(np.isfinite(p), axis=-1) & (c > 0)):
            raise InputError("joint hints: a hint with NaN position must have confidence 0")
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "confidence", c)

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def usable(self) -> np.ndarray:
        """(T, 8) hints seen with at least :data:`MIN_CONFIDENCE`."""
        return self.confidence >= MIN_CONFIDENCE

    def usable_positions(self) -> np.ndarray:
        """(T, 8, 3) the positions of the usable hints (:meth:`usable`), NaN elsewhere: what
        the IK takes."""
        return np.where(self.usable()[..., None], self.positions, np.nan)

    def frames(self, index: np.ndarray | slice) -> HintsTrack:
        """The hints of the selected frames."""
        return HintsTrack(self.positions[index], self.confidence[index])
