"""Joint hints filtered before the IK: noise at rest smoothed without bias, motion followed with
the lag a first-order filter at the raised cutoff gives, unseen and low-confidence hints NaN with
confidence 0, a hint back after a gap starting afresh."""

from __future__ import annotations

import math

import numpy as np

from fanfive.pose.body.joint_hints import HintsTrack
from fanfive.pose.filter.hints_filter import (
    BETA,
    MIN_CUTOFF_HZ,
    RESTART_AFTER_S,
    SPEED_DEADBAND_M_S,
    HintsFilter,
)

FPS = 30.0


def test_a_hint_at_rest_is_smoothed_about_where_it_is() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 20.0, 1 / FPS)
    at = np.array([0.2, 1.4, 2.5])
    raw = at + rng.normal(scale=[0.004, 0.004, 0.03], size=(len(t), 8, 3))
    out = HintsFilter().track(t, HintsTrack(raw, np.ones((len(t), 8)))).positions[len(t) // 4 :]
    # A first-order low-pass at MIN_CUTOFF_HZ passes white noise's variance times
    # alpha / (2 - alpha); the speed estimate's own noise opens it a little past that.
    alpha = 2 * math.pi * MIN_CUTOFF_HZ / FPS / (1 + 2 * math.pi * MIN_CUTOFF_HZ / FPS)
    floor = 0.03 * math.sqrt(alpha / (2 - alpha))
    depth = out[..., 2].std()
    assert floor <= depth < min(2.0 * floor, 0.03 / 2), (depth, floor)
    assert np.abs(out.mean(axis=0) - at).max() < 0.005


def test_a_moving_hint_lags_by_its_speed_times_the_raised_cutoffs_time_constant() -> None:
    t = np.arange(0.0, 3.0, 1 / FPS)
    speed = 1.0
    raw = np.zeros((len(t), 8, 3))
    raw[..., 0] = speed * t[:, None]
    out = HintsFilter().track(t, HintsTrack(raw, np.ones((len(t), 8)))).positions
    # In steady state x - x_hat = lag each frame: alpha (lag + v dt) = v dt, so the lag is v
    # tau at the cutoff; the speed it is raised by is measured against the last filtered value,
    # (lag + v dt) / dt. Both at once, by fixed point:
    lag = 0.0
    for _ in range(50):
        cutoff = MIN_CUTOFF_HZ + BETA * (speed + lag * FPS - SPEED_DEADBAND_M_S)
        lag = speed / (2 * math.pi * cutoff)
    assert 0.01 < lag < 0.03
    np.testing.assert_allclose(raw[-1, :, 0] - out[-1, :, 0], lag, atol=0.001)


def test_unseen_hints_are_nan_with_confidence_0_and_come_back_afresh() -> None:
    f = HintsFilter()
    confidence = np.full(8, 0.9)
    confidence[3] = 0.3  # below MIN_CONFIDENCE: not seen
    p, c = f.update(0.0, np.zeros((8, 3)), confidence)
    assert np.all(np.isnan(p[3])) and c[3] == 0.0 and np.all(c[[0, 1, 2]] == 0.9)
    p, _ = f.update(0.1, np.ones((8, 3)), np.ones(8))
    assert 0.0 < p[0, 0] < 1.0  # smoothed toward the new place
    assert p[3, 0] == 1.0  # its first sample: as it is
    gone = np.full((8, 3), np.nan)
    f.update(0.2, gone, np.zeros(8))
    p, _ = f.update(0.2 + RESTART_AFTER_S + 0.05, np.full((8, 3), 5.0), np.ones(8))
    assert np.all(p == 5.0)  # back after a gap: from where it is now, not from where it was
    f.reset()
    p, _ = f.update(10.0, np.full((8, 3), 2.0), np.ones(8))
    assert np.all(p == 2.0)
