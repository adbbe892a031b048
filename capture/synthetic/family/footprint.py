"""Where a clip's markers fall in one frame: pixel boxes over the frame's whole exposure
window (every row's exposure, first to last), grouped where they overlap, and how fast their
paper moves in the image. Both renderers draw only inside these boxes."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .paper import bend, half_extent
from .scene import ClipSpec

_WINDOW_SAMPLES = 9
_PAD_PX = 4


@dataclass(frozen=True)
class Group:
    """Markers (indices into the clip's tracks) whose boxes overlap, their common box
    (x0, y0, x1, y1) pixels (end exclusive) and the fastest image speed of their paper's
    corners and edge midpoints, px/s."""

    markers: tuple[int, ...]
    box: tuple[int, int, int, int]
    speed_px: float


def camera_matrix(spec: ClipSpec) -> np.ndarray:
    f = spec.focal_px
    return np.array([[f, 0, (spec.width - 1) / 2], [0, f, (spec.height - 1) / 2], [0, 0, 1.0]])


def cells_of(dictionary: cv2.aruco.Dictionary) -> int:
    return int(dictionary.markerSize) + 2


def outline(spec: ClipSpec, marker: int, cells: int) -> np.ndarray:
    """(8, 3) marker-frame points bounding the bent paper and its fingertip's sphere."""
    p = half_extent(spec.size, cells)
    x = np.array([-p, 0, p, p, p, 0, -p, -p])
    y = np.array([p, p, p, 0, -p, -p, -p, 0])
    pts, _ = bend(spec.prints[marker].curvature, x, y)
    return pts


def groups(spec: ClipSpec, t: float, cells: int) -> list[Group]:
    """The frame at ``t``'s marker groups (markers behind the camera or out of view left out)."""
    k = camera_matrix(spec)
    half = 0.5 * (spec.readout_s + spec.exposure_s)
    times = t + np.linspace(-half, half, _WINDOW_SAMPLES)
    boxes: list[tuple[int, int, int, int] | None] = []
    speeds: list[float] = []
    for m, track in enumerate(spec.tracks):
        rots, centres = track.poses(times)
        local = outline(spec, m, cells)
        pr = spec.prints[m]
        if pr.occluder_radius > 0:
            r = pr.occluder_radius
            local = np.vstack([local, pr.occluder_centre + r * np.vstack([np.eye(3), -np.eye(3)])])
        cam = np.einsum("nij,kj->nki", rots, local) + centres[:, None]
        if np.any(cam[..., 2] < 0.05):
            boxes.append(None)
            speeds.append(0.0)
            continue
        px = (cam @ k.T)[..., :2] / cam[..., 2:3]
        lo = np.floor(px.reshape(-1, 2).min(axis=0)).astype(int) - _PAD_PX
        hi = np.ceil(px.reshape(-1, 2).max(axis=0)).astype(int) + _PAD_PX + 1
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], spec.width), min(hi[1], spec.height)
        boxes.append((x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None)
        step = np.linalg.norm(np.diff(px, axis=0), axis=2).max() if len(times) > 1 else 0.0
        speeds.append(float(step / (times[1] - times[0])) if half > 0 else 0.0)
    out: list[Group] = []
    pending: list[tuple[int, ...]] = [(m,) for m, b in enumerate(boxes) if b is not None]
    merged = [boxes[m[0]] for m in pending]
    changed = True
    while changed:
        changed = False
        for i in range(len(pending)):
            for j in range(i + 1, len(pending)):
                a, b = merged[i], merged[j]
                assert a is not None and b is not None
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    merged[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                    pending[i] = pending[i] + pending[j]
                    del pending[j], merged[j]
                    changed = True
                    break
            if changed:
                break
    for members, box in zip(pending, merged, strict=True):
        assert box is not None
        out.append(Group(members, box, max(speeds[m] for m in members)))
    return out
