"""The vectorised sine against numpy's: the same values within float rounding."""

from __future__ import annotations

import math

import numpy as np

from fanfive.control.crowd.sine import EXACT_BELOW, sines


def _sines_of(x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    sines(x, out)
    return out


def test_sines_equal_numpy_within_float_rounding() -> None:
    rng = np.random.default_rng(1)
    x = np.concatenate([
        rng.uniform(-10.0, 10.0, 200_000),
        rng.uniform(-EXACT_BELOW, EXACT_BELOW, 200_000),
        np.arange(-4000, 4000) * (math.pi / 4),  # the reduction's quadrant edges
        rng.uniform(-1e-6, 1e-6, 1000),
        [0.0, -0.0],
    ])  # fmt: skip
    got, want = _sines_of(x), np.sin(x)
    assert np.max(np.abs(got - want)) <= 2e-16
    away_from_zero = np.abs(want) > 1e-3
    ulps = np.abs(got - want)[away_from_zero] / np.spacing(np.abs(want[away_from_zero]))
    assert ulps.max() <= 1.0


def test_sines_beyond_the_exact_range_are_libm_sines() -> None:
    x = np.array([EXACT_BELOW * 0.999, EXACT_BELOW, -EXACT_BELOW * 3.7, 1e12, 1e300])
    np.testing.assert_array_equal(_sines_of(x[1:]), [math.sin(v) for v in x[1:]])
    assert abs(_sines_of(x[:1])[0] - math.sin(x[0])) <= 2e-16
