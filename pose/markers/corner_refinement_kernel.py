"""The edge fits of :func:`~.corner_refinement.refine_edges`, compiled: numba loops over markers,
edges and profiles instead of some fifty numpy operations on arrays of a few thousand
samples a pass (whose per-call overhead was a fifth of the marker stage's time a 1280x720
frame of six markers). Same arithmetic, operation for operation, and numpy's order of
summation (:func:`_sum`), so the results equal the numpy body of
:func:`~.corner_refinement._fit_edges`, the reference they are tested against, bit for bit.

Three kernels a pass: :func:`profile_points_kernel` (where to sample), the sampling itself
(:func:`bilinear_kernel` through the encoding curve, or ``cv2.remap`` on the grey levels as
they are) and :func:`fit_profiles_kernel` (the lines through the edge positions).

Importing this module compiles the kernels or loads them from numba's on-disk cache.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_NEXT = (1, 2, 3, 0)


@njit(cache=True)
def _sum(a: np.ndarray) -> float:
    """Sum of a short 1-D array in numpy's order for a contiguous reduction: pairwise in eight
    running partial sums (``np.add.reduce``), so that the kernels round as numpy does."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r = a[:8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[i]
        i += 1
    return res


@njit(cache=True)
def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array without NaN."""
    s = np.sort(a)
    n = s.shape[0]
    if n % 2:
        return s[n // 2]
    return (s[n // 2 - 1] + s[n // 2]) / 2.0


@njit(cache=True)
def _inward_normals(c: np.ndarray) -> np.ndarray:
    """(N, 4, 2) unit normal of each edge (corner i to i + 1) of corners ``c`` (N, 4, 2),
    on the side the marker's centre is on."""
    n = c.shape[0]
    normal = np.empty((n, 4, 2))
    for k in range(n):
        cx = (((c[k, 0, 0] + c[k, 1, 0]) + c[k, 2, 0]) + c[k, 3, 0]) / 4.0
        cy = (((c[k, 0, 1] + c[k, 1, 1]) + c[k, 2, 1]) + c[k, 3, 1]) / 4.0
        for e in range(4):
            ex = c[k, _NEXT[e], 0] - c[k, e, 0]
            ey = c[k, _NEXT[e], 1] - c[k, e, 1]
            length = max(math.sqrt(ex * ex + ey * ey), 1e-9)
            nx, ny = -ey / length, ex / length
            if (cx - c[k, e, 0]) * nx + (cy - c[k, e, 1]) * ny < 0:
                nx, ny = -nx, -ny
            normal[k, e, 0], normal[k, e, 1] = nx, ny
    return normal


@njit(cache=True)
def profile_points_kernel(
    c: np.ndarray, half_width: np.ndarray, t: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where each edge's profiles are sampled.

    Args:
        c: (N, 4, 2) corners, pixels.
        half_width: (N,) profile half-length, pixels.
        t: (S,) profile positions along an edge, fractions of it from its first corner.
        u: (P,) sample positions along a profile, fractions of the half-length inward.

    Returns the inward normals (N, 4, 2) and the sample points (N, 4, S, P, 2), pixels.
    """
    n = c.shape[0]
    normal = _inward_normals(c)
    pts = np.empty((n, 4, t.shape[0], u.shape[0], 2))
    for k in range(n):
        for e in range(4):
            ex = c[k, _NEXT[e], 0] - c[k, e, 0]
            ey = c[k, _NEXT[e], 1] - c[k, e, 1]
            for i in range(t.shape[0]):
                bx = c[k, e, 0] + t[i] * ex
                by = c[k, e, 1] + t[i] * ey
                for j in range(u.shape[0]):
                    s = half_width[k] * u[j]
                    pts[k, e, i, j, 0] = bx + s * normal[k, e, 0]
                    pts[k, e, i, j, 1] = by + s * normal[k, e, 1]
    return normal, pts


@njit(cache=True)
def bilinear_kernel(img: np.ndarray, linear: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``img`` (H, W) uint8 at ``pts`` (N, 4, S, P, 2), each sample's four neighbours mapped
    through ``linear`` (256,) and then interpolated, the border replicated: (N, 4, S, P)."""
    h, w = img.shape
    n, _, ns, npts, _ = pts.shape
    out = np.empty((n, 4, ns, npts))
    for k in range(n):
        for e in range(4):
            for i in range(ns):
                for j in range(npts):
                    x = min(max(pts[k, e, i, j, 0], 0.0), w - 1.0)
                    y = min(max(pts[k, e, i, j, 1], 0.0), h - 1.0)
                    x0 = min(int(x), w - 2) if w > 1 else 0
                    y0 = min(int(y), h - 2) if h > 1 else 0
                    fx, fy = x - x0, y - y0
                    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
                    top = linear[img[y0, x0]] * (1 - fx) + linear[img[y0, x1]] * fx
                    bottom = linear[img[y1, x0]] * (1 - fx) + linear[img[y1, x1]] * fx
                    out[k, e, i, j] = top * (1 - fy) + bottom * fy
    return out


@njit(cache=True)
def fit_profiles_kernel(
    prof: np.ndarray,
    c: np.ndarray,
    normal: np.ndarray,
    half_width: np.ndarray,
    t: np.ndarray,
    u: np.ndarray,
    floor_fraction: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fitted edge lines from the sampled profiles ``prof`` (N, 4, S, P) (points of
    :func:`profile_points_kernel` from ``c``, ``half_width``, ``t``, ``u``; ``normal`` its
    normals): each a point and a direction (N, 4, 2), whether all four edges of a marker were
    measurable (N,), and each edge's gradient spread (N, 4), pixels. ``floor_fraction``: the
    fraction of a profile's steepest fall subtracted from its falls."""
    n, _, ns, npts = prof.shape
    point = np.empty((n, 4, 2))
    direction = np.empty((n, 4, 2))
    good = np.ones(n, dtype=np.bool_)
    spread = np.empty((n, 4))
    mid = np.empty(npts - 1)
    g = np.empty((ns, npts - 1))  # the falls above the floor, each profile
    term = np.empty(npts - 1)
    strength = np.empty(ns)
    offset = np.empty(ns)
    w = np.empty(ns)
    term_s = np.empty(ns)
    for k in range(n):
        for j in range(npts - 1):
            mid[j] = 0.5 * (half_width[k] * u[j + 1] + half_width[k] * u[j])
        for e in range(4):
            for i in range(ns):
                fmax = -np.inf
                for j in range(npts - 1):
                    fmax = max(fmax, prof[k, e, i, j] - prof[k, e, i, j + 1])
                floor = floor_fraction * fmax
                for j in range(npts - 1):
                    v = (prof[k, e, i, j] - prof[k, e, i, j + 1]) - floor
                    g[i, j] = v if v > 0.0 else 0.0
                    term[j] = g[i, j] * mid[j]
                strength[i] = _sum(g[i])
                offset[i] = _sum(term) / max(strength[i], 1e-9)
            # Profiles with a weak edge are left out.
            cut = 0.3 * _median(strength)
            used = 0
            for i in range(ns):
                w[i] = strength[i] if strength[i] > cut else 0.0
                if w[i] != 0.0:
                    used += 1
            sw = _sum(w)
            if not (sw > 0 and used >= 3):
                good[k] = False
            sw = max(sw, 1e-12)
            # Offset along the normal as a straight line in t: weighted least squares.
            for i in range(ns):
                term_s[i] = w[i] * t[i]
            tm = _sum(term_s) / sw
            for i in range(ns):
                term_s[i] = w[i] * offset[i]
            om = _sum(term_s) / sw
            for i in range(ns):
                term_s[i] = w[i] * (t[i] - tm) * offset[i]
            num = _sum(term_s)
            for i in range(ns):
                dt = t[i] - tm
                term_s[i] = w[i] * (dt * dt)
            slope = num / max(_sum(term_s), 1e-12)
            ex = c[k, _NEXT[e], 0] - c[k, e, 0]
            ey = c[k, _NEXT[e], 1] - c[k, e, 1]
            nx, ny = normal[k, e, 0], normal[k, e, 1]
            point[k, e, 0] = (c[k, e, 0] + tm * ex) + om * nx
            point[k, e, 1] = (c[k, e, 1] + tm * ey) + om * ny
            direction[k, e, 0] = ex + slope * nx
            direction[k, e, 1] = ey + slope * ny
            for i in range(ns):
                for j in range(npts - 1):
                    d = mid[j] - offset[i]
                    term[j] = g[i, j] * (d * d)
                term_s[i] = w[i] * (_sum(term) / max(strength[i], 1e-9))
            spread[k, e] = math.sqrt(_sum(term_s) / sw)
    return point, direction, good, spread
