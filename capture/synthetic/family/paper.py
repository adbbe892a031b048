"""The printed marker: its cells, the paper's curved surface, glare on it, a fingertip over it.

Paper coordinates (x, y) are metres on the flat sheet, origin at the black square's centre,
x right, y up (the marker's own axes). The sheet is bent about its y axis into a cylinder of
curvature ``k`` (1/m): the flat point (x, y) sits at marker-frame ``(sin(k x) / k, y,
(cos(k x) - 1) / k)``, so the centre stays at the origin and, for ``k > 0``, the sides bend back,
away from a camera the marker faces (z out of the printed face). The sheet is the black square
and a white quiet zone :data:`QUIET_ZONE_CELLS` cells wide.
"""

from __future__ import annotations

import cv2
import numpy as np

from .scene import Print

INK = 0.04
"""Reflectance of the black ink."""
PAPER = 0.85
"""Reflectance of white paper."""
SKIN = 0.33
"""Reflectance of a fingertip."""
QUIET_ZONE_CELLS = 1.0


def cell_table(dictionary: cv2.aruco.Dictionary, marker_id: int) -> np.ndarray:
    """(cells, cells) reflectance of the black square, one value per cell, row 0 at the top
    (cells = marker bits + 2 border cells)."""
    cells = int(dictionary.markerSize) + 2
    bits = cv2.aruco.generateImageMarker(dictionary, int(marker_id), cells, borderBits=1)
    return np.where(bits > 127, PAPER, INK).astype(np.float32)


def half_extent(size: float, cells: int) -> float:
    """Half the paper's side, metres, for a black square of side ``size``."""
    return 0.5 * size * (cells + 2 * QUIET_ZONE_CELLS) / cells


def reflectance(table: np.ndarray, size: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Reflectance at paper points (x, y) (metres); NaN off the paper. Exact cell edges."""
    cells = table.shape[0]
    cell = size / cells
    col = np.floor((x + 0.5 * size) / cell)
    row = np.floor((0.5 * size - y) / cell)
    inside = (col >= 0) & (col < cells) & (row >= 0) & (row < cells)
    out = np.full(np.shape(x), PAPER, np.float32)
    ci = np.clip(col, 0, cells - 1).astype(int)
    ri = np.clip(row, 0, cells - 1).astype(int)
    out = np.where(inside, table[ri, ci], out)
    p = half_extent(size, cells)
    on_paper = (np.abs(x) <= p) & (np.abs(y) <= p)
    return np.where(on_paper, out, np.nan)


def bend(k: float, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marker-frame points (..., 3) and unit normals (..., 3) of flat paper points (x, y)."""
    a = k * x
    sinc = np.sinc(a / np.pi)  # sin(a) / a, 1 at a = 0
    px = x * sinc
    pz = -x * np.sin(0.5 * a) * np.sinc(0.5 * a / np.pi)  # (cos(a) - 1) / k, stable at k = 0
    points = np.stack([px, np.broadcast_to(y, np.shape(px)), pz], axis=-1)
    normals = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=-1)
    return points, normals


def intersect(k: float, origin: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rays (N, 3) in the marker frame against the bent sheet.

    Returns the ray parameter t (N,) (NaN when the ray misses the sheet's cylinder or runs
    parallel to it), and the hit's flat paper coordinates x, y (N,). Newton's method on the
    height field ``z = -k X^2 / (1 + sqrt(1 - k^2 X^2))`` from the plane z = 0.
    """
    ox, oy, oz = origin.T
    dx, dy, dz = direction.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -oz / dz
        for _ in range(5):
            xx = ox + t * dx
            root = np.sqrt(np.clip(1.0 - (k * xx) ** 2, 1e-12, None))
            height = -k * xx**2 / (1.0 + root)
            slope = -k * xx / root
            t = t - (oz + t * dz - height) / (dz - slope * dx)
        xx = ox + t * dx
        ka = np.clip(k * xx, -1.0, 1.0)
        x_flat = np.where(abs(k) < 1e-9, xx, np.arcsin(ka) / np.where(abs(k) < 1e-9, 1.0, k))
        y_flat = oy + t * dy
    bad = ~np.isfinite(t) | (t <= 0) | (np.abs(k * xx) >= 1.0)
    t = np.where(bad, np.nan, t)
    return t, x_flat, y_flat


def glare(
    spec: Print, light_dir: np.ndarray, points: np.ndarray, normals: np.ndarray
) -> np.ndarray:
    """Radiance of the glossy highlight (fraction of white paper's) at camera-frame points
    (..., 3) with unit normals (..., 3): a Phong lobe ``glare * max(r . v, 0) ** exponent``
    around the mirror direction r of the light, v toward the camera."""
    if spec.glare <= 0:
        return np.zeros(points.shape[:-1], np.float32)
    light = light_dir / np.linalg.norm(light_dir)
    r = light - 2.0 * (normals @ light)[..., None] * normals
    v = -points / np.linalg.norm(points, axis=-1, keepdims=True)
    c = np.clip(np.einsum("...i,...i->...", r, v), 0.0, 1.0)
    return (spec.glare * PAPER * c**spec.glare_exponent).astype(np.float32)
