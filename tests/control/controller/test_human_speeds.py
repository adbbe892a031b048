"""Human hand speeds: the tracker's plans stay under the limit on the summed, overlapping motion;
no copy's hand is faster than the limit while the performer's hand is slower, over the demo's
40 copies and a 1000-copy crowd with joins and every interaction, sampled at 240 Hz."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from fanfive.capture.errors import InputError
from fanfive.capture.points import RIGHT_HAND, PointsTrack, read_points_csv
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.controller.minimum_jerk import (
    PEAK_SPEED_FACTOR,
    MinimumJerkTracker,
    limited_durations,
)
from fanfive.control.controller.placement import InFrontPlacement
from fanfive.control.crowd.simulated import SimulatedCrowd, parse_mix
from fanfive.fixtures import DEMO_RECORDING
from fanfive.pose.body.skeleton import Skeleton
from fanfive.pose.body.solve import solve_points

LIMIT = 2.0


def _speeds(positions: np.ndarray, fps: float) -> np.ndarray:
    return np.linalg.norm(np.diff(positions, axis=0), axis=-1) * fps


def _follow(targets, times, **options) -> np.ndarray:
    tracker = MinimumJerkTracker(targets[0], **options)
    return np.array([np.array(tracker.update(t, x)) for t, x in zip(times, targets, strict=True)])


def test_a_big_jump_is_slower_not_a_whip() -> None:
    """0.6 m in one 400 ms plan peaks at 1.875 * 0.6 / 0.4 = 2.8 m/s; limited, the plan lasts
    1.875 * D / v_max or more and peaks under 2 m/s; the hand still arrives, at rest."""
    fps = 1000.0
    times = np.arange(0.0, 2.0, 1 / fps)
    start, end = np.zeros((1, 3)), np.array([[0.6, 0.0, 0.0]])
    targets = [start if t < 0.1 else end for t in times]
    free = _follow(targets, times)
    limited = _follow(targets, times, max_speed=LIMIT)
    assert _speeds(free, fps).max() == pytest.approx(PEAK_SPEED_FACTOR * 0.6 / 0.4, rel=0.01)
    peak = _speeds(limited, fps).max()
    assert 0.9 * LIMIT < peak <= LIMIT
    np.testing.assert_allclose(limited[-1], end, atol=1e-9)


def test_the_check_is_on_the_summed_overlapping_motion() -> None:
    """A target stepping 0.4 m at every 200 ms instant: each 400 ms sub-movement alone would
    peak at 1.875 * 0.4 / 0.4 = 1.875 m/s, under the limit, but overlapping they add up
    (the unlimited hand goes over 2 m/s); limited, the sum stays under."""
    fps = 1000.0
    times = np.arange(0.0, 2.0, 1 / fps)
    steps = np.floor((times + 0.1) / 0.2)
    targets = [np.array([[0.4 * min(k, 6), 0.0, 0.0]]) for k in steps]
    assert PEAK_SPEED_FACTOR * 0.4 / 0.4 < LIMIT
    assert _speeds(_follow(targets, times), fps).max() > LIMIT
    assert _speeds(_follow(targets, times, max_speed=LIMIT), fps).max() <= LIMIT


def test_limited_durations_bound_the_whole_plan() -> None:
    """Random states and goals: each chosen plan, evaluated densely, stays under the limit (or
    is the slowest of the ladder when none does); plans that were fine keep 400 ms."""
    rng = np.random.default_rng(5)
    n = 2000
    e, v, a = rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.8, (n, 3)), rng.normal(0, 3, (n, 3))
    v *= np.minimum(1.0, 1.9 / np.linalg.norm(v, axis=1, keepdims=True))
    durations = limited_durations(e, v, a, 0.4, LIMIT)
    s = np.linspace(0, 1, 2001)[None, :, None]
    t = durations[:, None, None]
    de = s * s * (-30 + s * (60 - 30 * s))
    dv = 1 + s * s * (-18 + s * (32 - 15 * s))
    da = s * (1 + s * (-4.5 + s * (6 - 2.5 * s)))
    vel = e[:, None] * de / t + v[:, None] * dv + a[:, None] * da * t
    peak = np.linalg.norm(vel, axis=-1).max(axis=1)
    feasible = peak <= LIMIT * 1.0005
    assert feasible.mean() > 0.99
    assert np.all(durations >= 0.4)
    # A plan already under the limit at 400 ms keeps 400 ms.
    slow = limited_durations(0.1 * e, 0 * v, 0 * a, 0.4, LIMIT)
    np.testing.assert_array_equal(
        slow, np.where(1.875 * 0.1 * np.linalg.norm(e, axis=1) / 0.4 > LIMIT, slow, 0.4)
    )


def test_max_speed_needs_the_exact_feedback_tracker() -> None:
    with pytest.raises(InputError, match="max_speed"):
        MinimumJerkTracker(mode="superposition", max_speed=2.0)
    with pytest.raises(InputError, match="max_speed"):
        MinimumJerkTracker(max_speed=0.0)


def _demo_performer(fps: float) -> tuple[PointsTrack, Skeleton, list]:
    """The demo recording's performer (its truth, 30 fps) resampled at ``fps`` by cubic splines
    (positions; rotations as sign-aligned quaternions, renormalised), posed as `fanfive solve`
    does. (The truth, not the tracked points: the demo's tracking gives 30 fps.)"""
    truth = read_points_csv(DEMO_RECORDING / "truth.csv")
    t = np.arange(truth.t[0], truth.t[-1], 1 / fps)
    q = truth.rotations.copy()
    for k in range(1, len(q)):
        q[k, np.sum(q[k] * q[k - 1], axis=-1) < 0] *= -1
    rot = CubicSpline(truth.t, q, axis=0)(t)
    rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
    track = PointsTrack(
        t, CubicSpline(truth.t, truth.positions, axis=0)(t), rot, np.ones((len(t), 6))
    )
    solved = solve_points(track, height=1.7)
    return track, solved.calibration.skeleton, solved.poses


def _worst_speed(
    crowd: SimulatedCrowd, fps: float, seconds: float | None = None
) -> tuple[float, int, int]:
    """The fastest copy hand (world frame, m/s, frame to frame at ``fps``) over the frames
    where the performer's hand (world) is slower than the limit; how many such frames; how
    many copies joined."""
    track, skeleton, poses = _demo_performer(fps)
    controller = CopiesController(InFrontPlacement(), skeleton)
    n = crowd.n
    last = np.full((n, 3), np.nan)
    worst, frames, joined = 0.0, 0, set()
    own = track.positions[:, RIGHT_HAND]
    own_speed = np.r_[np.inf, _speeds(own, fps)]
    end = len(track) if seconds is None else int(seconds * fps)
    for i in range(end):
        sample = crowd.sample(track.t[i])
        try:
            copies = controller.update(track.t[i], track[i], sample, poses[i]).copies
        except PerformerUnseen:
            continue
        rows = np.array([int(p[1:]) for p in copies.ids], dtype=np.intp)
        joined.update(rows.tolist())
        now = np.full((n, 3), np.nan)
        now[rows] = copies.right_hand
        speed = np.linalg.norm(now - last, axis=1) * fps
        if own_speed[i] < LIMIT and np.isfinite(speed).any():
            worst = max(worst, float(np.nanmax(speed)))
            frames += 1
        last = now
    return worst, frames, len(joined)


@pytest.mark.slow
def test_the_demos_40_copies_are_never_faster_than_the_limit(figure) -> None:
    worst, frames, joined = _worst_speed(SimulatedCrowd(40), 240.0)
    figure(f"the demo's {joined} copies at 240 Hz: fastest hand {worst:.3f} m/s ({frames} frames)")
    assert joined == 40 and frames > 1500
    # (1e-5: the rounding of the copy-frame conversions, float32 trigonometry.)
    assert worst <= LIMIT * (1 + 1e-5), f"{worst:.6f} m/s"


@pytest.mark.slow
def test_a_1000_copy_crowd_with_joins_and_every_interaction_is_never_faster(figure) -> None:
    mix = parse_mix("high_five=0.4,handshake=0.3,shoulder_tap=0.15,head_pat=0.15")
    crowd = SimulatedCrowd(1000, seed=3, churn=True, mix=mix)
    worst, frames, joined = _worst_speed(crowd, 240.0, seconds=5.0)
    figure(f"a mixed crowd of {joined} with joins at 240 Hz: fastest hand {worst:.3f} m/s")
    assert joined == 1000 and frames > 600
    # (1e-5: the rounding of the copy-frame conversions, float32 trigonometry.)
    assert worst <= LIMIT * (1 + 1e-5), f"{worst:.6f} m/s"
