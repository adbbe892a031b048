"""VMC protocol output: conversion round trip, loopback decoding, per-frame bundles, rate cap,
network errors, and the shared frame sender's rules."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.control.outputs.osc_frames import FrameRate, OscFrameSender, osc_message, pack_bundles
from fanfive.control.outputs.vmc import HUMAN_BODY_BONES, VmcSender, to_vmc

from osc_loopback import RecordingServer, bundle_messages


def _angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    return (Rotation.from_quat(q1).inv() * Rotation.from_quat(q2)).magnitude()


def _random_pose(rng: np.random.Generator, n_bones: int):
    root_p = rng.uniform(-3, 3, 3)
    root_q = Rotation.random(random_state=rng).as_quat()
    p = rng.uniform(-0.5, 0.5, (n_bones, 3))
    q = Rotation.random(n_bones, random_state=rng).as_quat()
    return root_p, root_q, p, q


def _frames(datagrams: list[bytes]) -> list[list[tuple[str, list]]]:
    """Messages grouped into frames: a frame ends with its /VMC/Ext/T message."""
    frames: list[list[tuple[str, list]]] = [[]]
    for d in datagrams:
        for m in bundle_messages(d):
            frames[-1].append(m)
            if m[0] == "/VMC/Ext/T":
                frames.append([])
    assert frames[-1] == [], "messages after the last frame's /VMC/Ext/T"
    return frames[:-1]


def test_to_vmc_keeps_axes_and_round_trips_rotations() -> None:
    rng = np.random.default_rng(1)
    p = rng.uniform(-5, 5, (50, 3))
    q = Rotation.random(50, random_state=rng).as_quat() * rng.uniform(0.5, 2, (50, 1))
    q[::2] *= -1  # the same rotations with the other quaternion sign
    fields = to_vmc(p, q)
    assert np.array_equal(fields[:, :3], p)
    assert np.all(fields[:, 6] >= 0)
    np.testing.assert_allclose(np.linalg.norm(fields[:, 3:], axis=1), 1.0, atol=1e-12)
    assert np.max(_angle(fields[:, 3:], q)) < 1e-9


def test_pose_over_loopback_decodes_to_the_values_sent_bundled_per_frame() -> None:
    rng = np.random.default_rng(2)
    names = list(HUMAN_BODY_BONES)
    frames = [(10.0 + k / 30, *_random_pose(rng, len(names))) for k in range(3)]
    with RecordingServer() as server:
        sender = VmcSender("127.0.0.1", server.port, rate_hz=None)
        for t, rp, rq, p, q in frames:
            bones = {n: (p[i], q[i]) for i, n in enumerate(names)}
            assert sender.send(t, rp, rq, bones)
        sender.close()
        n = sender.stats.datagrams_sent
        datagrams = server.wait_for_datagrams(n)
    assert sender.stats.send_errors == 0
    assert all(len(d) <= 1400 for d in datagrams)
    got = _frames(datagrams)
    assert len(got) == len(frames)
    assert n == 3 * 4  # 55 bones at 1400 bytes per datagram: 4 bundles per frame
    for (t, rp, rq, p, q), msgs in zip(frames, got, strict=True):
        addresses = [a for a, _ in msgs]
        assert addresses == (
            ["/VMC/Ext/Root/Pos"]
            + ["/VMC/Ext/Bone/Pos"] * len(names)
            + ["/VMC/Ext/OK", "/VMC/Ext/T"]
        )
        root = msgs[0][1]
        assert root[0] == "root"
        assert np.max(np.abs(np.array(root[1:4]) - rp)) < 1e-6
        assert _angle(np.array(root[4:8]), rq) < 1e-4
        got_names = [m[1][0] for m in msgs[1:-2]]
        assert got_names == names
        vals = np.array([m[1][1:] for m in msgs[1:-2]])
        assert np.max(np.abs(vals[:, :3] - p)) < 1e-6
        assert np.max(_angle(vals[:, 3:], q)) < 1e-4
        assert msgs[-2][1] == [1, 3, 0, 1]  # loaded, calibrated, normal mode, tracking
        assert msgs[-1][1][0] == pytest.approx(t - frames[0][0], abs=1e-6)


def test_unknown_root_and_bones_are_left_out_and_tracking_is_reported_lost() -> None:
    with RecordingServer() as server:
        sender = VmcSender("127.0.0.1", server.port, rate_hz=None)
        bones = {"Hips": ([0, 1, 0], [0, 0, 0, 1]), "Head": ([np.nan] * 3, [0, 0, 0, 1])}
        sender.send(0.0, [np.nan] * 3, [0, 0, 0, 1], bones)
        sender.close()
        (dgram,) = server.wait_for_datagrams(1)
    msgs = bundle_messages(dgram)
    assert [m[0] for m in msgs] == ["/VMC/Ext/Bone/Pos", "/VMC/Ext/OK", "/VMC/Ext/T"]
    assert msgs[0][1][0] == "Hips"
    assert msgs[1][1][3] == 0


def test_a_120_hz_source_capped_at_60_hz_sends_every_other_frame() -> None:
    with RecordingServer() as server:
        sender = VmcSender("127.0.0.1", server.port, rate_hz=60.0)
        pose = {"Hips": ([0, 1, 0], [0, 0, 0, 1])}
        sent = [sender.send(k / 120, [0, 0, 0], [0, 0, 0, 1], pose) for k in range(24)]
        sender.close()
        datagrams = server.wait_for_datagrams(12)
    assert sent == [True, False] * 12
    times = [m[1][0] for f in _frames(datagrams) for m in f if m[0] == "/VMC/Ext/T"]
    np.testing.assert_allclose(np.diff(times), 1 / 60, atol=1e-6)
    assert sender.stats.frames_sent == 12 and sender.stats.frames_skipped == 12


def test_rate_cap_keeps_every_frame_of_a_jittery_source_at_its_own_rate() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(600) / 60 + rng.uniform(-0.003, 0.003, 600)
    rate = FrameRate(60.0)
    assert all(rate.take(x) for x in t)
    rate30 = FrameRate(30.0)
    kept = sum(rate30.take(x) for x in t)
    assert kept == 300


def test_rate_cap_never_exceeds_its_rate_in_any_second_of_a_90_fps_source() -> None:
    rate = FrameRate(60.0)
    t = np.arange(900) / 90  # 10 s
    kept = np.array([rate.take(x) for x in t])
    per_second = kept.reshape(10, 90).sum(axis=1)
    assert kept.sum() <= 601 and per_second.min() >= 44  # never above 60 Hz, no long gaps
    sent_t = t[kept]
    in_any_second = np.searchsorted(sent_t, sent_t + 1.0 - 1e-9) - np.arange(sent_t.size)
    assert in_any_second.max() <= 61


def test_bundles_respect_the_packet_limit_and_keep_message_order() -> None:
    msgs = [osc_message("/a", i, "x" * (i % 40)) for i in range(200)]
    bundles = pack_bundles(msgs, 512)
    assert all(len(b) <= 512 for b in bundles)
    got = [m[1][0] for b in bundles for m in bundle_messages(b)]
    assert got == list(range(200))


def test_a_network_error_is_counted_and_logged_once_not_raised(caplog) -> None:
    with RecordingServer() as server:
        sender = OscFrameSender("127.0.0.1", server.port, max_packet_bytes=100_000, label="--vmc")
        too_big = [osc_message("/big", "x" * 70_000)]  # over the UDP datagram limit
        with caplog.at_level("WARNING"):
            assert sender.send_frame(0.0, too_big)
            assert sender.send_frame(1.0, too_big)
        assert sender.send_frame(2.0, [osc_message("/ok", 1)])
        server.wait_for_datagrams(1)
        sender.close()
    assert sender.stats.send_errors == 2
    assert sender.stats.datagrams_sent == 1
    assert len([r for r in caplog.records if "--vmc" in r.getMessage()]) == 1


def test_an_unknown_bone_name_is_an_input_error() -> None:
    sender = VmcSender("127.0.0.1", 9, rate_hz=None)
    with pytest.raises(InputError, match="HumanBodyBones"):
        sender.send(0.0, [0, 0, 0], [0, 0, 0, 1], {"LeftWing": ([0, 0, 0], [0, 0, 0, 1])})
    sender.close()


def test_a_solved_pose_goes_out_as_hips_world_pose_and_rest_offsets() -> None:
    from fanfive.pose.body.skeleton import BONE_NAMES, Skeleton, SkeletonPose

    rng = np.random.default_rng(11)
    skeleton = Skeleton.from_height(1.7)
    local = Rotation.random(len(BONE_NAMES), random_state=rng).as_quat()
    root = np.array([0.3, 0.95, 2.4])
    joints = skeleton.forward_kinematics(root, skeleton.world_rotations(local))
    pose = SkeletonPose(7.0, root, local, joints)
    with RecordingServer() as server:
        sender = VmcSender("127.0.0.1", server.port, rate_hz=None)
        assert sender.send_pose(pose, root_rotation=(0, 1, 0, 0))
        sender.close()
        datagrams = server.wait_for_datagrams(sender.stats.datagrams_sent)
    (msgs,) = _frames(datagrams)
    assert msgs[0] == ("/VMC/Ext/Root/Pos", ["root", 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    bones = {m[1][0]: np.array(m[1][1:]) for m in msgs if m[0] == "/VMC/Ext/Bone/Pos"}
    assert list(bones) == list(BONE_NAMES)
    assert np.max(np.abs(bones["Hips"][:3] - root)) < 1e-6
    offsets = np.array([bones[n][:3] for n in BONE_NAMES[1:]])
    assert np.max(np.abs(offsets - skeleton.offsets[1:])) < 1e-6
    rotations = np.array([bones[n][3:] for n in BONE_NAMES])
    assert np.max(_angle(rotations, local)) < 1e-4


def test_unbundled_mode_sends_each_message_as_its_own_datagram() -> None:
    with RecordingServer() as server:
        sender = OscFrameSender("127.0.0.1", server.port)
        sender.bundled = False
        sender.send_frame(0.0, [osc_message("/a", 1), osc_message("/b", 2.5)])
        sender.close()
        datagrams = server.wait_for_datagrams(2)
    assert [d[:2] for d in datagrams] == [b"/a", b"/b"]
    assert server.messages == [("/a", (1,)), ("/b", (2.5,))]
