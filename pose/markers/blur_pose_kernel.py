"""The edge-line refinement of :func:`~.blur_pose.refine_on_edges`, compiled: one numba loop over
markers with 6 x 6 normal equations, instead of numpy's batched small matrices (which cost
9 ms a 1280x720 frame of six markers, more than OpenCV's whole SUBPIX detection did in the
bench's run: a fifth of the stage). Same arithmetic, step for step; ``refine_on_edges``'s numpy
body is the reference it is tested against.

Importing this module compiles the kernel or loads it from numba's on-disk cache.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_NEXT = (1, 2, 3, 0)


@njit(cache=True)
def _exp_left(w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Exp(w) @ r for a rotation vector w (3,) and a rotation matrix r (3, 3) (Rodrigues)."""
    angle = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if angle < 1e-12:
        a, b = 1.0, 0.5
    else:
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / (angle * angle)
    k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    e = np.eye(3) + a * k + b * (k @ k)
    return e @ r


@njit(cache=True)
def refine_on_edges_kernel(
    obj: np.ndarray,
    und: np.ndarray,
    weights: np.ndarray,
    f: float,
    rotations: np.ndarray,
    translations: np.ndarray,
    steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton on the edge-line distances of M markers.

    Args:
        obj: (M, 4, 3) corners in each marker's frame, metres.
        und: (M, 4, 2) measured corners on the normalised image plane.
        weights: (M, 4) inverse position variance of each edge, 1/px².
        f: focal length, pixels (residuals scaled to pixels).
        rotations, translations: (M, 3, 3), (M, 3) starts.
        steps: Gauss-Newton steps.

    Returns the refined (M, 3, 3) rotations and (M, 3) translations (no checks: the caller
    keeps the start of a marker that diverged).
    """
    m = und.shape[0]
    r_out = rotations.copy()
    t_out = translations.copy()
    jtj = np.empty((6, 6))
    jtr = np.empty(6)
    row = np.empty(6)
    for k in range(m):
        r = r_out[k].copy()
        t = t_out[k].copy()
        for _ in range(steps):
            jtj[:] = 0.0
            jtr[:] = 0.0
            for e in range(4):
                e2 = _NEXT[e]
                ex = und[k, e2, 0] - und[k, e, 0]
                ey = und[k, e2, 1] - und[k, e, 1]
                norm = max(math.sqrt(ex * ex + ey * ey), 1e-12)
                nx, ny = -ey / norm, ex / norm
                sw = f * math.sqrt(weights[k, e])
                for c in (e, e2):
                    # rp = R obj, x = rp + t
                    rp0 = r[0, 0] * obj[k, c, 0] + r[0, 1] * obj[k, c, 1] + r[0, 2] * obj[k, c, 2]
                    rp1 = r[1, 0] * obj[k, c, 0] + r[1, 1] * obj[k, c, 1] + r[1, 2] * obj[k, c, 2]
                    rp2 = r[2, 0] * obj[k, c, 0] + r[2, 1] * obj[k, c, 1] + r[2, 2] * obj[k, c, 2]
                    x0, x1, z = rp0 + t[0], rp1 + t[1], rp2 + t[2]
                    px, py = x0 / z, x1 / z
                    # n . d(proj)/dX
                    g0, g1, g2 = nx / z, ny / z, -(nx * px + ny * py) / z
                    # d X / d w = -[rp]x ; d X / d t = I
                    row[0] = sw * (g2 * rp1 - g1 * rp2)
                    row[1] = sw * (g0 * rp2 - g2 * rp0)
                    row[2] = sw * (g1 * rp0 - g0 * rp1)
                    row[3], row[4], row[5] = sw * g0, sw * g1, sw * g2
                    res = sw * (nx * (px - und[k, e, 0]) + ny * (py - und[k, e, 1]))
                    for i in range(6):
                        jtr[i] += row[i] * res
                        for j in range(6):
                            jtj[i, j] += row[i] * row[j]
            for i in range(6):
                jtj[i, i] += 1e-9
            step = -np.linalg.solve(jtj, jtr)
            r = _exp_left(step[:3], r)
            t = t + step[3:]
        r_out[k] = r
        t_out[k] = t
    return r_out, t_out
