"""A copy's limb re-solved for an interaction's target: two-bone IK for every copy at once.

The interaction asks for an effector target per copy; the limb reaches it or the nearest point
in reach (:func:`within_reach`), the elbow bends toward :data:`ELBOW_HINT`, and the bones'
rotations follow (:class:`LimbPose`, computed on first access). Metres, copy and world frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.ik import solve_two_bone
from fanfive.pose.body.skeleton import BONE, Skeleton

from .interaction import CopyFrames
from .lazy import lazy

ARM_BONES: dict[str, tuple[str, str, str]] = {
    "right_arm": ("RightUpperArm", "RightLowerArm", "RightHand"),
    "left_arm": ("LeftUpperArm", "LeftLowerArm", "LeftHand"),
}
"""The joints of each limb's two-bone chain: shoulder, elbow, wrist (Unity bone names)."""
ELBOW_HINT = np.array([0.5, -1.0, -0.3])
"""Where a re-solved right elbow points, in the copy's frame (out, down, a little back); the
left arm mirrors x. A high-five elbow hangs below and outside the hand."""


@dataclass(frozen=True)
class ArmRig:
    """Rest-pose quantities of one limb of the performer's skeleton.

    Attributes:
        limb: ``"right_arm"`` or ``"left_arm"``.
        upper, lower: bone lengths, metres.
        rest_upper, rest_lower: (3,) the bones' rest directions (T-pose facing +z).
        rest_side: (3,) the elbow's rest swivel: :data:`ELBOW_HINT` (mirrored for the left arm)
            across the rest arm, so an arm bent toward the hint in the rest direction has no
            twist.
        mirror: (3,) (1, 1, 1) for the right arm, (-1, 1, 1) for the left.
    """

    limb: str
    upper: float
    lower: float
    rest_upper: np.ndarray
    rest_lower: np.ndarray
    rest_side: np.ndarray
    mirror: np.ndarray

    @classmethod
    def of(cls, skeleton: Skeleton, limb: str) -> ArmRig:
        _, elbow, wrist = ARM_BONES[limb]
        o = skeleton.offsets
        mirror = np.array([1.0 if limb == "right_arm" else -1.0, 1.0, 1.0])
        axis = (o[BONE[elbow]] + o[BONE[wrist]]) / np.linalg.norm(o[BONE[elbow]] + o[BONE[wrist]])
        hint = ELBOW_HINT * mirror
        return cls(
            limb,
            skeleton.length(elbow),
            skeleton.length(wrist),
            o[BONE[elbow]],
            o[BONE[wrist]],
            hint - (hint @ axis) * axis,
            mirror,
        )


@dataclass(frozen=True)
class LimbPose:
    """One re-solved limb of every copy.

    ``target_local`` and ``hand_local`` are computed every frame; everything in the world
    frame, the elbows and the bone rotations on first access (elbows by two-bone IK,
    :func:`fanfive.pose.body.ik.solve_two_bone`), so a frame whose outputs need none of them does
    not pay for them.

    Attributes:
        rig: the limb's rest quantities.
        copies: the copies' facing frames this frame.
        shoulder_local: (3,) the chain's root joint (UpperArm) in every copy's frame, metres.
        target_local: (N, 3) effector targets the interaction asked for, copy frames, metres.
        hand_local: (N, 3) where the wrist gets to: the target, or the nearest point in reach.
    """

    rig: ArmRig
    copies: CopyFrames
    shoulder_local: np.ndarray
    target_local: np.ndarray
    hand_local: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.copies.yaw)
        if self.target_local.shape != (n, 3) or self.hand_local.shape != (n, 3):
            raise InputError(f"LimbPose: target_local and hand_local must have shape ({n}, 3)")

    @lazy
    def target(self) -> np.ndarray:
        """(N, 3) effector targets, metres, world frame."""
        return self.copies.to_world(self.target_local)

    @lazy
    def hand(self) -> np.ndarray:
        """(N, 3) where the wrists got to, metres, world frame."""
        return self.copies.to_world(self.hand_local)

    @lazy
    def shoulder(self) -> np.ndarray:
        """(N, 3) shoulder (UpperArm) joints, metres, world frame."""
        return self.copies.to_world(self.shoulder_local)

    @lazy
    def pole(self) -> np.ndarray:
        """(N, 3) directions the elbows bend toward (:data:`ELBOW_HINT`), world frame."""
        return (
            self.copies.to_world(self.shoulder_local + ELBOW_HINT * self.rig.mirror) - self.shoulder
        )

    @lazy
    def elbow(self) -> np.ndarray:
        """(N, 3) elbow (LowerArm) joints, metres, world frame."""
        rig = self.rig
        return solve_two_bone(self.shoulder, self.target, self.pole, rig.upper, rig.lower)[0]

    @lazy
    def positions(self) -> np.ndarray:
        """(N, 3, 3) shoulder, elbow and wrist joints, metres, world frame."""
        return np.stack([self.shoulder, self.elbow, self.hand], axis=1)

    @lazy
    def rotations(self) -> np.ndarray:
        """(N, 2, 4) world rotations (x, y, z, w) of the upper and lower arm bones relative to
        the rest pose (T-pose facing +z), as ``SkeletonPose`` world rotations."""
        # The swivel side: the pole's part across the shoulder-wrist line (defined for a
        # straight arm too), as fanfive.pose.body.ik takes it.
        rig = self.rig
        reach = self.hand - self.shoulder
        along = np.einsum("ij,ij->i", self.pole, reach) / np.einsum("ij,ij->i", reach, reach)
        side = self.pole - along[:, None] * reach
        upper = quat.aligning(rig.rest_upper, rig.rest_side, self.elbow - self.shoulder, side)
        lower = quat.aligning(rig.rest_lower, rig.rest_side, self.hand - self.elbow, side)
        return np.stack([upper, lower], axis=1)


def within_reach(root: np.ndarray, target: np.ndarray, reach: float) -> np.ndarray:
    """Where a two-bone limb from ``root`` ((3,) or (N, 3)) of ``reach`` metres gets to for
    ``target`` (N, 3): the target itself, or the point at ``reach`` on the line toward it
    (a straight limb). A new array."""
    targets = np.ascontiguousarray(target, dtype=float)
    out = np.empty_like(targets)
    roots = np.ascontiguousarray(root, dtype=float).reshape(-1, 3)
    _within_reach(roots, 1 if len(roots) > 1 else 0, targets, float(reach), out)
    return out


@njit(
    types.void(
        types.float64[:, ::1],
        types.intp,
        types.float64[:, ::1],
        types.float64,
        types.float64[:, ::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _within_reach(
    root: np.ndarray, stride: int, target: np.ndarray, reach: float, out: np.ndarray
) -> None:
    """``stride`` 1: row i of ``root`` is target i's; 0: its one row is every target's."""
    r, g, o = root.ravel(), target.ravel(), out.ravel()
    if stride == 0:  # one root (the usual case): a loop numba vectorises
        rx, ry, rz = r[0], r[1], r[2]
        for i in range(target.shape[0]):
            dx, dy, dz = g[3 * i] - rx, g[3 * i + 1] - ry, g[3 * i + 2] - rz
            scale = min(1.0, reach / max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12))
            o[3 * i], o[3 * i + 1], o[3 * i + 2] = rx + dx * scale, ry + dy * scale, rz + dz * scale
        return
    for i in range(target.shape[0]):
        j = 3 * i
        dx, dy, dz = g[j] - r[j], g[j + 1] - r[j + 1], g[j + 2] - r[j + 2]
        scale = min(1.0, reach / max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12))
        o[j], o[j + 1], o[j + 2] = r[j] + dx * scale, r[j + 1] + dy * scale, r[j + 2] + dz * scale
