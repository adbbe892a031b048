"""The humanoid skeleton: Unity ``HumanBodyBones`` names, rest offsets, forward kinematics.

Rest pose: a T-pose standing on the floor, facing world +z (Unity's forward), so the
performer's left hand is at -x and right hand at +x; every bone's local rotation is the
identity there (as in a normalised VRM model). A bone's local rotation turns its rest offset
frame: world rotation ``G[j] = G[parent] * L[j]``, joint position
``p[j] = p[parent] + G[parent] · offset[j]``. Offsets are metres in the world frame
(y up, left-handed).

The six tracked points are joints of this skeleton: ``head`` is the Head joint (the top of the
neck, where the skull turns), the hands are the Hand joints (wrists), ``waist`` is the Hips joint
and the feet are the Foot joints (ankles). A point's rotation, when known, is the world rotation
of that bone relative to its rest orientation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fanfive.capture.errors import InputError

from . import quaternion as quat

BONE_NAMES: tuple[str, ...] = (
    "Hips",
    "Spine",
    "Chest",
    "UpperChest",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightShoulder",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToes",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToes",
)
BONE = {name: i for i, name in enumerate(BONE_NAMES)}
N_BONES = len(BONE_NAMES)
POINT_BONES: tuple[int, ...] = tuple(
    BONE[b] for b in ("Head", "LeftHand", "RightHand", "Hips", "LeftFoot", "RightFoot")
)
"""The bone of each of the six points, in ``fanfive.capture.points.POINT_NAMES`` order."""
PARENTS: tuple[int, ...] = (
    -1,
    0,
    1,
    2,
    3,
    4,
    3,
    6,
    7,
    8,
    3,
    10,
    11,
    12,
    0,
    14,
    15,
    16,
    0,
    18,
    19,
    20,
)
"""Parent index of each bone; the root (Hips) has -1. Parents come before children."""

# Joints above the hips, as fractions of body height (standing, T-pose): Drillis & Contini
# (1966) segment proportions as tabulated by Winter, "Biomechanics and Motor Control of Human
# Movement" (2009), fig. 4.1, rounded and adjusted so the fingertip span is about the height.
_TEMPLATE_FRACTIONS: dict[str, tuple[float, float, float]] = {
    "Hips": (0.0, 0.55, 0.0),
    "Spine": (0.0, 0.59, -0.005),
    "Chest": (0.0, 0.655, -0.005),
    "UpperChest": (0.0, 0.72, -0.01),
    "Neck": (0.0, 0.83, -0.01),
    "Head": (0.0, 0.875, 0.0),
    "LeftShoulder": (-0.02, 0.805, -0.005),
    "LeftUpperArm": (-0.115, 0.815, -0.01),
    "LeftLowerArm": (-0.28, 0.815, -0.01),
    "LeftHand": (-0.42, 0.815, -0.01),
    "LeftUpperLeg": (-0.055, 0.51, 0.0),
    "LeftLowerLeg": (-0.055, 0.285, 0.0),
    "LeftFoot": (-0.055, 0.039, 0.0),
    "LeftToes": (-0.055, 0.005, 0.10),
}


def _mirror(name: str) -> str:
    return name.replace("Left", "Right")


def _template_positions(height: float) -> np.ndarray:
    positions = np.zeros((N_BONES, 3))
    for name, (x, y, z) in _TEMPLATE_FRACTIONS.items():
        positions[BONE[name]] = (x * height, y * height, z * height)
        if name.startswith("Left"):
            positions[BONE[_mirror(name)]] = (-x * height, y * height, z * height)
    return positions


def _ancestors() -> np.ndarray:
    """(J, J) matrix: ``A[j, k] = 1`` when bone k is j itself or an ancestor of j (not root)."""
    a = np.zeros((N_BONES, N_BONES))
    for j in range(N_BONES):
        k = j
        while k > 0:
            a[j, k] = 1.0
            k = PARENTS[k]
    return a


_ANCESTORS = _ancestors()
_PARENT_OR_SELF = np.array([max(p, 0) for p in PARENTS])


@dataclass(frozen=True)
class Skeleton:
    """Bone rest offsets of one performer.

    Attributes:
        offsets: (J, 3) metres, world frame, rest pose facing +z: each joint relative to its
            parent; row 0 is the Hips joint's rest position above the floor origin.
    """

    offsets: np.ndarray

    def __post_init__(self) -> None:
        o = np.asarray(self.offsets, dtype=float)
        if o.shape != (N_BONES, 3) or not np.all(np.isfinite(o)):
            raise InputError(f"Skeleton.offsets must be finite with shape ({N_BONES}, 3)")
        o = o.copy()
        o.flags.writeable = False
        object.__setattr__(self, "offsets", o)

    @classmethod
    def from_height(cls, height: float) -> Skeleton:
        """Average adult proportions scaled to ``height`` (metres, floor to top of head)."""
        if not (0.5 <= height <= 2.5):
            raise InputError(f"--height {height} m: expected a person's height in 0.5..2.5 m")
        return cls.from_rest_positions(_template_positions(height))

    @classmethod
    def from_rest_positions(cls, positions: np.ndarray) -> Skeleton:
        """Skeleton whose rest pose has joints at ``positions`` (J, 3): T-pose facing +z."""
        p = np.asarray(positions, dtype=float)
        if p.shape != (N_BONES, 3):
            raise InputError(f"rest positions must have shape ({N_BONES}, 3), got {p.shape}")
        offsets = p - p[_PARENT_OR_SELF]
        offsets[0] = p[0]
        return cls(offsets)

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions of the rest pose, metres."""
        return self.offsets[0] + _ANCESTORS @ self.offsets

    def length(self, bone: str) -> float:
        """Distance from ``bone``'s joint to its parent's joint, metres."""
        return float(np.linalg.norm(self.offsets[BONE[bone]]))

    @property
    def height(self) -> float:
        """Approximate standing height: Head joint height over the template's head fraction."""
        return float(self.rest_positions()[BONE["Head"], 1] / _TEMPLATE_FRACTIONS["Head"][1])

    def forward_kinematics(
        self, root_position: np.ndarray, world_rotations: np.ndarray
    ) -> np.ndarray:
        """Joint positions (..., J, 3) from the root position (..., 3) and every bone's world
        rotation (..., J, 4); vectorised over leading axes."""
        q = np.asarray(world_rotations, dtype=float)
        lead = q.shape[:-2]
        roots = np.broadcast_to(np.asarray(root_position, dtype=float), (*lead, 3))
        joints = np.empty((*lead, N_BONES, 3))
        _forward_kinematics(
            np.ascontiguousarray(roots.reshape(-1, 3)),
            np.ascontiguousarray(q.reshape(-1, N_BONES, 4)),
            self.offsets,
            _PARENT_OR_SELF,
            joints.reshape(-1, N_BONES, 3),
        )
        return joints

    def world_rotations(self, local_rotations: np.ndarray) -> np.ndarray:
        """World rotations (..., J, 4) from local rotations (..., J, 4), one compiled pass (an
        edge's frame spent 1.4 ms of CPU on them for its one performer pose as a product a
        bone in numpy, 0.5 ms as one a generation of bones)."""
        local = np.asarray(local_rotations, dtype=float)
        world = np.empty(local.shape)
        _world_rotations(
            np.ascontiguousarray(local.reshape(-1, N_BONES, 4)),
            _PARENT_OR_SELF,
            world.reshape(-1, N_BONES, 4),
        )
        return world


@njit(cache=True, nogil=True)
def _world_rotations(local: np.ndarray, parents: np.ndarray, world: np.ndarray) -> None:
    """``world[m, j] = world[m, parents[j]] * local[m, j]`` (Hamilton product, as
    :func:`~.quaternion.multiply`), the root's world its local; parents come before their
    children in :data:`BONE_NAMES`. ``local`` and ``world`` (M, J, 4)."""
    for m in range(local.shape[0]):
        world[m, 0] = local[m, 0]
        for j in range(1, local.shape[1]):
            a, b = world[m, parents[j]], local[m, j]
            ax, ay, az, aw = a[0], a[1], a[2], a[3]
            bx, by, bz, bw = b[0], b[1], b[2], b[3]
            world[m, j, 0] = aw * bx + ax * bw + ay * bz - az * by
            world[m, j, 1] = aw * by - ax * bz + ay * bw + az * bx
            world[m, j, 2] = aw * bz + ax * by - ay * bx + az * bw
            world[m, j, 3] = aw * bw - ax * bx - ay * by - az * bz


@njit(cache=True, nogil=True)
def _forward_kinematics(
    roots: np.ndarray,
    world: np.ndarray,
    offsets: np.ndarray,
    parents: np.ndarray,
    joints: np.ndarray,
) -> None:
    """``joints[m, j] = joints[m, parents[j]] + world[m, parents[j]] · offsets[j]`` (the
    rotation as :func:`~.quaternion.rotate`), the root joint at ``roots[m]``. ``roots`` (M, 3),
    ``world`` (M, J, 4), ``joints`` (M, J, 3)."""
    for m in range(world.shape[0]):
        joints[m, 0] = roots[m]
        for j in range(1, world.shape[1]):
            p = parents[j]
            qx, qy, qz, qw = world[m, p, 0], world[m, p, 1], world[m, p, 2], world[m, p, 3]
            vx, vy, vz = offsets[j, 0], offsets[j, 1], offsets[j, 2]
            tx, ty, tz = (
                2.0 * (qy * vz - qz * vy),
                2.0 * (qz * vx - qx * vz),
                2.0 * (qx * vy - qy * vx),
            )
            joints[m, j, 0] = joints[m, p, 0] + (vx + qw * tx + (qy * tz - qz * ty))
            joints[m, j, 1] = joints[m, p, 1] + (vy + qw * ty + (qz * tx - qx * tz))
            joints[m, j, 2] = joints[m, p, 2] + (vz + qw * tz + (qx * ty - qy * tx))


def local_rotations(world_rotations: np.ndarray) -> np.ndarray:
    """Local rotations (..., J, 4) from world rotations; the root's local is its world."""
    parent = world_rotations[..., _PARENT_OR_SELF, :]
    local = quat.multiply(quat.conjugate(parent), world_rotations)
    local[..., 0, :] = world_rotations[..., 0, :]
    return quat.normalize(local)


def _checked(a: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise InputError(f"{what} must have shape {shape}, got {arr.shape}")
    # A sum is finite when every term is, unless it overflows (then look term by term): one
    # reduction, where isfinite-then-all is two and a temporary, on every solved frame.
    if not math.isfinite(np.add.reduce(arr, None)) and not np.isfinite(arr).all():
        raise InputError(f"{what} must be finite")
    return arr


@dataclass(frozen=True)
class SkeletonPose:
    """One solved pose: what VMC's ``/VMC/Ext/Bone/Pos`` and a BVH frame need.

    Attributes:
        t: seconds.
        root_position: (3,) Hips joint, metres, world frame.
        local_rotations: (J, 4) quaternions (x, y, z, w) per bone in :data:`BONE_NAMES` order,
            relative to the rest pose (identity = T-pose); row 0 is the Hips' world rotation.
        joint_positions: (J, 3) metres, world frame.
    """

    t: float
    root_position: np.ndarray
    local_rotations: np.ndarray
    joint_positions: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(self.t))
        for name, shape in (
            ("root_position", (3,)),
            ("local_rotations", (N_BONES, 4)),
            ("joint_positions", (N_BONES, 3)),
        ):
            object.__setattr__(
                self, name, _checked(getattr(self, name), shape, f"SkeletonPose.{name}")
            )

    @classmethod
    def _solved(
        cls,
        t: float,
        root_position: np.ndarray,
        local_rotations: np.ndarray,
        joint_positions: np.ndarray,
    ) -> SkeletonPose:
        """Within fanfive.pose only: a pose from a solver that has itself made sure of what
        ``__post_init__`` checks (float ``t``, float64 arrays of the right shapes, all finite),
        without checking it again on every frame."""
        pose = object.__new__(cls)
        object.__setattr__(pose, "t", t)
        object.__setattr__(pose, "root_position", root_position)
        object.__setattr__(pose, "local_rotations", local_rotations)
        object.__setattr__(pose, "joint_positions", joint_positions)
        return pose


@dataclass(frozen=True)
class PoseTrack:
    """Solved poses over time; the same fields as :class:`SkeletonPose` with a leading (T,)."""

    t: np.ndarray
    root_positions: np.ndarray
    local_rotations: np.ndarray
    joint_positions: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).ravel()
        n = t.size
        object.__setattr__(self, "t", t)
        for name, shape in (
            ("root_positions", (n, 3)),
            ("local_rotations", (n, N_BONES, 4)),
            ("joint_positions", (n, N_BONES, 3)),
        ):
            object.__setattr__(
                self, name, _checked(getattr(self, name), shape, f"PoseTrack.{name}")
            )
        if np.any(np.diff(t) < 0):
            raise InputError("PoseTrack.t must not decrease")

    def __len__(self) -> int:
        return int(self.t.size)

    def __getitem__(self, i: int) -> SkeletonPose:
        return SkeletonPose(
            self.t[i], self.root_positions[i], self.local_rotations[i], self.joint_positions[i]
        )

    def frame_time(self) -> float:
        """Seconds between frames of a uniformly sampled track (1/30 s for a single frame)."""
        if len(self) < 2:
            return 1.0 / 30.0
        dt = np.diff(self.t)
        if np.ptp(dt) > 1e-6 * max(float(dt.mean()), 1e-9):
            raise InputError("PoseTrack is not uniformly sampled: resample it first")
        return float(dt.mean())

    def resampled(self, skeleton: Skeleton, rate: float) -> PoseTrack:
        """The track at ``rate`` frames per second from its first time to its last:
        root positions interpolated linearly, rotations spherically, joints recomputed."""
        if not rate > 0:
            raise InputError(f"--fps {rate}: must be positive")
        if len(self) < 2:
            return self
        times = (
            self.t[0] + np.arange(int(np.floor((self.t[-1] - self.t[0]) * rate + 1e-9)) + 1) / rate
        )
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self) - 2)
        span = self.t[k + 1] - self.t[k]
        f = np.clip((times - self.t[k]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        root = self.root_positions[k] + f[:, None] * (
            self.root_positions[k + 1] - self.root_positions[k]
        )
        a = self.local_rotations[k]
        b = self.local_rotations[k + 1]
        b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
        local = quat.normalize(quat.slerp(a, b, np.broadcast_to(f[:, None], a.shape[:-1])))
        joints = skeleton.forward_kinematics(root, skeleton.world_rotations(local))
        return PoseTrack(times, root, local, joints)
