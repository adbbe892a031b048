"""From light on the sensor to the 8-bit image a webcam sends, and the light itself.

Radiance here is relative: white paper under the scene's mean light reads :data:`PAPER`
(paper.py), the background's reflectances likewise. The camera's auto-exposure has set its gain
so that this white lands at :data:`WHITE_LEVEL` of full scale before the encoding curve.
Sensor noise is shot noise on the electrons the pixel really caught (fewer at a short exposure
in a dim room, hence a high gain) plus read noise, both amplified by the gain.
"""

from __future__ import annotations

import cv2
import numpy as np

from .paper import PAPER
from .scene import FULL_WELL_E, READ_NOISE_E, ClipSpec

WHITE_LEVEL = 0.8


def illumination(spec: ClipSpec, x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Relative light (mean 1) at image points (x, y) (pixels) at times ``t`` (seconds):
    a gradient across the view, a slow change and mains flicker."""
    gx, gy = spec.light_gradient
    space = 1.0 + gx * (x / spec.width - 0.5) + gy * (y / spec.height - 0.5)
    slow = 1.0 + spec.light_change * np.sin(2 * np.pi * spec.light_change_hz * t)
    flicker = 1.0 + spec.flicker * np.sin(2 * np.pi * spec.flicker_hz * t)
    return (space * slow * flicker).astype(np.float32)


def row_times(spec: ClipSpec, t: float, rows: np.ndarray) -> np.ndarray:
    """Mid-exposure time of image rows ``rows`` (may be fractional) of the frame at ``t``
    (the middle row's mid-exposure), seconds."""
    return t + spec.readout_s * (np.asarray(rows, float) / max(spec.height - 1, 1) - 0.5)


def exposed_background(spec: ClipSpec, reflectance: np.ndarray, t: float) -> np.ndarray:
    """(H, W) radiance of the static background over each row's exposure (the sinusoids of
    :func:`illumination` averaged over the exposure exactly: a sine's mean over a window is
    its value at the middle times sinc(rate x exposure))."""
    h, w = reflectance.shape
    tr = row_times(spec, t, np.arange(h))[:, None]
    x = np.arange(w, dtype=np.float64)[None, :]
    y = np.arange(h, dtype=np.float64)[:, None]
    gx, gy = spec.light_gradient
    space = 1.0 + gx * (x / w - 0.5) + gy * (y / h - 0.5)
    e = spec.exposure_s
    slow = 1.0 + spec.light_change * np.sin(2 * np.pi * spec.light_change_hz * tr) * np.sinc(
        spec.light_change_hz * e
    )
    flicker = 1.0 + spec.flicker * np.sin(2 * np.pi * spec.flicker_hz * tr) * np.sinc(
        spec.flicker_hz * e
    )
    return (reflectance * space * slow * flicker).astype(np.float32)


def background_reflectance(spec: ClipSpec) -> np.ndarray:
    """(H, W) reflectance of a room behind the markers: smooth shading, a few panels and
    shelves, fine texture; seeded by the clip."""
    rng = np.random.default_rng([spec.seed, spec.index, 7])
    h, w = spec.height, spec.width
    img = np.full((h, w), rng.uniform(0.25, 0.55), np.float32)
    for _ in range(8):
        x0, x1 = np.sort(rng.integers(0, w, 2))
        y0, y1 = np.sort(rng.integers(0, h, 2))
        img[y0:y1, x0:x1] = rng.uniform(0.08, 0.7)
    coarse = rng.normal(0.0, 0.06, (max(h // 40, 2), max(w // 40, 2))).astype(np.float32)
    img += cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    img += cv2.GaussianBlur(rng.normal(0.0, 0.03, (h, w)).astype(np.float32), (0, 0), 1.0)
    return np.clip(img, 0.02, 0.8)


def vignette(spec: ClipSpec) -> np.ndarray:
    """(H, W) relative light reaching each pixel: 1 at the centre, 1 - vignetting at the
    corners, falling with the squared distance from the centre."""
    h, w = spec.height, spec.width
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((x - (w - 1) / 2) ** 2 + (y - (h - 1) / 2) ** 2) / (
        ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
    )
    return (1.0 - spec.vignetting * r2).astype(np.float32)


def to_pixels(
    spec: ClipSpec, radiance: np.ndarray, fall_off: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(H, W, 3) uint8 BGR (grey) image of relative radiance (H, W): vignetting, gain, shot
    and read noise, clipping, the encoding curve, rounding."""
    signal = radiance * fall_off * (WHITE_LEVEL / PAPER)
    electrons_per_unit = FULL_WELL_E / spec.gain
    electrons = np.clip(signal, 0.0, None) * electrons_per_unit
    sigma = np.sqrt(electrons + READ_NOISE_E**2) / electrons_per_unit
    noisy = signal + sigma * rng.standard_normal(signal.shape).astype(np.float32)
    encoded = np.clip(noisy, 0.0, 1.0) ** (1.0 / spec.gamma)
    grey = np.rint(encoded * 255.0).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
