"""Body calibration from what users do, the calibration file, marker places and joint hints.

The accuracy figures on retargeted bodies come from ``fanfive body-accuracy`` (the whole set, a
minute or two); here a small subset checks the same path: LaFAN1's test.bvh (bvhtools 1.6.0,
fetched at run time, never committed) retargeted onto one held-out body.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, PointsTrack, write_points_csv
from fanfive.capture.synthetic.performer import JOINT_NAMES, Performer
from fanfive.control.commands.cli import main
from fanfive.pose.body import limb_swivel
from fanfive.pose.body.body_calibration import calibrate_body
from fanfive.pose.body.calibration_file import read_calibration, write_calibration
from fanfive.pose.body.ik import PoseSolver
from fanfive.pose.body.joint_hints import HINT_BONE_INDEX, HintsTrack
from fanfive.pose.body.marker_placement import marker_offsets, parse_head_marker
from fanfive.pose.body.skeleton import BONE, N_BONES, POINT_BONES, Skeleton
from fanfive.pose.evaluation.body import model_hints, score
from fanfive.pose.evaluation.body_motion import make_bodies, perform, read_clip
from fanfive.pose.evaluation.body_reference import SYNTHETIC_HEIGHTS_M, synthetic_heights_row

from data_cache import bvhtools_test_bvh


def _synthetic(
    height: float, script: str, seconds: float = 12.0, head_marker: str = "forehead"
) -> PointsTrack:
    performer = Performer(script, height=height, head_marker=head_marker)
    pose = performer.pose(np.arange(0, seconds, 1 / 30))
    return PointsTrack(pose.t, pose.points, pose.marker_rotations, np.ones((len(pose.t), 6)))


@pytest.mark.parametrize("height", [1.55, 1.90])
def test_synthetic_performers_height_within_2_cm_from_their_a_pose(height: float) -> None:
    c = calibrate_body(_synthetic(height, "session"))
    assert c.kind == "A-pose"
    assert abs(c.skeleton.height - height) < 0.02, c.line()


def test_ordinary_motion_without_a_pose_is_calibrated_and_says_so() -> None:
    c = calibrate_body(_synthetic(1.70, "show"))
    assert c.kind == "motion" and "ordinary motion" in c.line()
    assert c.sure in ("medium", "low")
    assert abs(c.skeleton.height - 1.70) < 0.05, c.line()


def test_head_marker_places_parse_and_a_bad_one_is_named() -> None:
    np.testing.assert_allclose(parse_head_marker("0,0.1,0.05"), [0, 0.1, 0.05])
    assert parse_head_marker("crown")[1] > parse_head_marker("forehead")[1]
    with pytest.raises(InputError, match="--head-marker 'ear'"):
        parse_head_marker("ear")


def test_calibration_file_round_trips_exactly_and_names_a_bad_field(tmp_path: Path) -> None:
    c = calibrate_body(_synthetic(1.65, "session", 4.0))
    path = tmp_path / "me.json"
    write_calibration(path, c, "--save-calibration")
    back = read_calibration(path)
    np.testing.assert_array_equal(back.skeleton.offsets, c.skeleton.offsets)
    np.testing.assert_array_equal(back.mounting, c.mounting)
    np.testing.assert_array_equal(back.marker_offsets, c.marker_offsets)
    assert back.kind == c.kind
    assert back.wrists_free == c.wrists_free is True  # the synthetic performer's palms
    doc = json.loads(path.read_text())
    doc["bones"]["LeftHand"] = [1.0, "x", 0.0]
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"bones\.LeftHand"):
        read_calibration(path)


def test_solve_saves_a_calibration_that_reuse_reproduces(tmp_path: Path, capsys) -> None:
    csv = tmp_path / "points.csv"
    write_points_csv(csv, _synthetic(1.65, "session", 4.0))
    cal, first, again = tmp_path / "cal.json", tmp_path / "a.bvh", tmp_path / "b.bvh"
    assert main(["solve", str(csv), "--out", str(first), "--save-calibration", str(cal)]) == 0
    assert "calibration from A-pose held" in capsys.readouterr().out
    assert main(["solve", str(csv), "--out", str(again), "--calibration", str(cal)]) == 0
    assert first.read_text() == again.read_text()
    cal.write_text("{}")
    assert main(["solve", str(csv), "--out", str(again), "--calibration", str(cal)]) == 2


def test_single_frame_solve_equals_the_batch_with_marker_offsets_and_hints() -> None:
    skeleton = Skeleton.from_height(1.7)
    rng = np.random.default_rng(11)
    n = 150
    local = Rotation.from_rotvec(rng.normal(scale=0.4, size=(n * N_BONES, 3))).as_quat()
    world = skeleton.world_rotations(local.reshape(n, N_BONES, 4))
    joints = skeleton.forward_kinematics(np.tile([0.0, 0.9, 2.0], (n, 1)), world)
    p = joints[:, POINT_BONES] + rng.normal(scale=0.02, size=(n, N_POINTS, 3))
    q = world[:, POINT_BONES].copy()
    q[rng.random((n, N_POINTS)) < 0.4] = np.nan
    h = joints[:, HINT_BONE_INDEX] + rng.normal(scale=0.03, size=(n, 8, 3))
    conf = np.where(rng.random((n, 8)) < 0.7, 0.9, 0.0)
    hints = HintsTrack(np.where(conf[..., None] > 0, h, np.nan), conf)
    track = PointsTrack(np.arange(n) / 30, p, q, np.ones((n, N_POINTS)))
    solver = PoseSolver(skeleton, None, marker_offsets(1.7))
    batch = solver.solve_track(track, hints)
    for k in range(n):
        row = np.concatenate((np.nan_to_num(hints.positions[k]), conf[k, :, None]), axis=1)
        one = solver.solve(track[k], row)
        np.testing.assert_allclose(one.joint_positions, batch.joint_positions[k], atol=1e-9)
    # A hinted elbow pulls the solved one toward it: closer than without the hint.
    plain = solver.solve_track(track)
    seen = conf[:, 2] > 0
    with_hint = np.linalg.norm(
        batch.joint_positions[seen, HINT_BONE_INDEX[2]] - h[seen, 2], axis=-1
    )
    without = np.linalg.norm(plain.joint_positions[seen, HINT_BONE_INDEX[2]] - h[seen, 2], axis=-1)
    assert np.median(with_hint) < np.median(without)


@pytest.mark.slow
def test_a_held_out_body_through_the_users_path() -> None:
    """One held-out body from test.bvh, A-pose start, through solve_points: the figures
    ``fanfive body-accuracy`` reports for it (the whole set is the command's)."""
    clip = read_clip(bvhtools_test_bvh(), stride=6)
    body = make_bodies(1, held_out=True)[0]
    p = perform(clip, body, "A-pose")
    s = score(p, body)
    assert "A-pose" in s.calibration
    assert abs(s.height_error) < 0.02
    # Measured 4.3 cm elbows (6.5 with the arms' swivel model of true bones; the issue asks
    # <= 4: not met without hints; see the README), 5.1 shoulders (fitted from the hands'
    # motion; 9-10 at the template's place), 3.1 knees (4.5 with the template's thigh share),
    # 2.8 hips; a regression past these fails.
    assert s.median("elbows") < 0.055 and s.median("shoulders") < 0.065
    assert s.median("knees") < 0.04 and s.p95("knees") < 0.08 and s.median("hips") < 0.035
    hinted = score(p, body, hints=model_hints(p, 1))
    assert hinted.median("elbows") <= 0.04 and hinted.median("knees") <= 0.04
    assert hinted.median("shoulders") < s.median("shoulders")


def test_body_accuracy_reports_the_synthetic_heights_it_measured() -> None:
    """The report's line gives each head-marker place's calibrated heights, as calibrated here
    told the place, and the worst of them against the built ones."""
    line = synthetic_heights_row()
    for place in ("forehead", "crown", "cap"):
        got = [
            calibrate_body(
                _synthetic(height, "session", head_marker=place),
                head_place=parse_head_marker(place),
            ).skeleton.height
            for height in SYNTHETIC_HEIGHTS_M
        ]
        worst = max(abs(g - h) for g, h in zip(got, SYNTHETIC_HEIGHTS_M, strict=True))
        each = ", ".join(f"{g:.3f}" for g in got)
        assert f"{place} {each} m (worst {worst * 100:.1f} cm)" in line


def test_hands_that_turn_freely_about_the_wrists_leave_the_elbows_to_the_wrists_places() -> None:
    """fanfive's synthetic performer turns its palms by script, not with its forearms: the arm
    fit says its wrists are free, and its elbows, placed from the wrists' places alone, are
    nearer the true ones than where the hands' rotations would point them."""
    seconds = 20.0
    t = np.arange(0.0, seconds, 1 / 30)
    pose = Performer("session", height=1.75).pose(t)
    track = PointsTrack(pose.t, pose.points, pose.marker_rotations, np.ones((len(t), N_POINTS)))
    c = calibrate_body(track)
    assert c.wrists_free and "elbows from the wrists' places" in c.line()
    elbows = [JOINT_NAMES.index(f"{side}_elbow") for side in ("left", "right")]
    solved = [BONE[f"{side}LowerArm"] for side in ("Left", "Right")]
    late = t > 6.0  # after the calibration pose and the first moves

    def median_error(solver: PoseSolver) -> float:
        j = solver.solve_track(track).joint_positions
        return float(
            np.median(np.linalg.norm(j[late][:, solved] - pose.joints[late][:, elbows], axis=-1))
        )

    free = median_error(c.solver())
    marker_model = limb_swivel.MARKER_ARM_WEIGHTS
    turned = median_error(PoseSolver(c.skeleton, c.mounting, c.marker_offsets, marker_model))
    print(f"synthetic performer's elbows: {free * 100:.1f} cm from the wrists' places,")
    print(f"  {turned * 100:.1f} cm where the hands' rotations point them")
    assert free < 0.06 and free < 0.7 * turned


def test_a_pose_models_points_are_calibrated_at_the_joints_they_stand_for() -> None:
    """A pose model's six points are landmarks: the wrists and ankles are joints, but its waist
    is the hip joints' midpoint and its head the ears'. Calibrated as such (``points="model"``)
    a held T-pose of the template skeleton gives its height and its hip joints; taken as the
    joints themselves, the ears make the body some 10 cm too tall."""
    from fanfive.pose.body.marker_placement import MODEL_PLACES, point_offsets

    skeleton = Skeleton.from_height(1.70)
    rest = skeleton.rest_positions()
    hips = 0.5 * (rest[BONE["LeftUpperLeg"]] + rest[BONE["RightUpperLeg"]])
    np.testing.assert_allclose(MODEL_PLACES[3], hips - rest[BONE["Hips"]], atol=5e-4)
    landmarks = rest[list(POINT_BONES)].copy()
    landmarks[3] = hips
    landmarks[0] = rest[BONE["Head"]] + MODEL_PLACES[0]
    n = 45  # 1.5 s held at 30 fps
    positions = np.broadcast_to(landmarks, (n, N_POINTS, 3)).copy()
    positions += np.random.default_rng(2).normal(scale=0.002, size=positions.shape)
    track = PointsTrack(
        np.arange(n) / 30.0, positions, np.full((n, N_POINTS, 4), np.nan), np.ones((n, N_POINTS))
    )
    model = calibrate_body(track, points="model")
    assert model.kind == "T-pose" and abs(model.skeleton.height - 1.70) < 0.01
    np.testing.assert_allclose(model.marker_offsets, point_offsets(1.70, None, "model"), atol=0.003)
    solved = model.solver().solve_track(track).joint_positions
    legs = [BONE["LeftUpperLeg"], BONE["RightUpperLeg"]]
    assert np.abs(solved[:, legs] - rest[legs]).max() < 0.01
    as_joints = calibrate_body(track, points="joints")
    assert as_joints.skeleton.height - 1.70 > 0.08
