"""How the markers preset answers known motion under the marker stage's measured noise, and
whether fanfive's One Euro filter is the authors' filter.

:func:`filter_response` builds the right hand's truth analytically: 20 s at rest, then a
minimum-jerk reach of 0.5 m peaking at 1 m/s (peak speed 1.875 D / T), then rest; it adds
white noise shaped like fanfive's marker stage (along the camera ray the sigma measured on
rendered static recordings, across it a fiftieth), runs :class:`PointFilter` ("markers") over
it and reports two figures against the truth:

* the jitter cut: RMS 3D error at rest (from 4 s on, once the filter has settled) of the raw
  samples over that of the filtered ones;
* the lag: the time shift (1 ms steps, 0 to 150 ms) that brings the truth closest (RMS 3D) to
  the filtered output over the reach (5 % to 95 % of its duration).

:func:`one_euro_conformance` runs :class:`OneEuroFilter` over the authors' reference signal
(Casiez et al.'s 1200 rows at 120 Hz, min cutoff 1 Hz, beta 0.1) and gives the largest
difference from their filtered column.

Units: metres and seconds inside; the report in milliseconds.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.camera_model import DEFAULT_CAMERA_HEIGHT_M
from fanfive.capture.errors import InputError
from fanfive.capture.points import RIGHT_HAND, SixPoints
from fanfive.pose.filter.one_euro import OneEuroFilter
from fanfive.pose.filter.point_filter import PointFilter

FPS = 60.0
"""Sample rate of the analytic tracks [Hz]."""
REST_S = 20.0
"""Rest before the reach [s]; jitter counts from :data:`SETTLE_S` on."""
SETTLE_S = 4.0
CAMERA = np.array([0.0, DEFAULT_CAMERA_HEIGHT_M, 0.0])
"""The camera's place in the world: the default camera."""
STAGE_SIGMA_M = {1.5: 0.00031, 2.5: 0.00091, 3.5: 0.00153}
"""fanfive's marker stage along the camera ray, sigma by distance, measured on rendered static
recordings (1280x720, 70 deg, 0.10 m markers, sensor noise 1.5 grey levels, blur 0.6 px);
between and beyond them a power law through the neighbours."""
STAGE_LATERAL_FRACTION = 0.02
"""Noise across the ray as a fraction of the along-ray sigma (about 0.02 mm at 2.5 m)."""
DIRECTIONS = {"high five": (0.0, 0.4, -0.3), "straight at the camera": (0.0, 0.0, -0.5)}
"""Reach directions [m]: up and toward the camera; straight along the ray."""
_OTHERS = np.array([[0, 1.6, 2.5], [0.3, 1.0, 2.5], [0, 1.0, 2.5], [0, 0, 2.5], [0.1, 0, 2.5]])


def minimum_jerk(a: np.ndarray, b: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
    """Positions (T, 3) of a minimum-jerk move from ``a`` to ``b`` over ``duration`` s."""
    u = np.clip(t / duration, 0.0, 1.0)[:, None]
    return a + (b - a) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def reach(
    distance: float, direction: tuple[float, float, float] = DIRECTIONS["high five"]
) -> tuple[np.ndarray, np.ndarray, float]:
    """Times (T,), the right hand's true positions (T, 3) and the reach's duration: at rest
    ``distance`` metres in front of the camera, then the reach peaking at 1 m/s, then rest."""
    a = np.array([-0.25, 1.0, distance])
    b = a + np.asarray(direction)
    duration = 1.875 * float(np.linalg.norm(b - a)) / 1.0
    t = np.arange(0.0, REST_S + duration + 1.5, 1.0 / FPS)
    return t, minimum_jerk(a, b, duration, t - REST_S), duration


def stage_noise(truth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``truth`` (..., 3) plus white noise shaped like the marker stage's (see the constants)."""
    ray = truth - CAMERA
    d = np.linalg.norm(ray, axis=-1, keepdims=True)
    u = ray / d
    known = np.log(list(STAGE_SIGMA_M))
    sigma = np.exp(np.interp(np.log(d), known, np.log(list(STAGE_SIGMA_M.values()))))
    lateral = rng.normal(size=truth.shape) * sigma * STAGE_LATERAL_FRACTION
    lateral -= np.sum(lateral * u, axis=-1, keepdims=True) * u
    return truth + lateral + rng.normal(size=d.shape) * sigma * u


def hand_samples(
    t: np.ndarray, hand: np.ndarray, visible: np.ndarray | None = None
) -> Iterator[SixPoints]:
    """SixPoints with the right hand at ``hand`` (T, 3), unseen where ``visible`` is False, and
    the other points still."""
    for i, ti in enumerate(t):
        p = np.insert(_OTHERS.astype(float), RIGHT_HAND, hand[i], axis=0)
        c = np.ones(6)
        if visible is not None and not visible[i]:
            p[RIGHT_HAND] = np.nan
            c[RIGHT_HAND] = 0.0
        yield SixPoints(float(ti), p, np.full((6, 4), np.nan), c)


def filtered_hand(
    point_filter: PointFilter,
    t: np.ndarray,
    measured: np.ndarray,
    visible: np.ndarray | None = None,
) -> np.ndarray:
    """The right hand (T, 3) after ``point_filter`` over the measured positions."""
    samples = hand_samples(t, measured, visible)
    return np.array([point_filter.update(s).positions[RIGHT_HAND] for s in samples])


def lag_s(t: np.ndarray, out: np.ndarray, truth: np.ndarray, duration: float) -> float:
    """The time shift [s] that best aligns the truth with ``out`` over the reach."""
    during = (t > REST_S + 0.05 * duration) & (t < REST_S + 0.95 * duration)
    errors = []
    shifts = np.arange(0.0, 0.1505, 0.001)
    for s in shifts:
        delayed = np.column_stack([np.interp(t[during] - s, t, truth[:, k]) for k in range(3)])
        errors.append(np.sqrt(np.mean(np.sum((out[during] - delayed) ** 2, -1))))
    return float(shifts[int(np.argmin(errors))])


def rest_jitter(t: np.ndarray, x: np.ndarray, truth: np.ndarray) -> float:
    """RMS 3D error [m] at rest before the reach, from :data:`SETTLE_S` on."""
    rest = (t > SETTLE_S) & (t < REST_S)
    return float(np.sqrt(np.mean(np.sum((x[rest] - truth[rest]) ** 2, -1))))


@dataclass(frozen=True)
class FilterResponseRow:
    """The markers preset at one distance and reach direction."""

    distance_m: float
    direction: str
    jitter_cut: float
    lag_s: float


def filter_response(distances: tuple[float, ...], seed: int = 7) -> list[FilterResponseRow]:
    """The jitter cut at rest and the lag on the reach at each distance and direction."""
    rows = []
    for distance in distances:
        for name, direction in DIRECTIONS.items():
            t, truth, duration = reach(distance, direction)
            measured = stage_noise(truth, np.random.default_rng(seed))
            out = filtered_hand(PointFilter("markers"), t, measured)
            cut = rest_jitter(t, measured, truth) / rest_jitter(t, out, truth)
            rows.append(FilterResponseRow(distance, name, cut, lag_s(t, out, truth, duration)))
    return rows


def one_euro_conformance(reference: Path) -> tuple[float, int]:
    """The largest |difference| between fanfive's One Euro filter and the authors' filtered
    column of ``reference`` (CSV ``timestamp,noisy,filtered``), and the rows compared."""
    try:
        with reference.open(newline="") as f:
            rows = [
                (float(r["timestamp"]), float(r["noisy"]), float(r["filtered"]))
                for r in csv.DictReader(f)
            ]
    except (KeyError, ValueError) as exc:
        raise InputError(f"{reference}: not a One Euro reference file ({exc})") from None
    one_euro = OneEuroFilter(min_cutoff=1.0, beta=0.1, d_cutoff=1.0, rate=120.0)
    out = np.array([one_euro(np.array([x]), t)[0] for t, x, _ in rows])
    return float(np.max(np.abs(out - np.array([r[2] for r in rows])))), len(rows)


def format_filter_response(rows: list[FilterResponseRow], conformance: tuple[float, int]) -> str:
    """The One Euro conformance line and the response table."""
    error, n = conformance
    lines = [
        f"One Euro filter vs the authors' reference: max |error| {error:.2e} over {n} rows",
        "markers preset under the marker stage's noise: rest jitter cut (raw RMS / filtered "
        "RMS) and lag on a 0.5 m reach at 1 m/s peak, milliseconds",
        f"{'dist m':>6}  {'reach':<24} {'jitter cut':>10} {'lag ms':>7}",
    ]
    for r in rows:
        lines.append(
            f"{r.distance_m:6.1f}  {r.direction:<24} {r.jitter_cut:9.1f}x {1e3 * r.lag_s:7.0f}"
        )
    return "\n".join(lines)
