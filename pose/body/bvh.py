"""BVH motion files: write a fanfive pose track, read any BVH clip back into the world frame.

BVH as animation tools (Blender, MotionBuilder) expect it: centimetres, y up, RIGHT-handed;
fanfive's world is left-handed, so a position converts by negating z
(:func:`position_to_bvh` / :func:`position_from_bvh`) and a rotation ``R`` by the same mirror
on both sides, ``M R M`` with ``M = diag(1, 1, -1)``, which in (x, y, z, w) numbers negates x and y
(:func:`rotation_to_bvh` / :func:`rotation_from_bvh`).

Reading follows the convention of motion-capture exporters such as the one behind LaFAN1's
``test.bvh``: a joint with position channels is placed AT those channel values; its OFFSET is
its rest position only and is not added (adding it would shift such clips by the offset). The
writer writes the root OFFSET as zero, so both readings of the format agree on its files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError

from . import quaternion as quat
from .skeleton import BONE_NAMES, PARENTS, PoseTrack, Skeleton

CM_PER_M = 100.0
_MIRROR_Z = np.array([1.0, 1.0, -1.0])
_MIRROR_Q = np.array([-1.0, -1.0, 1.0, 1.0])
_WRITE_ORDER = "ZXY"
_AXIS_OF = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")


def position_to_bvh(p_world: np.ndarray) -> np.ndarray:
    """World positions (..., 3) in metres -> BVH positions in centimetres, right-handed."""
    return np.asarray(p_world) * _MIRROR_Z * CM_PER_M


def position_from_bvh(p_bvh: np.ndarray, cm_per_unit: float = 1.0) -> np.ndarray:
    """BVH positions (..., 3) in file units -> world positions in metres, left-handed."""
    return np.asarray(p_bvh) * _MIRROR_Z * (cm_per_unit / CM_PER_M)


def rotation_to_bvh(q_world: np.ndarray) -> np.ndarray:
    """World rotations (..., 4) -> the same rotations in BVH's right-handed axes."""
    return np.asarray(q_world) * _MIRROR_Q


def rotation_from_bvh(q_bvh: np.ndarray) -> np.ndarray:
    """BVH rotations (..., 4), right-handed axes -> world rotations, left-handed axes."""
    return np.asarray(q_bvh) * _MIRROR_Q


@dataclass(frozen=True)
class BvhClip:
    """A BVH file as read: its hierarchy and motion, in the file's own units and axes.

    Attributes:
        names: joint names in file order (End Sites are not joints).
        parents: parent index per joint, -1 for the root.
        offsets: (J, 3) OFFSET per joint, file units, right-handed.
        channels: per joint, its channel names in file order.
        frame_time: seconds per frame.
        motion: (T, C) channel values, degrees and file units.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    motion: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        if len(self.parents) != n or len(self.channels) != n or self.offsets.shape != (n, 3):
            raise InputError("BvhClip: names, parents, channels and offsets disagree in length")
        width = sum(len(c) for c in self.channels)
        if self.motion.ndim != 2 or self.motion.shape[1] != width:
            raise InputError(f"BvhClip.motion must have {width} channels per frame")
        if not self.frame_time > 0:
            raise InputError("BvhClip.frame_time must be positive")

    def world_pose(
        self, frames: slice | np.ndarray | None = None, cm_per_unit: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (T, J, 3) metres and world rotations (T, J, 4), fanfive's
        left-handed y-up frame, of the selected frames (all by default)."""
        motion = self.motion if frames is None else self.motion[frames]
        t = motion.shape[0]
        n = len(self.names)
        rot = np.empty((t, n, 4))
        pos = np.empty((t, n, 3))
        col = 0
        for j, chans in enumerate(self.channels):
            values = motion[:, col : col + len(chans)]
            col += len(chans)
            local_p = np.broadcast_to(self.offsets[j], (t, 3)).copy()
            rot_names = [c for c in chans if c in _AXIS_OF]
            if rot_names:
                idx = [chans.index(c) for c in rot_names]
                order = "".join(_AXIS_OF[c] for c in rot_names)
                local_q = Rotation.from_euler(order, values[:, idx], degrees=True).as_quat()
            else:
                local_q = np.broadcast_to(quat.IDENTITY, (t, 4))
            if any(c in _POSITION_CHANNELS for c in chans):
                for axis, name in enumerate(_POSITION_CHANNELS):
                    if name in chans:
                        local_p[:, axis] = values[:, chans.index(name)]
            parent = self.parents[j]
            if parent < 0:
                pos[:, j] = local_p
                rot[:, j] = local_q
            else:
                pos[:, j] = pos[:, parent] + quat.rotate(rot[:, parent], local_p)
                rot[:, j] = quat.multiply(rot[:, parent], local_q)
        return position_from_bvh(pos, cm_per_unit), rotation_from_bvh(rot)


def _tokens(path: Path) -> list[str]:
    try:
        return path.read_text().split()
    except OSError as exc:
        raise InputError(f"{path}: cannot read BVH file ({exc.strerror})") from None


def read_bvh(path: str | Path) -> BvhClip:
    """Parse a BVH file; a malformed file is an :class:`InputError` naming it."""
    path = Path(path)
    tok = _tokens(path)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    i = 0
    try:
        if tok[i] != "HIERARCHY":
            raise ValueError("no HIERARCHY")
        i += 1
        end_site = False
        while tok[i] != "MOTION":
            word = tok[i]
            if word in ("ROOT", "JOINT"):
                names.append(tok[i + 1])
                parents.append(stack[-1] if stack else -1)
                i += 2
            elif word == "End":
                end_site = True
                i += 2
            elif word == "{":
                stack.append(-2 if end_site else len(names) - 1)
                end_site = False
                i += 1
            elif word == "}":
                stack.pop()
                i += 1
            elif word == "OFFSET":
                if stack[-1] != -2:
                    offsets.append([float(v) for v in tok[i + 1 : i + 4]])
                i += 4
            elif word == "CHANNELS":
                count = int(tok[i + 1])
                channels.append(tuple(tok[i + 2 : i + 2 + count]))
                i += 2 + count
            else:
                raise ValueError(f"unexpected '{word}'")
        frames = int(tok[i + 2])
        frame_time = float(tok[i + 5])
        values = np.array(tok[i + 6 :], dtype=float)
        width = sum(len(c) for c in channels)
        motion = values.reshape(frames, width)
    except (IndexError, ValueError) as exc:
        raise InputError(f"{path}: malformed BVH ({exc})") from None
    return BvhClip(
        tuple(names), tuple(parents), np.array(offsets), tuple(channels), frame_time, motion
    )


def write_bvh(path: str | Path, skeleton: Skeleton, track: PoseTrack) -> None:
    """Write ``track`` (uniformly sampled, see :meth:`PoseTrack.resampled`) as BVH.

    Joints are the skeleton's bones with their Unity names; the root has six channels
    (position in cm, then ``Zrotation Xrotation Yrotation``), every other joint three; leaf
    bones get an End Site continuing their own offset by half.
    """
    path = Path(path)
    if len(track) < 1:
        raise InputError(f"{path}: nothing to write (no frames)")
    frame_time = track.frame_time()
    offsets_cm = position_to_bvh(skeleton.offsets)
    offsets_cm[0] = 0.0
    children: dict[int, list[int]] = {j: [] for j in range(len(BONE_NAMES))}
    for j, p in enumerate(PARENTS):
        if p >= 0:
            children[p].append(j)
    rot_channels = " ".join(f"{a}rotation" for a in _WRITE_ORDER)
    lines = ["HIERARCHY"]

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if PARENTS[j] < 0 else "JOINT"
        lines.append(f"{pad}{kind} {BONE_NAMES[j]}")
        lines.append(f"{pad}{{")
        ox, oy, oz = offsets_cm[j]
        lines.append(f"{pad}\tOFFSET {ox:.6f} {oy:.6f} {oz:.6f}")
        if PARENTS[j] < 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}\tCHANNELS 3 {rot_channels}")
        for c in children[j]:
            joint(c, depth + 1)
        if not children[j]:
            ex, ey, ez = 0.5 * offsets_cm[j]
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET {ex:.6f} {ey:.6f} {ez:.6f}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    joint(0, 0)
    n = len(track)
    q = rotation_to_bvh(track.local_rotations[:, _depth_first()])
    euler = Rotation.from_quat(q.reshape(-1, 4)).as_euler(_WRITE_ORDER, degrees=True)
    motion = np.concatenate((position_to_bvh(track.root_positions), euler.reshape(n, -1)), axis=1)
    lines.append("MOTION")
    lines.append(f"Frames: {n}")
    lines.append(f"Frame Time: {frame_time:.8f}")
    lines.extend(" ".join(f"{v:.6f}" for v in frame) for frame in motion)
    path.write_text("\n".join(lines) + "\n")


def _depth_first() -> list[int]:
    """Bone indices in the order the writer's hierarchy lists them."""
    out: list[int] = []

    def visit(j: int) -> None:
        out.append(j)
        for c in range(len(PARENTS)):
            if PARENTS[c] == j:
                visit(c)

    visit(0)
    return out
