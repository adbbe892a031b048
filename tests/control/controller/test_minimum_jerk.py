"""Minimum-jerk motion: the closed form, the exactly integrated feedback law, the tracker."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fanfive.capture.errors import InputError
from fanfive.control.controller.minimum_jerk import (
    PEAK_SPEED_FACTOR,
    MinimumJerkTracker,
    euler_step,
    feedback_jerk,
    feedback_step,
    horizon_system,
    horizon_transition,
    point_to_point,
    point_to_point_seed,
    step_response,
)

X0 = np.array([[0.1, 1.2, 0.4], [-0.3, 0.9, 0.5]])
XF = np.array([[0.4, 1.0, 0.4], [-0.3, 1.5, 0.2]])
T = 0.4


def hand(t: np.ndarray | float) -> np.ndarray:
    """A participant's hand waving (metres), shape (..., 1, 3) for times (...)."""
    t = np.asarray(t, dtype=float)[..., None]
    return np.stack(
        [
            0.2 + 0.15 * np.sin(2 * np.pi * 0.7 * t),
            1.3 + 0.08 * np.sin(2 * np.pi * 1.1 * t + 0.3),
            0.5 + 0.0 * t,
        ],
        axis=-1,
    )


def run(tracker: MinimumJerkTracker, times: np.ndarray, target) -> np.ndarray:
    """Positions (M, N, 3) of ``tracker`` updated at ``times`` with ``target(t)``."""
    return np.stack([tracker.update(t, target(t)).copy() for t in times])


def test_midpoint_at_half_duration():
    np.testing.assert_allclose(point_to_point(X0, XF, T, T / 2), (X0 + XF) / 2, atol=1e-15)


def test_peak_speed_is_1_875_D_over_T():
    times = np.linspace(0, T, 4001)[:, None, None]
    speed = np.linalg.norm(point_to_point(X0, XF, T, times, derivative=1), axis=-1)
    expected = PEAK_SPEED_FACTOR * np.linalg.norm(XF - X0, axis=-1) / T
    np.testing.assert_allclose(speed.max(axis=0), expected, rtol=1e-3)


def test_zero_speed_and_acceleration_at_both_ends():
    for t in (0.0, T):
        for derivative in (1, 2):
            np.testing.assert_allclose(point_to_point(X0, XF, T, t, derivative), 0.0, atol=1e-12)
    np.testing.assert_allclose(point_to_point(X0, XF, T, 0.0), X0)
    np.testing.assert_allclose(point_to_point(X0, XF, T, T), XF)


def test_velocity_and_acceleration_are_derivatives_of_position():
    times = np.linspace(0.01, T - 0.01, 50)[:, None, None]
    h = 1e-5
    for derivative in (1, 2):
        lo = point_to_point(X0, XF, T, times - h, derivative - 1)
        hi = point_to_point(X0, XF, T, times + h, derivative - 1)
        np.testing.assert_allclose(
            point_to_point(X0, XF, T, times, derivative), (hi - lo) / (2 * h), atol=1e-5
        )


def test_seed_form_equals_flash_hogan():
    times = np.linspace(-0.1, T + 0.1, 101)[:, None, None]
    np.testing.assert_allclose(
        point_to_point_seed(X0, XF, T, times), point_to_point(X0, XF, T, times), atol=1e-15
    )


def test_exact_step_starts_with_the_hoff_arbib_jerk():
    rng = np.random.default_rng(1)
    p, v, a, goal = rng.normal(size=(4, 5, 3))
    h = 1e-4
    _, _, a_h = feedback_step(p, v, a, goal, 0.3, h)
    _, _, a_2h = feedback_step(p, v, a, goal, 0.3, 2 * h)
    jerk0 = (-3 * a + 4 * a_h - a_2h) / (2 * h)  # second-order one-sided difference
    np.testing.assert_allclose(jerk0, feedback_jerk(p, v, a, goal, 0.3), rtol=1e-5, atol=1e-5)


def test_exact_steps_compose():
    rng = np.random.default_rng(2)
    p, v, a, goal = rng.normal(size=(4, 5, 3))
    one = feedback_step(p, v, a, goal, 0.35, 0.1)
    half = feedback_step(p, v, a, goal, 0.35, 0.04)
    two = feedback_step(*half, goal, 0.31, 0.06)
    np.testing.assert_allclose(np.stack(two), np.stack(one), atol=1e-12)


@pytest.mark.parametrize("fps", [10, 30, 90, 240])
def test_exact_feedback_reproduces_closed_form(fps):
    times = np.arange(0, 0.6, 1 / fps)
    tracker = MinimumJerkTracker(X0, period_s=T, duration_s=T)
    got = run(tracker, times, lambda t: XF)
    expected = point_to_point(X0, XF, T, times[:, None, None])
    assert np.abs(got - expected).max() < 1e-6


def test_literal_euler_drifts_from_closed_form_and_converges_with_frame_rate():
    errors = []
    for fps in (30, 240):
        times = np.arange(0, 0.6, 1 / fps)
        tracker = MinimumJerkTracker(X0, period_s=T, duration_s=T, integrator="euler")
        got = run(tracker, times, lambda t: XF)
        errors.append(np.abs(got - point_to_point(X0, XF, T, times[:, None, None])).max())
    assert errors[0] > 1e-3  # not exact
    assert errors[1] < errors[0] / 4  # first order: 8x the frame rate, ~8x smaller error


def test_constant_horizon_matches_the_ode():
    horizon, dt = 0.4, 1 / 30
    times = np.arange(0, 1.0, dt)
    tracker = MinimumJerkTracker(X0[:1], mode="constant_horizon", horizon_s=horizon)
    got = run(tracker, times, lambda t: XF[:1])
    a_matrix = horizon_system(horizon)
    e0 = (X0[0] - XF[0])[0]
    ode = solve_ivp(
        lambda t, y: a_matrix @ y, (0, times[-1]), [e0, 0, 0], t_eval=times, rtol=1e-11, atol=1e-13
    )
    np.testing.assert_allclose(got[:, 0, 0] - XF[0, 0], ode.y[0], atol=1e-9)


def test_constant_horizon_follows_a_ramp_goal_exactly():
    horizon, speed = 0.4, np.array([0.3, -0.1, 0.2])
    a_matrix = horizon_system(horizon)
    b = np.array([0.0, 0.0, 60 / horizon**3])

    def rhs(t, y):
        return np.concatenate([a_matrix @ y[i::3] + b * speed[i] * t for i in range(3)])[
            [0, 3, 6, 1, 4, 7, 2, 5, 8]
        ]

    times = np.arange(0, 0.8, 1 / 10)
    tracker = MinimumJerkTracker(np.zeros((1, 3)), mode="constant_horizon", horizon_s=horizon)
    got = run(tracker, times, lambda t: (speed * t)[None])
    ode = solve_ivp(rhs, (0, times[-1]), np.zeros(9), t_eval=times, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(got[:, 0], ode.y[:3].T, atol=1e-9)
    assert horizon_transition(horizon, 0.1) is horizon_transition(horizon, 0.1)


def test_euler_step_is_the_seed_update_in_its_order():
    p, v, a, goal = np.array([0.1]), np.array([0.2]), np.array([-0.5]), np.array([0.4])
    d, dt = 0.3, 1 / 30
    a1 = a - dt * (60 / d**3 * (p - goal) + 36 / d**2 * v + 9 / d * a)
    v1 = v + a1 * dt
    np.testing.assert_allclose(np.stack(euler_step(p, v, a, goal, d, dt)), [p + v1 * dt, v1, a1])


MODES = [
    ("feedback", "exact"),
    ("superposition", "exact"),
    ("constant_horizon", "exact"),
    ("feedback", "euler"),
    ("constant_horizon", "euler"),
]


def frame_rate_gap(mode: str, integrator: str) -> float:
    """Largest distance (m) between the avatar hand at 30 and at 240 fps at common times, on
    a waving hand; frames start off the schedule's instants so plans start between frames."""
    fine = 0.013 + np.arange(0, 8 * 90) / 240
    paths = []
    for times in (fine[::8], fine):
        tracker = MinimumJerkTracker(hand(0.013), mode=mode, integrator=integrator)
        paths.append(run(tracker, times, hand)[:: len(times) // 90])
    return float(np.linalg.norm(paths[0] - paths[1], axis=-1).max())


def test_default_mode_is_frame_rate_independent_on_a_moving_hand(figure):
    assert MinimumJerkTracker().mode == "feedback"
    gap = frame_rate_gap("feedback", "exact")
    figure(f"the tracker alone on a waving hand: 30 vs 240 fps within {1e3 * gap:.2f} mm")
    assert gap < 2e-3


def test_superposition_is_frame_rate_independent_on_a_moving_hand():
    assert frame_rate_gap("superposition", "exact") < 2e-3


def test_jittered_timestamps_follow_the_same_path():
    rng = np.random.default_rng(3)
    regular = np.arange(0, 3.0, 1 / 240)
    jittered = np.arange(0, 3.0, 1 / 30) + rng.uniform(0, 0.01, 90)  # 30 fps, 0-10 ms late
    jittered[0] = 0.0
    paths = [run(MinimumJerkTracker(hand(0.0)), times, hand) for times in (regular, jittered)]
    fine = np.array([np.interp(jittered, regular, paths[0][:, 0, i]) for i in range(3)]).T
    assert np.linalg.norm(fine - paths[1][:, 0], axis=-1).max() < 2e-3


@pytest.mark.parametrize("step_at", [0.2, 0.201])
def test_step_of_the_hand_settles_by_0_8_s_with_small_overshoot(step_at):
    settle, overshoot = step_response(0.3, fps=240, step_at_s=step_at)
    assert settle <= 0.8
    assert overshoot <= 0.05


def test_step_response_reports_a_hand_that_never_settles():
    settle, overshoot = step_response(0.3, fps=10, integrator="euler")  # unstable
    assert settle == np.inf
    assert overshoot > 1.0


def test_superposition_step_is_one_closed_form_from_the_next_instant():
    times = np.arange(0, 1.5, 1 / 90)
    tracker = MinimumJerkTracker(X0, mode="superposition")
    got = run(tracker, times, lambda t: XF if t >= 0.21 else X0)
    expected = point_to_point(X0, XF, T, times[:, None, None] - 0.4)
    np.testing.assert_allclose(got, expected, atol=1e-12)


@pytest.mark.parametrize("mode", ["feedback", "superposition", "constant_horizon"])
def test_adding_and_removing_rows_leaves_the_others_alone(mode):
    times = np.arange(0, 1.2, 1 / 60)

    def target(t):
        return hand(t)[0] + np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])

    alone = MinimumJerkTracker(target(0.0)[[0, 2]], mode=mode)
    reference = run(alone, times, lambda t: target(t)[[0, 2]])
    busy = MinimumJerkTracker(target(0.0), mode=mode)
    got = []
    for t in times:
        if np.isclose(t, 0.5):
            busy.remove(np.array([1]))
            assert busy.add(np.array([[9.0, 9.0, 9.0]] * 40)).tolist() == list(range(2, 42))
        elif np.isclose(t, 0.8):
            busy.remove(np.arange(len(busy)) >= 2)
        rows = [0, 1, 2] if len(busy) == 3 else [0, 2]
        extra = len(busy) - len(rows)
        full = np.vstack([target(t)[rows], np.full((extra, 3), 9.0)])
        got.append(busy.update(t, full)[[0, -1] if len(busy) == 3 else [0, 1]].copy())
    np.testing.assert_allclose(np.stack(got), reference, atol=1e-12)


def test_joining_row_is_at_rest_until_its_first_plan():
    tracker = MinimumJerkTracker(X0)
    tracker.update(0.0, XF)
    tracker.update(0.05, XF)
    tracker.add(np.array([[1.0, 1.0, 1.0]]))
    p = tracker.update(0.1, np.vstack([XF, [[2.0, 1.0, 1.0]]]))
    np.testing.assert_allclose(p[2], [1.0, 1.0, 1.0])
    p = tracker.update(0.3, np.vstack([XF, [[2.0, 1.0, 1.0]]]))
    assert 1.0 < p[2, 0] < 2.0


def test_unseen_target_keeps_the_previous_goal():
    blind = XF.copy()
    blind[1] = np.nan
    times = np.arange(0, 1.0, 0.05)
    seeing = run(MinimumJerkTracker(X0), times, lambda t: XF)
    got = run(MinimumJerkTracker(X0), times, lambda t: XF if t < 0.1 else blind)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, seeing, atol=1e-15)


def test_mistakes_are_input_errors():
    with pytest.raises(InputError, match="mode"):
        MinimumJerkTracker(mode="fast")
    with pytest.raises(InputError, match="period_s"):
        MinimumJerkTracker(period_s=0.0)
    tracker = MinimumJerkTracker(X0)
    with pytest.raises(InputError, match="target"):
        tracker.update(0.0, XF[:1])
    tracker.update(1.0, XF)
    with pytest.raises(InputError, match="backwards"):
        tracker.update(0.5, XF)
    with pytest.raises(InputError, match="range"):
        tracker.remove(np.array([5]))
    with pytest.raises(InputError, match="duration"):
        point_to_point(X0, XF, -1.0, 0.0)


@pytest.mark.parametrize(("mode", "integrator"), MODES)
def test_hand_at_rest_at_its_target_stays_exactly_put(mode, integrator):
    times = 0.013 + np.arange(0, 1.0, 1 / 240)  # the first plan starts at 0.2 s, between frames
    got = run(MinimumJerkTracker(X0, mode=mode, integrator=integrator), times, lambda t: X0)
    assert np.array_equal(got, np.broadcast_to(X0, got.shape))
