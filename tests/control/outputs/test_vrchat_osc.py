"""VRChat OSC trackers: Unity Euler convention against hand-built matrices, round trip,
loopback decoding with one bundle per frame, numbering, rate cap."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.control.outputs.vrchat_osc import VRCHAT_TRACKERS, VrchatTrackerSender, to_vrchat

from osc_loopback import RecordingServer, bundle_messages


def _unity_euler_matrix(x: float, y: float, z: float) -> np.ndarray:
    """Unity's Quaternion.Euler(x, y, z) as a matrix on world (left-handed) coordinates: about
    z first, then x, then y, each by the right-hand rule matrix (positive yaw turns +z to +x)."""
    cx, sx = np.cos(np.radians(x)), np.sin(np.radians(x))
    cy, sy = np.cos(np.radians(y)), np.sin(np.radians(y))
    cz, sz = np.cos(np.radians(z)), np.sin(np.radians(z))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return ry @ rx @ rz


def test_euler_angles_follow_unity_order_z_then_x_then_y() -> None:
    rng = np.random.default_rng(4)
    angles = rng.uniform(-80, 80, (40, 3))
    q = Rotation.from_matrix(np.stack([_unity_euler_matrix(*a) for a in angles])).as_quat()
    euler = to_vrchat(np.zeros((40, 3)), q)[:, 3:]
    np.testing.assert_allclose(euler, angles, atol=1e-9)


def test_known_rotations_have_their_unity_angles() -> None:
    yaw90 = Rotation.from_rotvec([0, np.pi / 2, 0]).as_quat()
    assert np.allclose(to_vrchat([[0, 0, 0]], [yaw90])[0, 3:], [0, 90, 0])
    pitch30 = Rotation.from_rotvec([np.pi / 6, 0, 0]).as_quat()
    assert np.allclose(to_vrchat([[0, 0, 0]], [pitch30])[0, 3:], [30, 0, 0])
    forward = _unity_euler_matrix(0, 90, 0) @ [0, 0, 1]
    assert np.allclose(forward, [1, 0, 0])  # Unity: positive yaw turns forward to the right


def test_euler_round_trips_every_rotation_and_keeps_positions() -> None:
    rng = np.random.default_rng(5)
    q = Rotation.random(200, random_state=rng).as_quat()
    p = rng.uniform(-4, 4, (200, 3))
    fields = to_vrchat(p, q)
    assert np.array_equal(fields[:, :3], p)
    x, y, z = fields[:, 3], fields[:, 4], fields[:, 5]
    back = Rotation.from_euler("zxy", np.stack([z, x, y], axis=1), degrees=True)
    assert np.max((back.inv() * Rotation.from_quat(q)).magnitude()) < 1e-9


def test_trackers_over_loopback_decode_to_the_values_sent_one_bundle_per_frame() -> None:
    rng = np.random.default_rng(6)
    parts = ["hip", "left_foot", "right_foot", "chest"]
    frames = []
    for k in range(5):
        poses = {
            n: (rng.uniform(-2, 2, 3), Rotation.random(random_state=rng).as_quat()) for n in parts
        }
        head = (rng.uniform(-2, 2, 3), Rotation.random(random_state=rng).as_quat())
        frames.append((k / 60, poses, head))
    with RecordingServer() as server:
        sender = VrchatTrackerSender("127.0.0.1", server.port, rate_hz=60.0)
        for t, poses, head in frames:
            assert sender.send(t, poses, head)
        sender.close()
        datagrams = server.wait_for_datagrams(len(frames))
    assert len(datagrams) == len(frames) == sender.stats.datagrams_sent
    for (_, poses, head), dgram in zip(frames, datagrams, strict=True):
        msgs = dict(bundle_messages(dgram))
        assert len(msgs) == 2 * (len(parts) + 1)
        for name, (p, q) in [*poses.items(), ("head", head)]:
            slot = "head" if name == "head" else str(VRCHAT_TRACKERS[name])
            got_p = np.array(msgs[f"/tracking/trackers/{slot}/position"])
            x, y, z = msgs[f"/tracking/trackers/{slot}/rotation"]
            got_q = Rotation.from_euler("zxy", [z, x, y], degrees=True)
            assert np.max(np.abs(got_p - p)) < 1e-6
            assert (got_q.inv() * Rotation.from_quat(q)).magnitude() < 1e-4


def test_numbering_is_fixed_and_complete() -> None:
    assert sorted(VRCHAT_TRACKERS.values()) == list(range(1, 9))
    assert VRCHAT_TRACKERS["hip"] == 1
    assert (VRCHAT_TRACKERS["left_foot"], VRCHAT_TRACKERS["right_foot"]) == (3, 4)


def test_an_unseen_tracker_is_left_out_and_the_rate_cap_holds() -> None:
    with RecordingServer() as server:
        sender = VrchatTrackerSender("127.0.0.1", server.port, rate_hz=30.0)
        seen = ([0.1, 0.9, 2.0], [0, 0, 0, 1])
        unseen = ([np.nan] * 3, [np.nan] * 4)
        sent = [sender.send(k / 120, {"hip": seen, "left_foot": unseen}) for k in range(8)]
        sender.close()
        datagrams = server.wait_for_datagrams(2)
    assert sent == [True, False, False, False] * 2
    assert [a for a, _ in bundle_messages(datagrams[0])] == [
        "/tracking/trackers/1/position",
        "/tracking/trackers/1/rotation",
    ]


def test_a_hand_is_not_a_vrchat_tracker() -> None:
    sender = VrchatTrackerSender("127.0.0.1", 9, rate_hz=None)
    with pytest.raises(InputError, match="right_hand"):
        sender.send(0.0, {"right_hand": ([0, 0, 0], [0, 0, 0, 1])})
    sender.close()


def test_trackers_of_a_solved_pose_sit_on_their_joints() -> None:
    from fanfive.control.outputs.vrchat_osc import TRACKER_JOINTS, trackers_from_pose
    from fanfive.pose.body.skeleton import BONE, Skeleton, SkeletonPose

    rng = np.random.default_rng(12)
    skeleton = Skeleton.from_height(1.6)
    local = Rotation.random(len(BONE), random_state=rng).as_quat()
    world = skeleton.world_rotations(local)
    root = np.array([0.0, 0.9, 2.5])
    pose = SkeletonPose(0.0, root, local, skeleton.forward_kinematics(root, world))
    trackers, head = trackers_from_pose(pose, list(VRCHAT_TRACKERS))
    assert list(trackers) == list(VRCHAT_TRACKERS)
    for name, (p, q) in [*trackers.items(), ("head", head)]:
        j = BONE[TRACKER_JOINTS[name]]
        np.testing.assert_allclose(p, pose.joint_positions[j])
        assert (Rotation.from_quat(q).inv() * Rotation.from_quat(world[j])).magnitude() < 1e-9
    assert list(trackers_from_pose(pose)[0]) == ["hip", "left_foot", "right_foot"]
