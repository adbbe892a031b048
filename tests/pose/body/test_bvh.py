"""BVH: handedness conversion, write/read round trip, an independent parser, the root OFFSET
convention of real files, resampling, and the ``fanfive solve`` command."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.points import PointsTrack, write_points_csv
from fanfive.control.commands.cli import main
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.bvh import (
    position_from_bvh,
    position_to_bvh,
    read_bvh,
    rotation_from_bvh,
    rotation_to_bvh,
    write_bvh,
)
from fanfive.pose.body.ik import PoseSolver
from fanfive.pose.body.skeleton import BONE, BONE_NAMES, N_BONES, PoseTrack, Skeleton

from data_cache import bvhtools_test_bvh

POINT_BONES = [BONE[b] for b in ("Head", "LeftHand", "RightHand", "Hips", "LeftFoot", "RightFoot")]


def _moving_track(skeleton: Skeleton, n: int, rate: float = 30.0) -> PoseTrack:
    """A walk-like motion: six points from the skeleton's own FK under swinging limbs."""
    t = np.arange(n) / rate
    rng = np.random.default_rng(0)
    local = np.broadcast_to(quat.IDENTITY, (n, N_BONES, 4)).copy()
    for j in range(N_BONES):
        amp = rng.uniform(0.1, 0.6, size=3)
        phase = rng.uniform(0, 2 * np.pi, size=3)
        local[:, j] = Rotation.from_rotvec(amp * np.sin(2 * t[:, None] + phase)).as_quat()
    root = np.stack((0.3 * t, 0.9 + 0.02 * np.sin(4 * t), 2.5 - 0.1 * t), axis=1)
    world = skeleton.world_rotations(local)
    joints = skeleton.forward_kinematics(root, world)
    points = PointsTrack(t, joints[:, POINT_BONES], world[:, POINT_BONES], np.ones((n, 6)))
    return PoseSolver(skeleton).solve_track(points)


def test_handedness_conversion_round_trips_and_commutes_with_rotation() -> None:
    rng = np.random.default_rng(1)
    p = rng.normal(size=(100, 3))
    q = Rotation.random(100, random_state=2).as_quat()
    np.testing.assert_allclose(position_from_bvh(position_to_bvh(p)), p, atol=1e-15)
    np.testing.assert_allclose(rotation_from_bvh(rotation_to_bvh(q)), q, atol=1e-15)
    # Rotating in the world then converting equals converting then rotating in BVH axes.
    rotated_world = Rotation.from_quat(q).apply(p)
    rotated_bvh = Rotation.from_quat(rotation_to_bvh(q)).apply(position_to_bvh(p))
    np.testing.assert_allclose(position_to_bvh(rotated_world), rotated_bvh, atol=1e-12)
    # BVH is right-handed: x cross y = z there, whereas the world's forward +z is BVH's -z.
    assert position_to_bvh(np.array([0.0, 0.0, 1.0]))[2] == -100.0


def test_write_then_read_gives_the_same_joints(tmp_path: Path) -> None:
    skeleton = Skeleton.from_height(1.8)
    track = _moving_track(skeleton, 90)
    path = tmp_path / "walk.bvh"
    write_bvh(path, skeleton, track)
    clip = read_bvh(path)
    assert clip.names == BONE_NAMES
    assert abs(clip.frame_time - 1 / 30) < 1e-7
    joints, rotations = clip.world_pose()
    assert np.abs(joints - track.joint_positions).max() < 0.001
    world = skeleton.world_rotations(track.local_rotations)
    dots = np.abs(np.sum(rotations * world, axis=-1))
    assert dots.min() > 1 - 1e-9


def _euler_matrix(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    rows = {
        "X": ((o, z, z), (z, c, -s), (z, s, c)),
        "Y": ((c, z, s), (z, o, z), (-s, z, c)),
        "Z": ((c, -s, z), (s, c, z), (z, z, o)),
    }[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def _independent_bvh_joints(text: str) -> tuple[list[str], np.ndarray]:
    """A small BVH reader of its own (regex tokens, rotation matrices from each channel in
    order): joint names and world positions (T, J, 3) in the file's units and axes."""
    head, motion = text.split("MOTION")
    tokens = re.findall(r"[^\s]+", head)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    stack: list[int] = []
    i, pending_end = 0, False
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            i += 2
            continue
        if tok == "End":
            pending_end, i = True, i + 2
            continue
        if tok == "{":
            stack.append(-1 if pending_end else len(names) - 1)
            pending_end = False
        elif tok == "}":
            stack.pop()
        elif tok == "OFFSET" and stack[-1] != -1:
            offsets.append([float(x) for x in tokens[i + 1 : i + 4]])
        elif tok == "CHANNELS":
            k = int(tokens[i + 1])
            channels.append(tokens[i + 2 : i + 2 + k])
        i += 1
    lines = motion.strip().splitlines()
    frames = int(lines[0].split(":")[1])
    data = np.array([[float(v) for v in line.split()] for line in lines[2 : 2 + frames]])
    pos = np.zeros((frames, len(names), 3))
    mat = np.zeros((frames, len(names), 3, 3))
    col = 0
    for j, chans in enumerate(channels):
        m = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
        local = np.broadcast_to(np.array(offsets[j]), (frames, 3)).copy()
        for c in chans:
            if c.endswith("rotation"):
                m = m @ _euler_matrix(c[0], data[:, col])
            else:
                local[:, "XYZ".index(c[0])] = data[:, col]
            col += 1
        if parents[j] < 0:
            pos[:, j], mat[:, j] = local, m
        else:
            p = parents[j]
            pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", mat[:, p], local)
            mat[:, j] = mat[:, p] @ m
    return names, pos


def test_written_file_opens_in_an_independent_parser(tmp_path: Path) -> None:
    skeleton = Skeleton.from_height(1.6)
    track = _moving_track(skeleton, 40)
    path = tmp_path / "walk.bvh"
    write_bvh(path, skeleton, track)
    names, pos_cm = _independent_bvh_joints(path.read_text())
    assert names == list(BONE_NAMES)
    world = pos_cm * np.array([1.0, 1.0, -1.0]) / 100.0
    assert np.abs(world - track.joint_positions).max() < 0.001


def test_real_file_root_channels_are_absolute_positions() -> None:
    path = bvhtools_test_bvh()
    clip = read_bvh(path)
    assert len(clip.names) == 22 and clip.motion.shape[0] == 7184
    joints, _ = clip.world_pose(slice(0, 1))
    # Frame 0's root channels: -224.689499 91.882057 -431.625488 (cm, right-handed).
    np.testing.assert_allclose(joints[0, 0], [-2.24689499, 0.91882057, 4.31625488], atol=1e-9)
    # The independent parser agrees on the whole skeleton for a few frames.
    text = path.read_text()
    head, motion = text.split("MOTION")
    lines = motion.strip().splitlines()
    short = head + "MOTION\nFrames: 5\n" + "\n".join(lines[1:7]) + "\n"
    _, pos_cm = _independent_bvh_joints(short)
    ours, _ = clip.world_pose(slice(0, 5))
    np.testing.assert_allclose(ours, pos_cm * np.array([1, 1, -1]) / 100.0, atol=1e-9)
    # Standing: the feet are near the floor, the head about 1.6 m up.
    assert 1.4 < joints[0, clip.names.index("Head"), 1] < 1.8


def test_resampling_gives_a_fixed_frame_time_and_interpolates() -> None:
    skeleton = Skeleton.from_height(1.7)
    track = _moving_track(skeleton, 60)
    # Irregular timestamps (a webcam's jitter), then resampled to 25 fps.
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.02, 0.05, size=len(track)))
    jittered = PoseTrack(t, track.root_positions, track.local_rotations, track.joint_positions)
    uniform = jittered.resampled(skeleton, 25.0)
    assert abs(uniform.frame_time() - 0.04) < 1e-12
    np.testing.assert_allclose(uniform.t[0], t[0])
    assert uniform.t[-1] <= t[-1] + 1e-12
    # Root positions are linear between samples.
    np.testing.assert_allclose(
        uniform.root_positions[:, 0], np.interp(uniform.t, t, track.root_positions[:, 0])
    )


def test_solve_command_writes_a_bvh(tmp_path: Path, capsys) -> None:
    skeleton = Skeleton.from_height(1.7)
    n = 120
    t = np.arange(n) / 30.0
    rest = skeleton.rest_positions()
    joints = np.broadcast_to(rest, (n, N_BONES, 3)).copy()
    joints[60:, BONE["RightHand"]] += np.linspace(0, 1, 60)[:, None] * [-0.25, -0.25, 0.1]
    points = PointsTrack(t, joints[:, POINT_BONES], np.full((n, 6, 4), np.nan), np.ones((n, 6)))
    csv = tmp_path / "points.csv"
    write_points_csv(csv, points)
    out = tmp_path / "pose.bvh"
    assert main(["solve", str(csv), "--out", str(out), "--at-joints"]) == 0
    assert "120 frames at 30 fps" in capsys.readouterr().out
    clip = read_bvh(out)
    got, _ = clip.world_pose()
    hand = got[:, BONE["RightHand"]]
    np.testing.assert_allclose(hand, joints[:, BONE["RightHand"]], atol=0.005)
    assert main(["solve", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
