"""VMT virtual devices: conversion round trip, loopback decoding of /VMT/Room/Unity with its
argument types, one bundle per frame, unseen devices disabled, device checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.control.outputs.vmt import DEFAULT_VMT_DEVICES, VmtDevice, VmtSender, to_vmt

from osc_loopback import RecordingServer, bundle_messages


def test_to_vmt_keeps_axes_and_round_trips_rotations() -> None:
    rng = np.random.default_rng(7)
    p = rng.uniform(-3, 3, (30, 3))
    q = -Rotation.random(30, random_state=rng).as_quat() * 3.0
    fields = to_vmt(p, q)
    assert np.array_equal(fields[:, :3], p)
    back = Rotation.from_quat(fields[:, 3:])
    assert np.max((back.inv() * Rotation.from_quat(q)).magnitude()) < 1e-9
    assert np.all(fields[:, 6] >= 0)


def test_devices_over_loopback_decode_to_the_values_sent_one_bundle_per_frame() -> None:
    rng = np.random.default_rng(8)
    names = ["left_hand", "right_hand", "waist"]
    frames = []
    for k in range(4):
        points = {
            n: (rng.uniform(-2, 2, 3), Rotation.random(random_state=rng).as_quat()) for n in names
        }
        frames.append((k / 60, points))
    with RecordingServer() as server:
        sender = VmtSender("127.0.0.1", server.port, rate_hz=60.0)
        for t, points in frames:
            assert sender.send(t, points)
        sender.close()
        datagrams = server.wait_for_datagrams(len(frames))
    assert len(datagrams) == len(frames)
    for (_, points), dgram in zip(frames, datagrams, strict=True):
        msgs = bundle_messages(dgram)
        assert [a for a, _ in msgs] == ["/VMT/Room/Unity"] * len(names)
        for (_, args), name in zip(msgs, names, strict=True):
            index, enable, timeoffset, *vals = args
            assert type(index) is int and type(enable) is int and type(timeoffset) is float
            device = DEFAULT_VMT_DEVICES[name]
            assert (index, enable, timeoffset) == (device.index, device.mode, 0.0)
            p, q = points[name]
            assert np.max(np.abs(np.array(vals[:3]) - p)) < 1e-6
            assert (Rotation.from_quat(vals[3:]).inv() * Rotation.from_quat(q)).magnitude() < 1e-4


def test_hands_are_index_compatible_controllers() -> None:
    assert (DEFAULT_VMT_DEVICES["left_hand"].mode, DEFAULT_VMT_DEVICES["right_hand"].mode) == (5, 6)


def test_an_unseen_hand_is_sent_disabled() -> None:
    with RecordingServer() as server:
        sender = VmtSender("127.0.0.1", server.port, rate_hz=None)
        sender.send(
            0.0,
            {"left_hand": ([np.nan] * 3, [np.nan] * 4), "right_hand": ([0, 1, 2], [0, 0, 0, 1])},
        )
        sender.close()
        (dgram,) = server.wait_for_datagrams(1)
    (_, left), (_, right) = bundle_messages(dgram)
    assert left[:3] == [0, 0, 0.0] and all(np.isfinite(left[3:]))
    assert right[:2] == [1, 6]


def test_device_indices_and_modes_are_checked() -> None:
    with pytest.raises(InputError, match="index"):
        VmtDevice(58, 1)
    with pytest.raises(InputError, match="mode"):
        VmtDevice(3, 0)
    with pytest.raises(InputError, match="share"):
        VmtSender("127.0.0.1", 9, devices={"a": VmtDevice(1, 1), "b": VmtDevice(1, 1)})


def test_hands_of_a_solved_pose_are_the_wrists() -> None:
    from fanfive.control.outputs.vmt import points_from_pose
    from fanfive.pose.body.skeleton import BONE, Skeleton, SkeletonPose

    rng = np.random.default_rng(13)
    skeleton = Skeleton.from_height(1.8)
    local = Rotation.random(len(BONE), random_state=rng).as_quat()
    world = skeleton.world_rotations(local)
    root = np.array([0.2, 1.0, 2.0])
    pose = SkeletonPose(0.0, root, local, skeleton.forward_kinematics(root, world))
    points = points_from_pose(pose)
    assert list(points) == ["left_hand", "right_hand"]
    for name, bone in (("left_hand", "LeftHand"), ("right_hand", "RightHand")):
        p, q = points[name]
        np.testing.assert_allclose(p, pose.joint_positions[BONE[bone]])
        assert (
            Rotation.from_quat(q).inv() * Rotation.from_quat(world[BONE[bone]])
        ).magnitude() < 1e-9
