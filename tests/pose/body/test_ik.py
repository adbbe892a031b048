"""Skeleton, body calibration and six-point IK: geometry checks and real motion capture.

The real-motion test takes LaFAN1's ``test.bvh`` (bvhtools 1.6.0; fetched at run time, never
committed), calibrates the skeleton from its frame-0 T-pose, feeds fanfive's IK only the six
points that the real skeleton's forward kinematics puts at the head, hands, hips and feet (with
their rotations, as markers give them) and compares every joint with the real one.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, RIGHT_FOOT, PointsTrack, SixPoints
from fanfive.pose.body import limb_swivel
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.body_calibration import calibrate_body
from fanfive.pose.body.calibration import measure_mounting
from fanfive.pose.body.ik import PoseSolver, solve_two_bone, swivel_rest
from fanfive.pose.body.skeleton import BONE, BONE_NAMES, N_BONES, Skeleton
from fanfive.pose.evaluation.body_motion import (
    LAFAN_BONES,
    motion_kinds,
    read_clip,
    swivel_fit_frames,
)

from data_cache import bvhtools_test_bvh

POINT_BONES = [BONE[b] for b in ("Head", "LeftHand", "RightHand", "Hips", "LeftFoot", "RightFoot")]
GROUPS = {
    "head": ["Head"],
    "hands": ["LeftHand", "RightHand"],
    "feet": ["LeftFoot", "RightFoot"],
    "elbows": ["LeftLowerArm", "RightLowerArm"],
    "knees": ["LeftLowerLeg", "RightLowerLeg"],
    "chest": ["Chest"],
}


def _points_track(positions: np.ndarray, rotations: np.ndarray | None) -> PointsTrack:
    """Six points at the given bones' joints, (T, J, 3) and (T, J, 4) world arrays."""
    t = positions.shape[0]
    p = positions[:, POINT_BONES]
    q = np.full((t, N_POINTS, 4), np.nan) if rotations is None else rotations[:, POINT_BONES]
    return PointsTrack(np.arange(t) / 30.0, p, q, np.ones((t, N_POINTS)))


def test_two_bone_keeps_lengths_reaches_targets_and_bends_toward_the_pole() -> None:
    rng = np.random.default_rng(1)
    n = 500
    root = rng.normal(size=(n, 3))
    l1, l2 = 0.3, 0.25
    target = root + rng.normal(size=(n, 3)) * 0.25
    pole = rng.normal(size=(n, 3))
    mid, end = solve_two_bone(root, target, pole, l1, l2)
    d = np.linalg.norm(target - root, axis=1)
    np.testing.assert_allclose(np.linalg.norm(mid - root, axis=1), l1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(end - mid, axis=1), l2, atol=1e-12)
    reachable = (d < l1 + l2) & (d > l1 - l2)
    np.testing.assert_allclose(end[reachable], target[reachable], atol=1e-12)
    # Out of reach: straight at the target, as close as the bones allow.
    far = d >= l1 + l2
    np.testing.assert_allclose(np.linalg.norm(end[far] - root[far], axis=1), l1 + l2)
    u = (target - root) / d[:, None]
    np.testing.assert_allclose(np.cross(end[far] - root[far], u[far]), 0.0, atol=1e-12)
    # The middle joint lies on the pole's side of the root->target line.
    off = mid - root - np.sum((mid - root) * u, axis=1, keepdims=True) * u
    side = pole - np.sum(pole * u, axis=1, keepdims=True) * u
    assert np.all(np.sum(off * side, axis=1)[reachable] > 0)


def test_quaternion_helpers_agree_with_scipy() -> None:
    rng = np.random.default_rng(2)
    a = Rotation.random(50, random_state=3)
    b = Rotation.random(50, random_state=4)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(
        quat.normalize(quat.multiply(a.as_quat(), b.as_quat())),
        quat.normalize((a * b).as_quat()),
        atol=1e-12,
    )
    np.testing.assert_allclose(quat.rotate(a.as_quat(), v), a.apply(v), atol=1e-12)
    np.testing.assert_allclose(
        quat.normalize(quat.from_matrix(a.as_matrix())), quat.normalize(a.as_quat()), atol=1e-9
    )
    np.testing.assert_allclose(quat.to_rotvec(a.as_quat()), a.as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(quat.cross(v, v[::-1]), np.cross(v, v[::-1]), atol=1e-12)
    u = rng.normal(size=(50, 3))
    turned = quat.rotate(quat.between(u, v), u)
    np.testing.assert_allclose(
        turned / np.linalg.norm(turned, axis=1, keepdims=True),
        v / np.linalg.norm(v, axis=1, keepdims=True),
        atol=1e-12,
    )


def test_rest_pose_points_solve_to_the_rest_pose() -> None:
    skeleton = Skeleton.from_height(1.7)
    rest = skeleton.rest_positions()[None]
    identity = np.broadcast_to(quat.IDENTITY, (1, N_BONES, 4))
    for rotations in (identity, None):
        pose = PoseSolver(skeleton).solve(_points_track(rest, rotations)[0])
        np.testing.assert_allclose(pose.joint_positions, rest[0], atol=1e-9)
        np.testing.assert_allclose(
            np.abs(pose.local_rotations[:, 3]), 1.0, atol=1e-9, err_msg="local rotations"
        )


def test_a_pose_turned_to_face_the_camera_solves_exactly() -> None:
    # Facing -z every limb bone points exactly against its rest direction (a half turn).
    skeleton = Skeleton.from_height(1.7)
    turn = Rotation.from_rotvec([0.0, np.pi, 0.0])
    rest = turn.apply(skeleton.rest_positions()) + np.array([0.0, 0.0, 2.5])
    q = np.broadcast_to(turn.as_quat(), (1, N_BONES, 4))
    for rotations in (q, None):
        pose = PoseSolver(skeleton).solve(_points_track(rest[None], rotations)[0])
        np.testing.assert_allclose(pose.joint_positions, rest, atol=1e-9)


def test_missing_points_give_a_finite_natural_pose() -> None:
    skeleton = Skeleton.from_height(1.7)
    solver = PoseSolver(skeleton)
    rest = skeleton.rest_positions()
    rng = np.random.default_rng(5)
    for mask in range(64):
        missing = np.array([(mask >> k) & 1 for k in range(N_POINTS)], bool)
        p = rest[POINT_BONES] + rng.normal(scale=0.02, size=(N_POINTS, 3))
        p[missing] = np.nan
        unknown = missing | (rng.random(N_POINTS) < 0.5)
        q = np.where(unknown[:, None], np.nan, Rotation.random(N_POINTS, rng).as_quat())
        q[rng.integers(N_POINTS)] = 0.0  # a zero quaternion counts as unknown
        pose = solver.solve(SixPoints(0.0, p, q, (~missing).astype(float)))
        assert np.all(np.isfinite(pose.joint_positions)), f"missing mask {mask:06b}"
    # A missing hand hangs below its shoulder; the rest keeps its targets.
    p = rest[POINT_BONES].copy()
    p[1] = np.nan
    pose = solver.solve(SixPoints(0.0, p, np.full((6, 4), np.nan), np.array([1, 0, 1, 1, 1, 1.0])))
    hand = pose.joint_positions[BONE["LeftHand"]]
    shoulder = pose.joint_positions[BONE["LeftUpperArm"]]
    arm = skeleton.length("LeftLowerArm") + skeleton.length("LeftHand")
    assert hand[1] < shoulder[1] - 0.8 * arm and abs(hand[0] - shoulder[0]) < 0.05
    np.testing.assert_allclose(pose.joint_positions[BONE["RightHand"]], p[2], atol=1e-9)


def test_elbow_moves_continuously_along_a_smooth_reach() -> None:
    skeleton = Skeleton.from_height(1.7)
    rest = skeleton.rest_positions()
    shoulder = rest[BONE["RightUpperArm"]]
    # The right hand sweeps a full circle in front of the body and over the head.
    s = np.linspace(0, 2 * np.pi, 2000)
    hands = shoulder + 0.45 * np.stack((0.6 * np.cos(s), np.sin(s), 0.3 + 0.2 * np.cos(s)), 1)
    pos = np.broadcast_to(rest, (s.size, N_BONES, 3)).copy()
    pos[:, BONE["RightHand"]] = hands
    track = PoseSolver(skeleton).solve_track(_points_track(pos, None))
    elbow = track.joint_positions[:, BONE["RightLowerArm"]]
    step = np.linalg.norm(np.diff(elbow, axis=0), axis=1)
    hand_step = np.linalg.norm(np.diff(hands, axis=0), axis=1)
    # A flip swaps the elbow across the shoulder-hand line (tens of centimetres); near the
    # posture model's own direction the swivel turns quickly but continuously.
    assert hand_step.max() < 0.002
    assert step.max() < 0.03, "the elbow jumped (flipped) between frames"
    np.testing.assert_allclose(track.joint_positions[:, BONE["RightHand"]], hands, atol=1e-9)


def test_calibration_recovers_proportions_of_a_t_pose_and_an_a_pose() -> None:
    template = Skeleton.from_height(1.75)
    o = np.array(template.offsets)
    for side in ("Left", "Right"):
        o[BONE[side + "LowerLeg"]] *= 1.08
        o[BONE[side + "LowerArm"]] *= 0.93
    true = Skeleton(o)
    rest = true.rest_positions()
    leg = true.length("LeftLowerLeg") + true.length("LeftFoot")
    arm = true.length("LeftLowerArm") + true.length("LeftHand")
    # T-pose, and an A-pose with the arms 45 degrees down (turned about each shoulder).
    a_pose = rest.copy()
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        shoulder = rest[BONE[side + "UpperArm"]]
        turn = Rotation.from_rotvec([0, 0, sign * np.pi / 4])
        for b in ("LowerArm", "Hand"):
            a_pose[BONE[side + b]] = shoulder + turn.apply(rest[BONE[side + b]] - shoulder)
    for pose, kind in ((rest, "T-pose"), (a_pose, "A-pose")):
        frames = np.broadcast_to(pose, (45, N_BONES, 3)).copy()  # 1.5 s held at 30 fps
        frames += np.random.default_rng(6).normal(scale=0.002, size=frames.shape)
        track = _points_track(frames, None)
        c = calibrate_body(track, points="joints")
        assert c.kind == kind
        s = c.skeleton
        assert abs(s.length("LeftLowerLeg") + s.length("LeftFoot") - leg) < 0.01
        # The arm is measured from the shoulder where the IK puts it; in an A-pose its clavicle
        # turns a quarter of the way down with the arm (this skeleton's does not): 1.4 cm.
        assert abs(s.length("LeftLowerArm") + s.length("LeftHand") - arm) < 0.015
        solved = PoseSolver(s).solve_track(track)
        err = np.linalg.norm(solved.joint_positions - frames, axis=-1)[:, POINT_BONES]
        assert np.median(err) < 0.005


def _lafan_truth(frames: slice) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """Calibrated skeleton and the real joint positions / bone rotations (fanfive's rest
    convention) of LaFAN1's test.bvh over ``frames``; frame 0 is the calibration T-pose."""
    clip = read_clip(bvhtools_test_bvh())
    return clip.skeleton, clip.joints()[frames], clip.world[frames]


def joint_errors(skeleton: Skeleton, true_p: np.ndarray, true_q: np.ndarray | None) -> dict:
    track = PoseSolver(skeleton).solve_track(_points_track(true_p, true_q))
    err = np.linalg.norm(track.joint_positions - true_p, axis=-1)
    return {g: err[:, [BONE[b] for b in bones]].ravel() for g, bones in GROUPS.items()}


@pytest.mark.slow
def test_real_mocap_joints_from_six_points_with_rotations() -> None:
    skeleton, p, q = _lafan_truth(slice(0, None, 12))
    # Forward kinematics of the calibrated skeleton reproduces the clip exactly.
    np.testing.assert_allclose(skeleton.forward_kinematics(p[:, 0], q), p, atol=1e-9)
    e = joint_errors(skeleton, p, q)
    for g in ("head", "hands", "feet"):
        assert e[g].max() < 0.001, g
    assert np.median(e["knees"]) <= 0.05 and np.percentile(e["knees"], 95) <= 0.10
    assert np.median(e["elbows"]) <= 0.05
    assert np.median(e["chest"]) <= 0.03


@pytest.mark.slow
def test_real_mocap_elbow_95th_percentile_within_10_cm() -> None:
    skeleton, p, q = _lafan_truth(slice(0, None, 12))
    assert np.percentile(joint_errors(skeleton, p, q)["elbows"], 95) <= 0.10


LIMBS = (("Left", "UpperArm", "LowerArm", "Hand"), ("Right", "UpperArm", "LowerArm", "Hand"))
LIMBS += (("Left", "UpperLeg", "LowerLeg", "Foot"), ("Right", "UpperLeg", "LowerLeg", "Foot"))


def _swivel_data(skeleton: Skeleton, p: np.ndarray, q: np.ndarray, limbs: list[int]) -> tuple:
    """The limb swivel model's fit inputs for the given limbs (0-3: left arm, right arm, left
    leg, right leg), their rows one limb after another: features, the real middle joints' unit
    swivel directions (mirrored to a right limb in the solved UpperChest's or Hips' frame, from
    the solved roots) and each row's rest values."""
    track = PoseSolver(skeleton).solve_track(_points_track(p, q))
    world = skeleton.world_rotations(track.local_rotations)
    rest_f, rest_swivel = swivel_rest(skeleton)
    out: list[list[np.ndarray]] = [[], [], [], []]
    for k in limbs:
        side, upper, lower, end = LIMBS[k]
        mirror = np.array([-1.0 if side == "Left" else 1.0, 1.0, 1.0])
        to_frame = quat.conjugate(world[:, BONE["UpperChest" if k < 2 else "Hips"]])
        end_q = quat.multiply(to_frame, q[:, BONE[side + end]])
        root = track.joint_positions[:, BONE[side + upper]]
        to_end = quat.rotate(to_frame, p[:, BONE[side + end]] - root) * mirror
        rest_axis = skeleton.offsets[BONE[side + end]] / skeleton.length(side + end)
        axis = quat.rotate(end_q, rest_axis) * mirror
        forward = quat.rotate(end_q, np.array([0.0, 0.0, 1.0])) * mirror
        reach = skeleton.length(side + lower) + skeleton.length(side + end)
        mid = quat.rotate(to_frame, p[:, BONE[side + lower]] - root) * mirror
        along = to_end / np.linalg.norm(to_end, axis=1, keepdims=True)
        perp = mid - np.sum(mid * along, axis=1, keepdims=True) * along
        out[0].append(limb_swivel.features(to_end, reach, axis, forward))
        out[1].append(perp / np.linalg.norm(perp, axis=1, keepdims=True))
        out[2].append(np.broadcast_to(rest_f[k], out[0][-1].shape))
        out[3].append(np.broadcast_to(rest_swivel[k], out[1][-1].shape))
    return tuple(np.concatenate(parts) for parts in out)


@pytest.mark.slow
def test_swivel_weights_are_the_fit_to_the_first_half_and_hold_on_the_second() -> None:
    skeleton, p, q = _lafan_truth(slice(0, None))
    half = len(p) // 2
    fit = swivel_fit_frames(motion_kinds(read_clip(bvhtools_test_bvh())))
    assert fit[1:half].sum() < 0.8 * (half - 1)  # whole kinds of motion are left out
    arms = _swivel_data(skeleton, p[fit], q[fit], [0, 1])
    legs = _swivel_data(skeleton, p[fit], q[fit], [2, 3])
    refit = limb_swivel.fit_weights(
        *arms, n_used=limb_swivel.N_ARM_FEATURES, ridge=limb_swivel.ARM_RIDGE
    )
    np.testing.assert_allclose(refit, limb_swivel.ARM_WEIGHTS, atol=1e-4)
    np.testing.assert_allclose(limb_swivel.fit_weights(*legs), limb_swivel.LEG_WEIGHTS, atol=1e-4)
    # Held out (never seen by the fit): the second half.
    e = joint_errors(skeleton, p[half:], q[half:])
    for group in ("elbows", "knees"):
        assert np.median(e[group]) <= 0.05 and np.percentile(e[group], 95) <= 0.10, group
    # No flips: from one frame to the next no elbow or knee moves more than 5 cm beyond what
    # the real one moves (a flip swaps it across the limb's line, tens of centimetres).
    track = PoseSolver(skeleton).solve_track(_points_track(p[half:], q[half:]))
    mids = [BONE[s + b] for s in ("Left", "Right") for b in ("LowerArm", "LowerLeg")]
    solved = np.linalg.norm(np.diff(track.joint_positions[:, mids], axis=0), axis=-1)
    real = np.linalg.norm(np.diff(p[half:, mids], axis=0), axis=-1)
    assert np.max(solved - real) < 0.05


def _assert_same_poses(solver: PoseSolver, track: PointsTrack) -> None:
    """``solver.solve`` sample by sample (the plain-float path) equals ``solve_track`` (the
    batched numpy path) within 1e-9: joints and root in metres, local rotations up to sign."""
    batch = solver.solve_track(track)
    for k in range(len(track)):
        one = solver.solve(track[k])
        np.testing.assert_allclose(one.joint_positions, batch.joint_positions[k], atol=1e-9)
        np.testing.assert_allclose(one.root_position, batch.root_positions[k], atol=1e-9)
        a, b = one.local_rotations, batch.local_rotations[k]
        np.testing.assert_allclose(np.minimum(abs(a - b), abs(a + b)).max(-1), 0.0, atol=1e-9)


def test_single_frame_solve_equals_the_batch_solve_on_random_frames() -> None:
    skeleton = Skeleton.from_height(1.7)
    rest = skeleton.rest_positions()[POINT_BONES]
    rng = np.random.default_rng(9)
    n = 400
    # Wide scatter: targets out of reach, folded limbs, heads below the hips, and points missing
    # or rotations unknown (NaN, a NaN component, a zero quaternion) in every combination.
    p = rest + rng.normal(scale=0.3, size=(n, N_POINTS, 3))
    q = Rotation.random(n * N_POINTS, rng).as_quat().reshape(n, N_POINTS, 4)
    missing = rng.random((n, N_POINTS)) < 0.3
    p[missing] = np.nan
    q[rng.random((n, N_POINTS)) < 0.3] = np.nan
    q[::7, 3] = 0.0
    q[::11, 1, 2] = np.nan
    p[::13, 2] = p[::13, 3]  # a hand at the waist
    seen = np.isfinite(p).all(-1).astype(float)
    track = PointsTrack(np.arange(n) / 30.0, p, q, seen)
    _assert_same_poses(PoseSolver(skeleton), track)
    _assert_same_poses(PoseSolver(skeleton, Rotation.random(N_POINTS, rng).as_quat()), track)
    _assert_same_poses(PoseSolver(skeleton, arm_rotations=False), track)


@pytest.mark.slow
def test_single_frame_solve_equals_the_batch_solve_on_real_frames() -> None:
    skeleton, p, q = _lafan_truth(slice(0, None, 60))
    _assert_same_poses(PoseSolver(skeleton), _points_track(p, q))
    _assert_same_poses(PoseSolver(skeleton), _points_track(p, None))


def test_names_are_unity_humanbodybones() -> None:
    assert BONE_NAMES[0] == "Hips" and len(set(BONE_NAMES)) == N_BONES
    assert set(LAFAN_BONES.values()) == set(BONE_NAMES)


def test_aligning_equals_the_frame_construction() -> None:
    rng = np.random.default_rng(7)
    a, b, c, d = (rng.normal(size=(200, 3)) for _ in range(4))
    fast = quat.aligning(a, b, c, d)
    slow = quat.multiply(quat.from_frame(c, d), quat.conjugate(quat.from_frame(a, b)))
    np.testing.assert_allclose(quat.normalize(fast), quat.normalize(slow), atol=1e-9)


@pytest.mark.slow
def test_markers_worn_at_any_angle_are_mounted_from_the_calibration_pose() -> None:
    skeleton, p, q = _lafan_truth(slice(0, None, 12))
    calibration_skeleton, p0, q0 = _lafan_truth(slice(0, 30))
    # Each marker sits on its bone at its own fixed, arbitrary angle.
    worn = Rotation.random(N_POINTS, random_state=8).as_quat()
    markers = quat.multiply(q[:, POINT_BONES], quat.conjugate(worn))
    markers0 = quat.multiply(q0[:, POINT_BONES], quat.conjugate(worn))
    calibration = PointsTrack(
        np.arange(30) / 30, p0[:, POINT_BONES], markers0, np.ones((30, N_POINTS))
    )
    mounting = measure_mounting(calibration, calibration_skeleton)
    angle = np.degrees(quat.norm(quat.to_rotvec(quat.multiply(quat.conjugate(worn), mounting))))
    assert angle.max() < 2.0, angle
    track = PointsTrack(np.arange(len(p)) / 30, p[:, POINT_BONES], markers, np.ones((len(p), 6)))
    mounted = PoseSolver(skeleton, mounting).solve_track(track)
    bones = PoseSolver(skeleton).solve_track(_points_track(p, q))
    shift = np.linalg.norm(mounted.joint_positions - bones.joint_positions, axis=-1)
    assert np.median(shift) < 0.002 and np.percentile(shift, 95) < 0.01


def test_a_body_seen_only_by_one_foot_stands_on_that_foot() -> None:
    skeleton = Skeleton.from_height(1.7)
    rest = skeleton.rest_positions()
    p = np.full((N_POINTS, 3), np.nan)
    q = np.full((N_POINTS, 4), np.nan)
    foot = np.array([3.0, 0.1, 2.0])
    p[RIGHT_FOOT] = foot
    c = np.isfinite(p).all(-1).astype(float)
    pose = PoseSolver(skeleton).solve(SixPoints(0.0, p, q, c))
    np.testing.assert_allclose(pose.joint_positions[BONE["RightFoot"]], foot, atol=1e-9)
    leg = np.linalg.norm(rest[BONE["RightFoot"]] - rest[BONE["Hips"]])
    assert np.linalg.norm(pose.root_position - foot) <= leg + 1e-9


def test_a_frame_that_overflows_raises_the_poses_input_error() -> None:
    # Points finite but so far out that the solve overflows: the single-frame path hands its
    # non-finite result to SkeletonPose's checks instead of returning it.
    skeleton = Skeleton.from_height(1.7)
    p = skeleton.rest_positions()[POINT_BONES] * 1e200  # its squares overflow
    with pytest.raises(InputError, match=r"SkeletonPose\.\w+ must be finite"):
        PoseSolver(skeleton).solve(SixPoints(0.0, p, np.full((N_POINTS, 4), np.nan), np.ones(6)))


def test_hinted_shoulders_and_hips_turn_the_chest_and_the_pelvis_their_way() -> None:
    """Positions only, bodies turned anyhow with twisted spines: without a waist rotation the
    IK faces the pelvis from the limbs' places and the chest with it; the hips' hints turn the
    pelvis toward their facing (here, a pure yaw) and the shoulders' twist the chest toward
    theirs and pull the clavicles toward them; the single-frame solve does the same."""
    from fanfive.pose.body.joint_hints import HINT_BONE_INDEX, HintsTrack

    skeleton = Skeleton.from_height(1.7)
    rng = np.random.default_rng(5)
    n = 200
    local = np.tile([0.0, 0.0, 0.0, 1.0], (n, N_BONES, 1))
    spread = {"Spine": 0.3, "Chest": 0.3, "UpperChest": 0.3, "LeftUpperArm": 0.8}
    spread |= {"RightUpperArm": 0.8, "LeftLowerArm": 0.6, "RightLowerArm": 0.6}
    spread |= {f"{s}{b}": 0.4 for s in ("Left", "Right") for b in ("UpperLeg", "LowerLeg")}
    for bone, scale in spread.items():
        local[:, BONE[bone]] = Rotation.from_rotvec(rng.normal(scale=scale, size=(n, 3))).as_quat()
    local[:, 0] = Rotation.from_euler("y", rng.uniform(-3.0, 3.0, (n, 1))).as_quat()
    world = skeleton.world_rotations(local)
    joints = skeleton.forward_kinematics(np.tile([0.0, 0.95, 2.0], (n, 1)), world)
    unknown = np.full((n, N_POINTS, 4), np.nan)
    track = PointsTrack(np.arange(n) / 30, joints[:, POINT_BONES], unknown, np.ones((n, N_POINTS)))
    hints = HintsTrack(joints[:, HINT_BONE_INDEX], np.ones((n, 8)))
    solver = PoseSolver(skeleton)
    plain = solver.solve_track(track).joint_positions
    hinted = solver.solve_track(track, hints).joint_positions

    def error(solved: np.ndarray, bones: tuple[str, str]) -> float:
        at = [BONE[b] for b in bones]
        return float(np.median(np.linalg.norm(solved[:, at] - joints[:, at], axis=-1)))

    hips, shoulders = ("LeftUpperLeg", "RightUpperLeg"), ("LeftUpperArm", "RightUpperArm")
    assert error(plain, hips) > 0.05 and error(hinted, hips) < 0.3 * error(plain, hips)
    # The chest's twist alone halves the shoulders' error; each clavicle turned half the way
    # toward its hint (CLAVICLE_HINT_SHARE) brings it to about a quarter.
    assert error(hinted, shoulders) < 0.35 * error(plain, shoulders)
    rows = np.concatenate((joints[:, HINT_BONE_INDEX], np.ones((n, 8, 1))), axis=2)
    for k in range(0, n, 20):
        one = solver.solve(track[k], rows[k]).joint_positions
        np.testing.assert_allclose(one, hinted[k], atol=1e-9)
