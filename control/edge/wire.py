"""The performer's frame on the wire: one compact binary message per processed frame, published
once on :data:`~.subjects.PERFORMER_FRAMES` for every edge.

Layout, little-endian, no padding (:data:`HEADER` then float32 arrays)::

    offset  size  field
    0       4     magic b"F5PF"
    4       1     version (1)
    5       1     flags: bit 0 set = a solved skeleton pose follows the points
    6       2     points (6)
    8       8     seq: uint64, the publisher's frame counter, +1 per frame from 0
    16      8     t: float64, the frame's session time, seconds
    24      8     sent_ns: int64, the publisher's wall clock (Unix ns) when it sent the frame
    32      4     calibration: uint32, revision of the calibration in the stage bucket (0: none)
    36      4     stream: uint32, drawn at random by each publisher (a restarted capture
                  process is a new stream whose seq starts again at 0)
    40      72    positions: 6 x 3 float32, metres, world frame (NaN unseen)
    112     96    rotations: 6 x 4 float32, quaternions (x, y, z, w), world frame (NaN unknown)
    208     24    confidence: 6 float32 in [0, 1] (0 unseen)
    -- only with flags bit 0 --
    232     12    root_position: 3 float32, the Hips joint, metres, world frame
    244     352   local_rotations: 22 x 4 float32 (x, y, z, w), ``BONE_NAMES`` order

:data:`FRAME_BYTES` = 232 without a pose, :data:`POSE_FRAME_BYTES` = 596 with one: 35.8 kB/s
per edge at 60 Hz. float32 keeps positions to about 0.5 um at 5 m and quaternions to 1e-7,
far below what any tracker measures. Six points in the order of
:data:`~fanfive.capture.points.POINT_NAMES`. The joint positions are not sent: an edge has the
skeleton (the stage bucket's calibration) and computes them by forward kinematics.

``sent_ns`` is a wall clock so the hop can be timed across machines (as well as their clocks
agree: NTP keeps them within a millisecond or so on one network); on one machine it is exact.

:func:`decode_frame` refuses anything else with a :class:`WireError` (wrong length, magic,
version, point count, a seen point with a NaN position, confidence out of [0, 1], a pose that
is not finite): the edge counts those and carries on.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, SixPoints
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.skeleton import N_BONES, Skeleton, SkeletonPose

MAGIC = b"F5PF"
VERSION = 1
HAS_POSE = 0x01
HEADER = struct.Struct("<4sBBHQdqII")
_POINT_FLOATS = N_POINTS * (3 + 4 + 1)
_POSE_FLOATS = 3 + N_BONES * 4
FRAME_BYTES = HEADER.size + 4 * _POINT_FLOATS
"""Bytes of a frame without a pose (232)."""
POSE_FRAME_BYTES = FRAME_BYTES + 4 * _POSE_FLOATS
"""Bytes of a frame with a pose (596)."""


class WireError(InputError):
    """A message on the performer's subject that is not a performer frame."""


@dataclass(frozen=True)
class PerformerMessage:
    """One decoded performer frame.

    Attributes:
        seq: the publisher's frame counter.
        points: the six filtered points (world frame, metres).
        sent_ns: the publisher's wall clock when sent, Unix nanoseconds.
        calibration: revision of the calibration it was solved with (0: none yet).
        stream: the publisher's stream number.
        root_position: (3,) Hips joint, metres, world frame; None without a pose.
        local_rotations: (22, 4) per-bone local rotations (x, y, z, w); None without a pose.
    """

    seq: int
    points: SixPoints
    sent_ns: int
    calibration: int
    stream: int = 0
    root_position: np.ndarray | None = None
    local_rotations: np.ndarray | None = None

    @property
    def t(self) -> float:
        return self.points.t

    def at(self, t: float) -> PerformerMessage:
        """The same frame re-stamped ``t`` seconds (a frame held while the stream is away)."""
        return dataclasses.replace(self, points=dataclasses.replace(self.points, t=t))

    def pose(self, skeleton: Skeleton) -> SkeletonPose | None:
        """The solved pose on ``skeleton`` (joint positions by forward kinematics); None
        without one."""
        if self.root_position is None or self.local_rotations is None:
            return None
        local = quat.normalize(self.local_rotations)
        joints = skeleton.forward_kinematics(self.root_position, skeleton.world_rotations(local))
        return SkeletonPose(self.t, self.root_position, local, joints)


def encode_frame(
    seq: int,
    points: SixPoints,
    pose: SkeletonPose | None,
    sent_ns: int,
    calibration: int = 0,
    stream: int = 0,
) -> bytes:
    """One performer frame as :data:`FRAME_BYTES` or :data:`POSE_FRAME_BYTES` bytes."""
    flags = HAS_POSE if pose is not None else 0
    head = HEADER.pack(MAGIC, VERSION, flags, N_POINTS, seq, points.t, sent_ns, calibration, stream)
    parts = [points.positions.ravel(), points.rotations.ravel(), points.confidence]
    if pose is not None:
        parts += [pose.root_position, pose.local_rotations.ravel()]
    return head + np.concatenate(parts).astype("<f4").tobytes()


def decode_frame(data: bytes) -> PerformerMessage:
    """A performer frame back; a :class:`WireError` for anything else (module docstring)."""
    if len(data) not in (FRAME_BYTES, POSE_FRAME_BYTES):
        raise WireError(
            f"performer frame: {len(data)} bytes, not {FRAME_BYTES} or {POSE_FRAME_BYTES}"
        )
    magic, version, flags, n, seq, t, sent_ns, calibration, stream = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError(f"performer frame: magic {magic!r}, not {MAGIC!r}")
    if version != VERSION or n != N_POINTS:
        raise WireError(f"performer frame: version {version} with {n} points is unknown")
    if not np.isfinite(t):
        raise WireError(f"performer frame {seq}: time {t} is not finite")
    with_pose = bool(flags & HAS_POSE)
    if with_pose != (len(data) == POSE_FRAME_BYTES) or flags & ~HAS_POSE:
        raise WireError(f"performer frame: flags {flags:#x} do not match its {len(data)} bytes")
    f = np.frombuffer(data, dtype="<f4", offset=HEADER.size).astype(float)
    p, q, c = f[:18].reshape(6, 3), f[18:42].reshape(6, 4), f[42:48]
    try:
        points = SixPoints(t, p, q, c)
    except InputError as exc:
        raise WireError(f"performer frame {seq}: {exc}") from None
    if not with_pose:
        return PerformerMessage(seq, points, sent_ns, calibration, stream)
    root, local = f[48:51], f[51:].reshape(N_BONES, 4)
    if not (np.all(np.isfinite(root)) and np.all(np.isfinite(local))):
        raise WireError(f"performer frame {seq}: the pose is not finite")
    if np.any(np.linalg.norm(local, axis=1) < 0.5):
        raise WireError(f"performer frame {seq}: a bone rotation is not a unit quaternion")
    return PerformerMessage(seq, points, sent_ns, calibration, stream, root, local)
