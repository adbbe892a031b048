"""What a frame source delivers: frames (of how many it holds), size, frame rate from its own
timestamps, drops. A damaged video ends the probe in its one-line error."""

from __future__ import annotations

import itertools

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError

from .base import open_source


def probe_source(spec: str, camera: CameraModel | None = None, frames: int = 60) -> str:
    """Read up to ``frames`` frames from ``spec``; a short human-readable report."""
    if frames <= 0:
        raise InputError("--frames must be positive")
    with open_source(spec, camera=camera) as src:
        got = list(itertools.islice(src, frames))
        dropped = src.dropped
        cam = src.camera
        count = src.frame_count
    if not got:
        return f"{spec}: no frames"
    t = np.array([f.t for f in got])
    dt = np.diff(t)
    rate = f"{1.0 / np.median(dt):.2f} fps median" if dt.size and np.median(dt) > 0 else "n/a"
    irregular = f", intervals {dt.min() * 1e3:.1f}-{dt.max() * 1e3:.1f} ms" if dt.size else ""
    depth = ", with depth" if got[0].depth is not None else ""
    w, h = cam.image_size
    of = f" of {count}" if count is not None else ""
    return (
        f"{spec}: {len(got)}{of} frames {w}x{h}{depth}, t {t[0]:.3f}-{t[-1]:.3f} s, {rate}"
        f"{irregular}, dropped {dropped}; fx {cam.fx:.1f} fy {cam.fy:.1f} "
        f"cx {cam.cx:.1f} cy {cam.cy:.1f}"
    )
