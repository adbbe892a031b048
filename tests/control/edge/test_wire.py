"""The performer frame's binary format: round trip within float32, the documented sizes, and
every malformed message refused with a WireError."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from fanfive.capture.points import SixPoints
from fanfive.control.edge.wire import (
    FRAME_BYTES,
    HEADER,
    POSE_FRAME_BYTES,
    WireError,
    decode_frame,
    encode_frame,
)
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.skeleton import N_BONES, Skeleton, SkeletonPose


def _points(t: float = 12.5) -> SixPoints:
    rng = np.random.default_rng(3)
    p = rng.uniform(-2, 2, (6, 3))
    q = quat.normalize(rng.normal(size=(6, 4)))
    c = np.array([1.0, 0.5, 1.0, 1.0, 0.0, 0.25])
    p[4], q[4] = np.nan, np.nan  # the left foot unseen
    return SixPoints(t, p, q, c)


def _pose(skeleton: Skeleton, t: float = 12.5) -> SkeletonPose:
    rng = np.random.default_rng(4)
    local = quat.normalize(rng.normal(size=(N_BONES, 4)))
    root = np.array([0.1, 0.95, 2.4])
    joints = skeleton.forward_kinematics(root, skeleton.world_rotations(local))
    return SkeletonPose(t, root, local, joints)


def test_sizes_are_the_documented_ones() -> None:
    assert HEADER.size == 40
    assert (FRAME_BYTES, POSE_FRAME_BYTES) == (232, 596)
    points = _points()
    assert len(encode_frame(0, points, None, 0)) == FRAME_BYTES
    assert len(encode_frame(0, points, _pose(Skeleton.from_height(1.7)), 0)) == POSE_FRAME_BYTES


def test_round_trip_keeps_every_field_to_float32() -> None:
    skeleton = Skeleton.from_height(1.7)
    points, pose = _points(), _pose(skeleton)
    msg = decode_frame(encode_frame(2**40 + 7, points, pose, 1_765_000_000_123_456_789, 3, 99))
    assert (msg.seq, msg.sent_ns, msg.calibration, msg.stream, msg.t) == (
        2**40 + 7,
        1_765_000_000_123_456_789,
        3,
        99,
        12.5,
    )
    seen = points.confidence > 0
    np.testing.assert_allclose(msg.points.positions[seen], points.positions[seen], atol=1e-6)
    assert np.all(np.isnan(msg.points.positions[~seen]))
    np.testing.assert_allclose(msg.points.confidence, points.confidence, atol=1e-7)
    back = msg.pose(skeleton)
    assert back is not None
    # The joints come back by forward kinematics on the skeleton: they match the sender's.
    np.testing.assert_allclose(back.joint_positions, pose.joint_positions, atol=2e-6)
    np.testing.assert_allclose(back.local_rotations, pose.local_rotations, atol=1e-6)


def test_frame_without_pose_has_none() -> None:
    msg = decode_frame(encode_frame(5, _points(), None, 10))
    assert msg.root_position is None and msg.pose(Skeleton.from_height(1.7)) is None


def _with_floats(data: bytes, index: int, value: float) -> bytes:
    b = bytearray(data)
    struct.pack_into("<f", b, HEADER.size + 4 * index, value)
    return bytes(b)


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: d[:-1],
        lambda d: d + b"\0",
        lambda d: b"XXXX" + d[4:],
        lambda d: d[:4] + bytes([2]) + d[5:],
        lambda d: d[:5] + bytes([0]) + d[6:],  # says no pose, carries one
        lambda d: _with_floats(d, 42, 1.5),  # confidence > 1
        lambda d: _with_floats(d, 0, float("nan")),  # a seen point at NaN
        lambda d: _with_floats(d, 60, float("inf")),  # the pose not finite
        lambda d: d[:16] + struct.pack("<d", float("nan")) + d[24:],  # time NaN
        lambda d: b"",
        lambda d: b"{}" * 298,  # right length, JSON
    ],
)
def test_malformed_messages_are_refused(damage) -> None:  # type: ignore[no-untyped-def]
    good = encode_frame(1, _points(), _pose(Skeleton.from_height(1.7)), 0)
    decode_frame(good)
    with pytest.raises(WireError):
        decode_frame(damage(good))
