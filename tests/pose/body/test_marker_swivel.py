"""The arms' swivel models fitted to the calibrated path (with the hands' rotations, and from
positions alone): each is the fit its module describes, and on bodies and motions no fit saw
each places the elbows better than what it replaced (the model fitted to true bones, the fixed
posture) does through the same path."""

from __future__ import annotations

import numpy as np
import pytest

from fanfive.pose.body import limb_swivel
from fanfive.pose.body.ik import PoseSolver
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.skeleton import BONE
from fanfive.pose.body.solve import solve_points
from fanfive.pose.evaluation.body import STRIDE
from fanfive.pose.evaluation.body_motion import (
    HELD_OUT_KINDS,
    MOTION_KINDS,
    make_bodies,
    motion_kinds,
    perform,
    read_clip,
)
from fanfive.pose.evaluation.swivel_fit import fit_arm_weights, fit_position_weights, fit_rows

from data_cache import bvhtools_test_bvh

ELBOWS = [BONE["LeftLowerArm"], BONE["RightLowerArm"]]
KNEES = [BONE["LeftLowerLeg"], BONE["RightLowerLeg"]]


@pytest.mark.slow
def test_marker_arm_weights_are_the_fit_on_tuning_bodies_through_the_users_path() -> None:
    clip = read_clip(bvhtools_test_bvh(), STRIDE)
    rows = fit_rows(clip)
    assert sum(len(r[0]) for r in rows) > 20_000
    refit = fit_arm_weights(rows)
    np.testing.assert_allclose(refit, limb_swivel.MARKER_ARM_WEIGHTS, atol=2e-4)


@pytest.mark.slow
@pytest.mark.parametrize("limbs", ["arms", "legs"])
def test_position_weights_are_the_fit_on_tuning_bodies_from_positions_alone(limbs: str) -> None:
    clip = read_clip(bvhtools_test_bvh(), STRIDE)
    refit = fit_position_weights(fit_rows(clip, rotations=False, limbs=limbs))
    constants = {"arms": limb_swivel.POSITION_ARM_WEIGHTS, "legs": limb_swivel.POSITION_LEG_WEIGHTS}
    np.testing.assert_allclose(refit, constants[limbs], atol=2e-4)


def _unseen_frames(clip) -> np.ndarray:
    """The clip's frames no fit saw: its second half and the held-out kinds of motion."""
    kinds = motion_kinds(clip)
    held = np.isin(kinds, [MOTION_KINDS.index(k) for k in HELD_OUT_KINDS])
    return (np.arange(len(kinds)) >= len(kinds) // 2) | held


def _errors(p, joints: np.ndarray, unseen: np.ndarray, bones: list[int] = ELBOWS) -> np.ndarray:
    scored = (p.clip_frame >= 0) & unseen[np.maximum(p.clip_frame, 0)]
    return np.linalg.norm(joints[scored][:, bones] - p.joints[scored][:, bones], axis=-1)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("limbs", "name", "bones"),
    [("arms", "POSITION_ARM_WEIGHTS", ELBOWS), ("legs", "POSITION_LEG_WEIGHTS", KNEES)],
)
def test_from_positions_alone_unseen_joints_are_better_than_the_posture_alone(
    monkeypatch: pytest.MonkeyPatch, limbs: str, name: str, bones: list[int]
) -> None:
    clip = read_clip(bvhtools_test_bvh(), STRIDE)
    unseen = _unseen_frames(clip)
    medians: dict[str, list[float]] = {"model": [], "posture": []}
    models = (("model", getattr(limb_swivel, name)), ("posture", np.zeros((3, 3))))
    for body in make_bodies(4, held_out=True):
        p = perform(clip, body, "T-pose", rotations=False)
        head = parse_head_marker(body.head_marker)
        for model, weights in models:
            monkeypatch.setattr(limb_swivel, name, weights)
            joints = solve_points(p.points, head_place=head).poses.joint_positions
            medians[model].append(float(np.median(_errors(p, joints, unseen, bones))))
    print(f"positions only, {limbs}' middle joints, median by body:", medians)
    assert np.median(medians["model"]) < np.median(medians["posture"])


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["T-pose", "none"])
def test_calibrated_markers_place_unseen_elbows_better_with_their_own_model(kind: str) -> None:
    clip = read_clip(bvhtools_test_bvh(), STRIDE)
    unseen = _unseen_frames(clip)
    medians = {"marker": [], "bone": []}
    p95s = {"marker": [], "bone": []}
    for body in make_bodies(4, held_out=True):
        p = perform(clip, body, kind)
        solved = solve_points(p.points, head_place=parse_head_marker(body.head_marker))
        cal = solved.calibration
        bone_model = PoseSolver(cal.skeleton, cal.mounting, cal.marker_offsets)
        for name, joints in (
            ("marker", solved.poses.joint_positions),
            ("bone", bone_model.solve_track(p.points).joint_positions),
        ):
            e = _errors(p, joints, unseen)
            medians[name].append(np.median(e))
            p95s[name].append(np.percentile(e, 95))
    for name in ("marker", "bone"):
        print(f"{kind} {name} model: elbows", np.round(medians[name], 3), np.round(p95s[name], 3))
    # Over the bodies (one body from ordinary motion is worse: 8.6 against 8.1 cm).
    assert np.median(medians["marker"]) < np.median(medians["bone"])
    assert np.median(p95s["marker"]) < np.median(p95s["bone"])
