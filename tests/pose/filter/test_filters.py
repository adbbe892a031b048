"""One Euro filters, dropout handling and the six-point filter, against the authors' reference
output and synthetic tracks with a known marker-noise model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import DEFAULT_CAMERA_HEIGHT_M
from fanfive.capture.errors import InputError
from fanfive.capture.points import POINT_NAMES, RIGHT_HAND, SixPoints, read_points_csv
from fanfive.capture.sources.base import open_source
from fanfive.capture.synthetic.performer import Performer
from fanfive.fixtures import ONE_EURO_REFERENCE
from fanfive.pose.evaluation.filter_response import (
    CAMERA,
    FPS,
    REST_S,
    filtered_hand,
    lag_s,
    one_euro_conformance,
    reach,
    rest_jitter,
    stage_noise,
)
from fanfive.pose.filter.dropout import DropoutBridge, angular_gate, velocity_gate
from fanfive.pose.filter.one_euro import OneEuroFilter, RotationOneEuroFilter
from fanfive.pose.filter.point_filter import PointFilter, ray_weighted_norm
from fanfive.pose.filter.settings import PRESETS, TUNING_NOISE_M
from fanfive.pose.tracking.markers import track_markers

FIXTURE = ONE_EURO_REFERENCE

# Marker noise model: median depth error 5 / 20 / 54 mm at 1.5 / 2.5 / 3.5 m (bare IPPE_SQUARE,
# 0.12 m markers, measured in the markers issue), i.e. median = 5 mm * (d / 1.5 m) ** 2.81,
# Gaussian along the camera ray (sigma = median / 0.6745); lateral sigma 1/20 of that.
DEPTH_MEDIAN_AT_1_5_M = 0.005
DEPTH_EXPONENT = np.log(54 / 5) / np.log(3.5 / 1.5)
LATERAL_FRACTION = 0.05
# The markers preset told that its measurements are this noisy, grow so with distance and are
# this much quieter across the ray (it assumes fanfive's own marker stage, 30 times quieter on
# renders).
BARE_IPPE = dataclasses.replace(
    PRESETS["markers"],
    noise_m=TUNING_NOISE_M,
    noise_exponent=float(DEPTH_EXPONENT),
    lateral_fraction=LATERAL_FRACTION,
)


def depth_sigma(distance: np.ndarray) -> np.ndarray:
    """Along-ray noise sigma (metres) at ``distance`` (metres) in the model above."""
    return DEPTH_MEDIAN_AT_1_5_M * (distance / 1.5) ** DEPTH_EXPONENT / 0.6745


def marker_noise(truth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``truth`` (..., 3) plus white marker noise, anisotropic along the camera ray."""
    ray = truth - CAMERA
    d = np.linalg.norm(ray, axis=-1, keepdims=True)
    u = ray / d
    sigma = depth_sigma(d)
    lateral = rng.normal(size=truth.shape) * sigma * LATERAL_FRACTION
    lateral -= np.sum(lateral * u, axis=-1, keepdims=True) * u
    return truth + lateral + rng.normal(size=d.shape) * sigma * u


# ---- One Euro -----------------------------------------------------------------------------


def test_one_euro_reproduces_the_authors_reference_within_1e_4():
    error, rows = one_euro_conformance(FIXTURE)
    assert rows == 1200 and error < 1e-4


def test_one_euro_is_elementwise_and_nan_leaves_state_alone():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 2, 3))
    t = np.cumsum(rng.uniform(0.01, 0.03, size=50))  # variable dt
    together = OneEuroFilter(0.5, 0.2, 1.0)
    out = np.array([together(x[i], t[i]) for i in range(50)])
    alone = OneEuroFilter(0.5, 0.2, 1.0)
    single = np.array([alone(x[i, 1, 2:3], t[i])[0] for i in range(50)])
    assert np.allclose(out[:, 1, 2], single)
    gappy = OneEuroFilter(0.5, 0.2, 1.0)
    for i in range(50):
        xi = x[i].copy()
        if 20 <= i < 25:
            xi[0] = np.nan
        res = gappy(xi, t[i])
        assert np.all(np.isnan(res[0])) == (20 <= i < 25)
    skipped = OneEuroFilter(0.5, 0.2, 1.0)
    keep = [i for i in range(50) if not 20 <= i < 25]
    ref = np.array([skipped(x[i, 0], t[i]) for i in keep])
    assert np.allclose(res[0], ref[-1])
    assert np.allclose(res[1], out[-1, 1])


def test_one_euro_reset_restarts_at_the_next_sample():
    f = OneEuroFilter(1.0, 0.0, 1.0)
    f(np.zeros(2), 0.0)
    f(np.ones(2), 0.1)
    f.reset(np.array([True, False]))
    out = f(np.full(2, 5.0), 0.2)
    assert out[0] == 5.0 and out[1] < 5.0


def test_rotation_filter_matches_the_scalar_filter_for_a_fixed_axis():
    """About one fixed axis the sphere filter is the scalar One Euro filter on the angle."""
    t = np.arange(0, 2, 1 / 60)
    angle = 0.8 * np.sin(3 * t) + np.random.default_rng(2).normal(0, 0.05, t.size)
    quats = Rotation.from_rotvec(angle[:, None] * np.array([0, 1.0, 0])).as_quat()
    quats[::3] *= -1  # q and -q are the same rotation
    rf = RotationOneEuroFilter(1.0, 0.5, 1.0)
    sf = OneEuroFilter(1.0, 0.5, 1.0)
    out = np.array([rf(q[None], ti)[0] for q, ti in zip(quats, t, strict=True)])
    ref = np.array([sf(np.array([a]), ti)[0] for a, ti in zip(angle, t, strict=True)])
    got = Rotation.from_quat(out).as_rotvec()[:, 1]
    assert np.max(np.abs(got - ref)) < 1e-9
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) > 0)  # no hemisphere flips


# ---- gates and dropout ----------------------------------------------------------------------


def test_velocity_gate_rejects_a_jump_faster_than_max_speed():
    jump = np.array([0.3, 0.05, np.nan])
    ok = velocity_gate(jump, np.full(3, 1 / 60), max_speed=8.0, slack=0.1)
    assert ok.tolist() == [False, True, True]
    # the allowance grows with the time since the last accepted measurement
    assert velocity_gate(jump[:1], np.array([0.1]), 8.0, 0.1)[0]


def test_ray_weighted_norm_counts_the_along_ray_part_weight_times():
    rays = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    v = np.array([[3.0, 4.0, 12.0], [0.0, 2.0, 0.0]])
    expected = [np.sqrt(3**2 + 4**2 + (0.5 * 12) ** 2), 2.0]
    assert ray_weighted_norm(v, rays, 0.5)[:, 0] == pytest.approx(expected)


def test_angular_gate_rejects_a_pnp_flip_but_not_the_same_rotation_with_negated_sign():
    q = Rotation.from_euler("y", 0.2).as_quat()
    flipped = Rotation.from_euler("y", 0.2 + 1.2).as_quat()
    measured = np.stack([flipped, -q])
    ok = angular_gate(measured, np.stack([q, q]), np.full(2, 1 / 60), 20.0, 0.35)
    assert ok.tolist() == [False, True]


def test_dropout_predicts_holds_fades_then_reports_nan():
    bridge = DropoutBridge(
        1, predict_s=0.1, predict_max_m=1.0, hold_s=0.2, blend_speed=1.0, velocity_cutoff=50.0
    )
    v = np.array([1.0, 0, 0])
    for k in range(60):  # 1 m/s along x for one second
        t = k / 60
        bridge.update(t, (v * t)[None], np.full((1, 4), np.nan), np.array([True]), np.ones(1))
    t_last = 59 / 60
    none = np.full((1, 3), np.nan)
    seen = {}
    for k in range(60, 90):
        t = k / 60
        pos, _, conf = bridge.update(
            t, none, np.full((1, 4), np.nan), np.array([False]), np.zeros(1)
        )
        seen[k] = (pos[0], conf[0])
    gone = t_last + 0.1
    assert seen[63][0][0] == pytest.approx(v[0] * (63 / 60), abs=0.01)  # extrapolating
    assert seen[75][0][0] == pytest.approx(v[0] * gone, abs=0.01)  # held after 0.1 s
    assert 0 < seen[75][1] < seen[63][1] < 1  # fading confidence
    assert np.all(np.isnan(seen[80][0])) and seen[80][1] == 0  # lost after 0.3 s


def test_a_point_lost_for_good_is_nan_never_zero_and_returns_where_it_is_measured():
    f = PointFilter("markers")
    t = np.arange(0, 3, 1 / FPS)
    hand = np.tile([-0.25, 1.0, 2.5], (t.size, 1))
    hand[t > 2.0] = [0.2, 1.5, 2.0]  # moved while unseen
    out = filtered_hand(f, t, hand, visible=(t < 1.0) | (t > 2.5))
    assert np.all(np.isnan(out[(t > 2.1) & (t <= 2.5)]))
    assert not np.any(np.all(out == 0, axis=-1))
    back = np.argmax(t > 2.5)
    assert np.allclose(out[back], hand[back])  # a fresh start, not the old position


# ---- the six-point filter on synthetic marker tracks -----------------------------------------


@pytest.fixture(scope="module")
def reach_at_2_5_m():
    t, truth, duration = reach(2.5)
    rng = np.random.default_rng(7)
    measured = marker_noise(truth, rng)
    out = filtered_hand(PointFilter(BARE_IPPE), t, measured)
    return t, truth, measured, out, duration


def test_markers_preset_cuts_rest_jitter_tenfold_at_2_5_m(reach_at_2_5_m):
    t, truth, measured, out, _ = reach_at_2_5_m
    ratio = rest_jitter(t, measured, truth) / rest_jitter(t, out, truth)
    assert ratio >= 10.0, f"jitter ratio {ratio:.1f}"


def test_markers_preset_lags_at_most_30_ms_on_a_1_m_s_reach(reach_at_2_5_m):
    t, truth, _, out, duration = reach_at_2_5_m
    assert lag_s(t, out, truth, duration) <= 0.030


def test_markers_preset_lags_at_most_30_ms_on_a_reach_straight_at_the_camera():
    t, truth, duration = reach(2.5, direction=(0.0, 0.0, -0.5))
    measured = marker_noise(truth, np.random.default_rng(7))
    out = filtered_hand(PointFilter(BARE_IPPE), t, measured)
    assert lag_s(t, out, truth, duration) <= 0.030


def test_lag_measure_finds_a_known_delay():
    t, truth, duration = reach(2.5)
    delayed = interp(t - 0.023, t, truth)
    assert lag_s(t, delayed, truth, duration) == pytest.approx(0.023, abs=0.0011)


def test_half_second_dropout_never_jumps_more_than_the_true_motion(reach_at_2_5_m):
    t, truth, measured, _, duration = reach_at_2_5_m
    start = REST_S + 0.2 * duration
    visible = ~((t >= start) & (t < start + 0.5))
    out = filtered_hand(PointFilter(BARE_IPPE), t, measured, visible)
    assert np.all(np.isfinite(out))
    catch_up = 0.5 / PRESETS["markers"].blend_speed  # the miss is below the 0.5 m moved
    window = (t >= start - 0.1) & (t < start + 0.5 + catch_up + 0.1)
    steps = np.linalg.norm(np.diff(out[window], axis=0), axis=-1)
    true_motion = np.linalg.norm(
        truth[np.searchsorted(t, start + 0.5)] - truth[np.searchsorted(t, start)]
    )
    assert steps.max() < true_motion
    rejoined = t > start + 0.5 + catch_up
    undisturbed = filtered_hand(PointFilter(BARE_IPPE), t, measured)
    assert np.max(np.linalg.norm(out[rejoined] - undisturbed[rejoined], axis=-1)) < 0.03


def test_a_swapped_marker_is_rejected_and_bridged():
    t, truth, _ = reach(2.5)
    measured = truth.copy()
    swap = (t > 1.0) & (t < 1.05)  # three frames
    measured[swap] += np.array([0.6, 0.0, 0.0])  # the left hand's marker read as the right one
    out = filtered_hand(PointFilter("markers"), t, measured)
    assert np.max(np.linalg.norm(out[swap] - truth[swap], axis=-1)) < 0.01


def test_depth_outliers_in_fast_motion_do_not_get_the_next_good_frames_rejected():
    """Motion-blurred frames read the hand too near: 15, 41, 80, 22, 7 mm on five frames of a
    rendered recording at 2.5 m, 2 m/s. The jumps into the 80 mm corrupt the velocity, so the
    constant-velocity prediction overshoots the next measurements, which are nearer the truth.
    Those must pass the gate (the hand is near where it was) and the output must never be
    further off than the worst input, and be back on the truth once the inputs are."""
    t = np.arange(0.0, 3.0, 1.0 / FPS)
    truth = np.stack([-0.5 + 2.0 * np.clip(t - 1.0, 0.0, 0.5), np.full_like(t, 1.2),
                      np.full_like(t, 2.5)], axis=1)  # fmt: skip
    measured = truth.copy()
    k = int(np.searchsorted(t, 1.25))  # mid-move, 2 m/s across the camera ray
    measured[k : k + 5, 2] -= (0.015, 0.041, 0.080, 0.022, 0.007)
    for compiled in (True, False):
        error = np.linalg.norm(
            filtered_hand(PointFilter("markers", compiled=compiled), t, measured) - truth, axis=-1
        )
        assert error.max() <= 0.08 + 1e-9, compiled
        assert error[k + 6 :].max() < 0.005, compiled


def test_the_first_samples_after_a_start_are_averaged_as_a_running_mean():
    """Warm-up: at rest, while 1 / n outweighs the One Euro smoothing factor (about 96 samples
    at 0.1 Hz and 60 fps), the n-th output's depth is the mean of the first n samples' (the
    paper's filter would still sit near the first sample)."""
    t = np.arange(0.0, 1.0, 1.0 / FPS)
    truth = np.tile([-0.25, 1.0, 2.5], (len(t), 1))
    measured = stage_noise(truth, np.random.default_rng(5))
    ray = truth[0] - np.array([0.0, DEFAULT_CAMERA_HEIGHT_M, 0.0])
    ray /= np.linalg.norm(ray)
    running_mean = np.cumsum(measured, axis=0) / np.arange(1, len(t) + 1)[:, None]
    for compiled in (True, False):
        out = filtered_hand(PointFilter("markers", compiled=compiled), t, measured)
        # along the camera ray (across it the filter opens for the much smaller lateral noise)
        assert np.allclose(out @ ray, running_mean @ ray, atol=1e-7, rtol=0), compiled


def filter_track(truth, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Noisy six points of a synthetic performer's truth and their filtered version."""
    measured = marker_noise(truth.positions, np.random.default_rng(seed))
    f = PointFilter(BARE_IPPE)
    out = [
        f.update(SixPoints(truth.t[k], measured[k], truth.rotations[k], np.ones(6))).positions
        for k in range(len(truth))
    ]
    return measured, np.array(out)


@pytest.mark.parametrize("distance", [1.5, 2.5, 3.5])
def test_filtered_beats_raw_for_every_point_of_the_show_script(distance):
    performer = Performer("show", distance=distance)
    truth = performer.truth(np.arange(0.0, performer.duration, 1.0 / FPS))
    measured, out = filter_track(truth, seed=3)

    def rms(x):
        return np.sqrt(np.mean(np.sum((x - truth.positions) ** 2, axis=-1), axis=0))

    assert np.all(rms(out) < rms(measured))


def test_performer_reach_at_1_m_s_lags_at_most_30_ms_and_static_jitter_drops_tenfold():
    reach_script = Performer("reach", hand_speed=1.0)
    truth = reach_script.truth(np.arange(0.0, 4 * reach_script.duration, 1.0 / FPS))
    _, out = filter_track(truth, seed=4)
    t, hand = truth.t, truth.positions[:, RIGHT_HAND]
    speed = np.r_[0.0, np.linalg.norm(np.diff(hand, axis=0), axis=-1) * FPS]
    during = (speed > 0.5) & (t > reach_script.duration)  # the first hold is the settling time
    shifts = np.arange(0.0, 0.1505, 0.001)
    errors = [
        np.mean(np.sum((out[during, RIGHT_HAND] - interp(t[during] - s, t, hand)) ** 2, -1))
        for s in shifts
    ]
    assert shifts[int(np.argmin(errors))] <= 0.030

    static = Performer("static").truth(np.arange(0.0, 24.0, 1.0 / FPS))
    measured, out = filter_track(static, seed=5)
    rest = static.t > 4.0
    raw = np.sqrt(np.mean(np.sum((measured[rest] - static.positions[rest]) ** 2, -1)))
    filtered = np.sqrt(np.mean(np.sum((out[rest] - static.positions[rest]) ** 2, -1)))
    assert raw / filtered >= 10.0


@pytest.mark.parametrize("distance", [1.5, 2.5, 3.5])
@pytest.mark.parametrize("direction", [(0.0, 0.4, -0.3), (0.0, 0.0, -0.5)])
def test_markers_preset_on_marker_stage_noise_cuts_jitter_tenfold_and_lags_at_most_30_ms(
    distance, direction
):
    t, truth, duration = reach(distance, direction)
    measured = stage_noise(truth, np.random.default_rng(7))
    out = filtered_hand(PointFilter("markers"), t, measured)
    assert rest_jitter(t, measured, truth) / rest_jitter(t, out, truth) >= 10.0
    assert lag_s(t, out, truth, duration) <= 0.030


def test_slow_motion_across_the_ray_is_not_smoothed_like_depth():
    """Idle sway (3 cm/s across the camera ray) at 2.5 m under the marker stage's noise: the
    step across the ray follows its own, 50 times smaller, noise, so the filtered point beats
    the raw one in median 3D error (the depth noise is smoothed, the sway not delayed) and its
    error across the ray stays within the raw measurements' lateral noise."""
    t = np.arange(0.0, 12.0, 1.0 / FPS)
    truth = np.array([-0.25, 1.0, 2.5]) + np.outer(0.03 * np.sin(t), [1.0, 0.0, 0.0])
    measured = stage_noise(truth, np.random.default_rng(11))
    out = filtered_hand(PointFilter("markers"), t, measured)
    settled = t > 4.0
    rays = (truth - CAMERA) / np.linalg.norm(truth - CAMERA, axis=-1, keepdims=True)

    def across(x):
        e = x[settled] - truth[settled]
        return np.linalg.norm(
            e - np.sum(e * rays[settled], -1, keepdims=True) * rays[settled], axis=-1
        )

    def error(x):
        return np.linalg.norm(x[settled] - truth[settled], axis=-1)

    assert np.median(error(out)) < np.median(error(measured))
    assert np.median(across(out)) < 2 * np.median(across(measured))


def test_a_small_miss_after_a_dropout_closes_on_the_return_frame():
    """A hand accelerating through a two-frame gap: the prediction misses by less than
    ``blend_speed`` times the frame interval, so the return frame is the measurement."""
    t = np.arange(0.0, 2.0, 1 / FPS)
    hand = np.array([-0.25, 1.0, 2.5]) + np.outer(np.clip(t - 1.0, 0, None) ** 2, [1.0, 0, 0])
    gap = (t > 1.3) & (t < 1.34)
    out = filtered_hand(PointFilter("markers"), t, hand, visible=~gap)
    back = np.argmax(t > 1.34)
    missed = np.linalg.norm(out[back - 1] + (out[back - 1] - out[back - 2]) - hand[back])
    assert 0.001 < missed < PRESETS["markers"].blend_speed / FPS
    assert np.linalg.norm(out[back] - hand[back]) < 1e-3


def test_a_miss_the_gap_explains_closes_on_the_return_frame():
    """A hand at 2 m/s behind a four-frame gap at 30 fps: the prediction (at most 0.1 m) misses
    by more than ``blend_speed`` times a frame interval, but by less than ``blend_speed`` times
    the time since the hand was last measured, so the return frame reports the measurement
    (the blend counts from the last measurement, not from the last report)."""
    fps = 30.0
    t = np.arange(0.0, 1.0, 1 / fps)
    hand = np.array([-0.25, 1.0, 2.5]) + np.outer(t, [2.0, 0.0, 0.0])
    visible = np.ones(t.size, dtype=bool)
    visible[16:20] = False
    out = filtered_hand(PointFilter("markers"), t, hand, visible)
    blend_speed = PRESETS["markers"].blend_speed
    miss = np.linalg.norm(out[19] - hand[20])
    assert blend_speed / fps < miss < blend_speed * (t[20] - t[15])
    assert np.linalg.norm(out[20] - hand[20]) < 1e-3
    assert np.all(np.linalg.norm(out[21:] - hand[21:], axis=-1) < 1e-3)


def interp(at: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(at, t, x[:, k]) for k in range(x.shape[1])], -1)


@pytest.mark.slow
def test_markers_preset_adds_no_lag_to_fanfive_marker_output_on_a_rendered_reach(tmp_path):
    """The shipped preset on fanfive's own marker stage (rendered 1280x720 frames, 0.10 m
    markers at 2.5 m): the 1 m/s reach is not delayed by more than 30 ms and not made worse."""
    spec = "synthetic:seconds=3,fps=60,blur=1,noise=2,distance=2.5,seed=3,script=reach,speed=1"
    track_markers(spec, tmp_path / "raw.csv", raw=True)
    raw = read_points_csv(tmp_path / "raw.csv")
    truth = open_source(spec).truth()  # type: ignore[attr-defined]
    f = PointFilter("markers")
    out = np.array([f.update(raw[k]).positions[RIGHT_HAND] for k in range(len(raw))])
    t, hand = truth.t, truth.positions[:, RIGHT_HAND]
    speed = np.r_[0.0, np.linalg.norm(np.diff(hand, axis=0), axis=-1) * FPS]
    during = (speed > 0.5) & (raw.confidence[:, RIGHT_HAND] > 0)
    shifts = np.arange(0.0, 0.1505, 0.001)
    errors = [
        np.mean(np.sum((out[during] - interp(t[during] - s, t, hand)) ** 2, -1)) for s in shifts
    ]
    assert shifts[int(np.argmin(errors))] <= 0.030
    measured = raw.positions[during, RIGHT_HAND]
    assert np.sqrt(errors[0]) < np.sqrt(np.mean(np.sum((measured - hand[during]) ** 2, -1))) + 0.002


def test_unknown_preset_is_an_input_error():
    with pytest.raises(InputError, match="preset"):
        PointFilter("kalman")


def _random_samples(seed: int, n: int) -> list[SixPoints]:
    """Random walks of six points with variable dt from t = 0, dropouts of every length, marker
    swaps, PnP flips and unknown rotations."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.008, 0.04, n))
    start = np.array([[0, 1.6, 2.5], [0.3, 1, 2.4], [-0.3, 1, 2.6], [0, 1, 2.5], [0.1, 0, 3.2]])
    start = np.vstack([start, [-0.1, 0, 1.6]])
    walk = start + np.cumsum(rng.normal(0, 0.01, (n, 6, 3)), axis=0)
    turns = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.05, (n * 6, 3)), axis=0).reshape(-1, 3))
    quats = turns.as_quat().reshape(n, 6, 4)
    flips = rng.random((n, 6)) < 0.02
    quats[flips] = (Rotation.from_quat(quats[flips]) * Rotation.from_euler("y", 2.5)).as_quat()
    quats[rng.random((n, 6)) < 0.1] = np.nan
    swaps = rng.random((n, 6)) < 0.02
    walk[swaps] += [0.6, 0.0, 0.0]
    lost = np.zeros((n, 6), dtype=bool)
    for _ in range(40):  # gaps of 1 frame to 2 s
        j, k = rng.integers(6), rng.integers(n)
        lost[k : k + rng.integers(1, 60), j] = True
    samples = []
    for k in range(n):
        p, c = walk[k].copy(), rng.uniform(0.5, 1.0, 6)
        p[lost[k]], c[lost[k]] = np.nan, 0.0
        samples.append(SixPoints(t[k], p, quats[k], c))
    return samples


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["markers", "model"])
def test_compiled_frame_path_equals_the_numpy_path(preset):
    """On random tracks with dropouts, swaps, flips and unknown rotations (a reset halfway):
    the default per-frame (numba) update gives the numpy update's output."""
    compiled, arrays = PointFilter(preset), PointFilter(preset, compiled=False)
    for k, sample in enumerate(_random_samples(11, 900)):
        if k == 500:
            compiled.reset()
            arrays.reset()
        a, b = compiled.update(sample), arrays.update(sample)
        for x, y in ((a.positions, b.positions), (a.rotations, b.rotations)):
            assert np.array_equal(np.isnan(x), np.isnan(y)), k
            assert np.allclose(x, y, rtol=0, atol=1e-9, equal_nan=True), k
        assert np.allclose(a.confidence, b.confidence, rtol=0, atol=1e-12), k


@pytest.mark.slow
@pytest.mark.parametrize("compiled", [True, False])
def test_reset_forgets_all_state(compiled):
    """A filter that ran on one track and was reset gives, on another track starting at an
    earlier time, exactly what a new filter gives."""
    used, new = PointFilter(compiled=compiled), PointFilter(compiled=compiled)
    for sample in _random_samples(3, 400):
        used.update(sample)
    used.reset()
    for k, sample in enumerate(_random_samples(4, 300)):
        a, b = used.update(sample), new.update(sample)
        for x, y in ((a.positions, b.positions), (a.rotations, b.rotations)):
            assert np.array_equal(x, y, equal_nan=True), k
        assert np.array_equal(a.confidence, b.confidence), k


@pytest.mark.slow
def test_filter_accuracy_scores_rendered_session_against_truth():
    """fanfive filter-accuracy's harness: on 3 s of the rendered session at 2.5 m (the A-pose
    and the show's start), every point seen is scored, the raw marker stage is within a few
    millimetres of the truth, the filter does not make the error grow, and the report counts
    the cells where it does not win."""
    from fanfive.pose.evaluation.filter import (
        ALL_POINTS,
        SESSION,
        filter_accuracy,
        format_filter_accuracy,
    )

    rows = filter_accuracy((2.5,), dataclasses.replace(SESSION, seconds=3.0))
    assert [r.point for r in rows] == [*POINT_NAMES, ALL_POINTS]
    assert rows[-1].frames == sum(r.frames for r in rows[:-1])
    for r in rows[:-1]:
        assert 20 <= r.frames <= 180
        assert r.raw_median < 0.003 and r.raw_p95 < 0.01, r
        assert r.filtered_median < 1.5 * r.raw_median and r.filtered_p95 < 1.5 * r.raw_p95, r
    losing = sum(
        int(r.filtered_median >= r.raw_median) + int(r.filtered_p95 >= r.raw_p95) for r in rows[:-1]
    )
    pooled = rows[-1]
    pooled_losing = int(pooled.filtered_median >= pooled.raw_median)
    pooled_losing += int(pooled.filtered_p95 >= pooled.raw_p95)
    assert format_filter_accuracy(rows).endswith(
        f"per point in {losing} of {2 * len(rows) - 2} cells, all points pooled per distance in "
        f"{pooled_losing} of 2"
    )
