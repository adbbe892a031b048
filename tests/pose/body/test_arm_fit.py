"""Shoulders and arm segments from the hands' motion (fanfive.pose.body.arm_fit).

On synthetic arms with known joints the fit finds the shoulder, the upper arm and the forearm
the joints were built with, from a template 8 cm off; through the user's path (solve_points on
LaFAN1's test.bvh retargeted onto a tuning body, fetched at run time) the solved shoulders are
nearer the true ones than the template places them.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.pose.body import arm_fit, body_calibration
from fanfive.pose.body.arm_fit import fit_arms
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.solve import solve_points
from fanfive.pose.evaluation.body import score
from fanfive.pose.evaluation.body_motion import make_bodies, perform, read_clip

from data_cache import bvhtools_test_bvh

_MIRROR = np.array([-1.0, 1.0, 1.0])


def _arms(
    rng: np.random.Generator,
    shoulder: np.ndarray,
    upper: float,
    elbow_in_hand: np.ndarray,
    n: int,
    noise: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Wrists (n, 2, 3) and hand rotations (n, 2, 4) of two arms whose elbows swing over the
    lower front quarter about their shoulders (the right one at ``shoulder``, the left its
    mirror), each hand at a random turn, its elbow at ``elbow_in_hand`` in the hand's frame;
    ``noise`` metres on the wrists."""
    wrists = np.empty((n, 2, 3))
    hands = np.empty((n, 2, 4))
    for side, mirror in ((0, _MIRROR), (1, np.ones(3))):
        down = rng.uniform(np.radians(10), np.radians(80), n)  # from straight down toward out
        ahead = rng.uniform(np.radians(-20), np.radians(60), n)  # swung forward
        direction = np.stack(
            (np.sin(down), -np.cos(down) * np.cos(ahead), np.cos(down) * np.sin(ahead)), axis=1
        )
        elbows = shoulder * mirror + upper * direction * mirror
        turn = Rotation.random(n, random_state=int(rng.integers(1 << 30)))
        wrists[:, side] = elbows - turn.apply(elbow_in_hand[side])
        wrists[:, side] += rng.normal(scale=noise, size=(n, 3))
        hands[:, side] = turn.as_quat()
    return wrists, hands


def test_the_sphere_fit_finds_a_known_shoulder_and_arm_from_a_template_8_cm_off() -> None:
    rng = np.random.default_rng(5)
    shoulder = np.array([0.19, 0.21, -0.01])
    upper, forearm = 0.31, 0.26
    habit = Rotation.from_rotvec([0.0, 0.35, 0.2])  # the wrist's usual bend, about 23 degrees
    right = habit.apply([-forearm, 0.0, 0.0])
    elbow_in_hand = np.stack((right * _MIRROR, right))
    wrists, hands = _arms(rng, shoulder, upper, elbow_in_hand, 300, 0.005)
    template = shoulder + np.array([-0.04, -0.06, 0.035])
    assert np.linalg.norm(template - shoulder) > 0.075
    fit = fit_arms(wrists, hands, template, 0.29, np.stack(([0.24, 0, 0], [-0.24, 0, 0])))
    assert fit is not None and fit.samples == arm_fit.MAX_SAMPLES
    # The weak priors toward the template cost about a centimetre here.
    assert np.linalg.norm(fit.shoulder - shoulder) < 0.02
    assert abs(fit.upper_arm - upper) < 0.015
    assert abs(fit.forearm - forearm) < 0.01
    assert fit.scatter < 0.01


def test_a_hand_that_turns_freely_about_the_wrist_is_refused() -> None:
    """The hand's rotation does not carry the forearm (each frame's elbow at a random place in
    the hand's frame): the model does not hold, and the fit says the wrists are free."""
    rng = np.random.default_rng(3)
    shoulder = np.array([0.19, 0.21, -0.01])
    v = np.stack(([0.25, 0.0, 0.0], [-0.25, 0.0, 0.0]))
    wrists, hands = _arms(rng, shoulder, 0.3, v, 300, 0.0)
    steady = fit_arms(wrists, hands, shoulder + 0.05, 0.3, v)
    assert steady is not None and np.linalg.norm(steady.shoulder - shoulder) < 0.02
    loose = Rotation.from_quat(hands.reshape(-1, 4)) * Rotation.random(600, random_state=4)
    free = fit_arms(wrists, loose.as_quat().reshape(300, 2, 4), shoulder + 0.05, 0.3, v)
    assert isinstance(free, arm_fit.WristsFree)
    assert free.scatter > arm_fit.MAX_SCATTER_M or free.bend_deg > arm_fit.MAX_WRIST_HABIT_DEG


def test_hands_that_keep_one_rotation_are_refused() -> None:
    """Wrists that move while their hands never turn (a scripted or a stuck marker): every
    elbow is its wrist moved by one vector and any shoulder fits, so the template stays; the
    same arms with their hands turning are fitted."""
    rng = np.random.default_rng(2)
    shoulder = np.array([0.19, 0.21, -0.01])
    v = np.stack(([0.25, 0.0, 0.0], [-0.25, 0.0, 0.0]))
    wrists, hands = _arms(rng, shoulder, 0.3, v, 300, 0.0)
    assert fit_arms(wrists, hands, shoulder + 0.05, 0.3, v) is not None
    still = np.broadcast_to(Rotation.from_rotvec([0.1, 0.2, 0.0]).as_quat(), (300, 2, 4))
    assert arm_fit._turn_spread(still[:, 0]) < 1e-6 < arm_fit.min_turn(0.25)
    assert fit_arms(wrists, still, shoulder + 0.05, 0.3, v) is None


def test_too_few_known_hand_rotations_leave_the_template() -> None:
    rng = np.random.default_rng(1)
    v = np.stack(([0.25, 0, 0], [-0.25, 0, 0]))
    wrists, hands = _arms(rng, np.array([0.2, 0.2, 0.0]), 0.3, v, 40, 0.0)
    hands[arm_fit.MIN_SAMPLES - 20 :] = np.nan
    assert fit_arms(wrists, hands, np.array([0.2, 0.2, 0.0]), 0.3, v) is None


@pytest.mark.slow
def test_the_solves_shoulders_are_nearer_the_true_ones_than_the_templates(monkeypatch) -> None:
    """A tuning body from test.bvh, A-pose then its motion, through solve_points; the same with
    the fit switched off is the template's shoulders (measured 9-12 cm there, 4-5 cm fitted)."""
    clip = read_clip(bvhtools_test_bvh(), stride=6)
    body = make_bodies(1, held_out=False)[0]
    p = perform(clip, body, "A-pose")
    fitted = score(p, body)
    solved = solve_points(p.points, head_place=parse_head_marker(body.head_marker))
    assert "shoulders from the hands' motion" in solved.calibration.line()
    monkeypatch.setattr(body_calibration, "fit_arms", lambda *args: None)
    template = score(p, body)
    assert "shoulders from" not in template.calibration
    assert fitted.median("shoulders") < 0.06
    assert fitted.median("shoulders") < template.median("shoulders") - 0.03
    assert fitted.median("elbows") < template.median("elbows")
