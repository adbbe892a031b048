"""fanfive's own sub-pixel marker corners: fit each outer edge to the image gradient, intersect.

OpenCV's ``CORNER_REFINE_SUBPIX`` looks for a saddle point near each corner; on a blurred
black square the blur rounds the corner inward, so its corners are pulled toward the marker
centre and the marker looks smaller, hence farther (a depth bias of centimetres at 3 m).
``CORNER_REFINE_APRILTAG`` fits lines to the edges and is unbiased but several times slower,
because it searches the whole quad again.

Here only the four outer edges of each already detected marker are measured: along each edge,
away from its ends (where the neighbouring edge's blur would bias it), short intensity
profiles are sampled across the edge; the sub-pixel edge position on each profile is the
centroid of the white-to-black gradient, which is unbiased for any symmetric blur; a
straight line is fitted through those positions (weighted by gradient strength) and adjacent
lines are intersected to give the corners. A second pass re-centres the profiles on the fitted
lines. Everything is vectorised over markers, edges and samples: one bilinear sampling per pass.

The same profiles measure each edge's blur (:func:`refine_edges`): the spread (standard
deviation) of the gradient across the edge, less a sharp edge's own spread in quadrature
(it reads low beyond about 1.5 px, where the profile, kept inside the black border, cuts
the blurred edge's tails). Motion blurs the
edges across the motion and leaves those along it sharp, so the four figures also say which
way a marker moved.

Corners are in pixels, OpenCV's image frame (x right, y down, pixel centres at integers), in
ArUco's order (clockwise from the marker's top-left as seen in the image).
"""

from __future__ import annotations

import cv2
import numpy as np

from .corner_refinement_kernel import bilinear_kernel, fit_profiles_kernel, profile_points_kernel

SAMPLES_PER_EDGE = 12
"""Profiles across each edge."""
PROFILE_POINTS = 11
"""Intensity samples along each profile."""
EDGE_SPAN = (0.2, 0.8)
"""Fraction of the edge (from its first corner) the profiles cover; the ends are left out."""
PASSES = 2
GRADIENT_FLOOR = 0.1
"""Fraction of a profile's steepest fall subtracted from every fall before the centroid. Trade-off,
measured (raw median error; demo: ``fixtures/demo``, fanfive's renderer, mp4v; family: seed 1, a
tuning seed, 40 clips, gamma 2.1): 0 / 0.03 / 0.1 read the demo's head 1.45 / 1.17 / 2.27 mm and its
feet 1.56-1.69 / 1.20-1.27 / 1.00-1.11 mm, the family 6.6 / 6.0 / 5.6 mm (1-2 m: 6.6 / 5.7 / 4.3).
This floor is what moved the demo's head from 1.5 to 2.3 mm (not the blur-aware pose: without it,
with and without that pose, the head reads 1.46 mm); it stays for the webcam-like family, whose
noise on the white side it keeps out of the centroid."""
MAX_SHIFT_CELLS = 0.6
"""A refined corner farther than this (in marker cells) from the detected one is rejected."""


_T = np.linspace(*EDGE_SPAN, SAMPLES_PER_EDGE)
_U = np.linspace(-1.0, 1.0, PROFILE_POINTS)
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])


WEBCAM_GAMMA = 2.1
"""The encoding curve assumed for a camera (``--encoding-gamma`` sets the camera's own). Blur mixes
light, not encoded grey levels: on encoded pixels the white side of a blurred edge looks wider, so a
black square looks smaller (hence farther) by a fraction of its blur at every edge; the gradient
centroid is unbiased only in linear light, so :func:`refine_edges` undoes the curve first. A curve
undone too strongly makes the square look larger (nearer) instead, and the error grows with the
blur: fast motion shows it most.

Why 2.1: webcams encode close to sRGB (about a 2.2 power), and the webcam family draws each
camera's power from 1.8 to 2.4. On the family's seed 1 (a tuning seed since; 40 clips, the stage's
raw output), 2.0 / 2.1 / 2.2 / 2.4 read 5.6 / 5.6 / 6.1 / 8.2 mm median, 29.4 / 28.0 / 28.3 / 30.8
mm p95, depth bias +0.9 / -0.9 / -2.8 / -6.2 mm (each clip's own power: 5.1 / 25.7, -2.5):
overestimating the curve costs more than underestimating it, so the default sits at the range's
centre, a little under sRGB's. On the fast-motion clips (2 m/s, 10 ms exposure) 2.1 keeps the depth
bias within 10 mm on both seeds measured (-9.6 and +6.4 mm, against -16.6 and +0.7 with 2.2), each
clip's own power +2.1 and +2.5; on seed 2, held apart from this choice (24 clips, 61 detections),
-6.3 mm, interval [-13.8, 7.8].

fanfive's own renderer (:mod:`fanfive.capture.synthetic.renderer`) blurs encoded grey levels, as
if its camera had none: gamma 1 there."""


def encoding_gamma_for(source: str, given: float | None = None) -> float:
    """The encoding gamma to undo for frames from ``source`` (a ``fanfive`` SOURCE string):
    ``given`` when given and not 0 (``--encoding-gamma``), else 1 for the ``synthetic``
    renderer (it has no curve) and :data:`WEBCAM_GAMMA` for every other source (a camera, or a
    video a camera recorded). A video that fanfive's renderer wrote needs
    ``--encoding-gamma 1``."""
    if given:
        return float(given)
    return 1.0 if source.split(":", 1)[0] == "synthetic" else WEBCAM_GAMMA


def refine_corners(gray: np.ndarray, corners: np.ndarray, cells: int) -> np.ndarray:
    """Sub-pixel corners of detected markers (see :func:`refine_edges`)."""
    return refine_edges(gray, corners, cells)[0]


def refine_edges(
    gray: np.ndarray, corners: np.ndarray, cells: int, gamma: float = 1.0, compiled: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel corners of detected markers and the blur of each of their edges, measured on
    the image with its encoding curve (a ``gamma`` power, :data:`WEBCAM_GAMMA` for a webcam)
    undone.

    Args:
        gray: (H, W) uint8 grey image (a grey level of rounding is far below a marker edge's
            contrast).
        corners: (N, 4, 2) detected corners in pixels, ArUco order.
        cells: cells across a marker including its black border (6 for a 4x4 dictionary with
            a one-cell border); sets the profile length so that it stays inside the border.
        compiled: the edge fits by the numba kernels (:mod:`.corner_refinement_kernel`);
            False by their numpy reference (:func:`_fit_edges`), bit for bit the same.

    Returns:
        (N, 4, 2) float64 refined corners (a marker whose refinement fails keeps its
        corners) and (N, 4) the blur of edge i (from corner i to corner i + 1): the standard
        deviation of its blur across the edge, pixels; NaN where the refinement failed.
    """
    c0 = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    n = len(c0)
    if n == 0:
        return c0.copy(), np.zeros((0, 4))
    side = np.sqrt(((c0[:, _NEXT] - c0) ** 2).sum(axis=2)).mean(axis=1)  # (N,)
    cell = side / cells
    half_width = np.clip(0.75 * cell, 1.5, 6.0)  # (N,) profile half-length, pixels
    linear = None if gamma == 1.0 else (np.arange(256) / 255.0) ** gamma * 255.0
    c = c0
    ok = np.ones(n, dtype=bool)
    spread = np.full((n, 4), np.nan)
    for _ in range(PASSES):
        point, direction, good, spread = _fit_edges(gray, linear, c, half_width, compiled)
        new = _intersect(point, direction)
        ok &= good & np.isfinite(new).all(axis=(1, 2))
        c = np.where(ok[:, None, None], new, c0)
    shift = np.sqrt(((c - c0) ** 2).sum(axis=2)).max(axis=1)
    ok &= shift <= MAX_SHIFT_CELLS * np.maximum(cell, 1.0) + 1.0
    # A sharp edge's own spread: the pixel's footprint and the profile's spacing (uniform
    # over one pixel and over one step: variance 1/12 each).
    step = 2.0 * half_width / (PROFILE_POINTS - 1)
    sharp = (1.0 + step**2) / 12.0
    blur = np.sqrt(np.clip(spread**2 - sharp[:, None], 0.0, None))
    return np.where(ok[:, None, None], c, c0), np.where(ok[:, None], blur, np.nan)


def _sample(
    img: np.ndarray, linear: np.ndarray | None, pts: np.ndarray, compiled: bool
) -> np.ndarray:
    """``img`` (H, W) uint8 at pixel coordinates ``pts`` (..., 2), bilinear, the border
    replicated: with no curve (``linear`` None) by ``cv2.remap`` on the grey levels as they are
    (rounded to whole levels, as the stage always measured fanfive's own renders); else each
    sample's four neighbours mapped through ``linear`` (256,) (the curve undone) and then
    interpolated, so that only they go through the curve, not the whole frame (a LUT over a
    1280x720 frame cost as much as the rest of the refinement); ``compiled``: that by
    :func:`~.corner_refinement_kernel.bilinear_kernel`, else by :func:`_bilinear`."""
    if linear is None:
        flat = pts.reshape(-1, pts.shape[-2], 2).astype(np.float32)
        prof = cv2.remap(
            img, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        return prof.reshape(pts.shape[:-1]).astype(np.float64)
    if compiled:
        return bilinear_kernel(img, linear, pts)
    return _bilinear(img, linear, pts[..., 0], pts[..., 1])


def _bilinear(img: np.ndarray, linear: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``img`` (H, W) uint8 at pixel coordinates ``x``, ``y`` (any shape), its grey levels
    mapped through ``linear`` (256,) before the bilinear interpolation, the border replicated."""
    h, w = img.shape
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.intp), w - 2) if w > 1 else np.zeros(x.shape, np.intp)
    y0 = np.minimum(y.astype(np.intp), h - 2) if h > 1 else np.zeros(y.shape, np.intp)
    fx, fy = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    top = linear[img[y0, x0]] * (1 - fx) + linear[img[y0, x1]] * fx
    bottom = linear[img[y1, x0]] * (1 - fx) + linear[img[y1, x1]] * fx
    return top * (1 - fy) + bottom * fy


def _fit_edges(
    img: np.ndarray,
    linear: np.ndarray | None,
    c: np.ndarray,
    half_width: np.ndarray,
    compiled: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four fitted edge lines, each a point and a direction (N, 4, 2), whether all
    four edges of a marker were measurable (N,), and each edge's gradient spread (N, 4),
    pixels (the strength-weighted mean over its profiles of their standard deviations).
    ``compiled``: by the numba kernels; the numpy body below is their reference."""
    if compiled:
        normal, pts = profile_points_kernel(c, half_width, _T, _U)
        prof = _sample(img, linear, pts, compiled=True)
        return fit_profiles_kernel(prof, c, normal, half_width, _T, _U, GRADIENT_FLOOR)
    a = c
    e = c[:, _NEXT] - a  # edge vectors (N, 4, 2)
    length = np.sqrt((e**2).sum(axis=2, keepdims=True))
    normal = np.stack([-e[..., 1], e[..., 0]], axis=-1) / np.maximum(length, 1e-9)
    # The inward side is the one the marker's centre is on.
    centre = c.mean(axis=1, keepdims=True)
    normal = np.where(((centre - a) * normal).sum(axis=2, keepdims=True) < 0, -normal, normal)
    base = a[:, :, None, :] + _T[:, None] * e[:, :, None, :]  # (N, 4, S, 2)
    s = half_width[:, None, None, None] * _U  # (N, 1, 1, P) offsets along the inward normal
    pts = base[..., None, :] + s[..., None] * normal[:, :, None, None, :]  # (N, 4, S, P, 2)
    prof = _sample(img, linear, pts, compiled=False)  # (N, 4, S, P)
    # White outside to black border: the intensity falls going inward.
    fall = prof[..., :-1] - prof[..., 1:]  # (N, 4, S, P-1)
    # Only the falls well above the noise: pixel noise clipped at zero would otherwise add
    # weight where the noise is larger (the white side, in linear light).
    floor = GRADIENT_FLOOR * fall.max(axis=-1, keepdims=True)
    g = np.maximum(fall - floor, 0.0)
    mid = 0.5 * (s[..., 1:] + s[..., :-1])
    strength = g.sum(axis=-1)  # (N, 4, S)
    offset = (g * mid).sum(axis=-1) / np.maximum(strength, 1e-9)
    # Profiles with a weak edge (occluded, out of frame, a printing flaw) are left out.
    w = np.where(strength > 0.3 * np.median(strength, axis=2, keepdims=True), strength, 0.0)
    # Offset along the normal as a straight line in t: a weighted least-squares fit.
    sw = w.sum(axis=2)
    good = (sw > 0).all(axis=1) & (np.count_nonzero(w, axis=2) >= 3).all(axis=1)
    sw = np.maximum(sw, 1e-12)
    tm = (w * _T).sum(axis=2) / sw
    om = (w * offset).sum(axis=2) / sw
    dt = _T - tm[..., None]
    slope = (w * dt * offset).sum(axis=2) / np.maximum((w * dt**2).sum(axis=2), 1e-12)
    point = a + tm[..., None] * e + om[..., None] * normal
    direction = e + slope[..., None] * normal
    var = (g * (mid - offset[..., None]) ** 2).sum(axis=-1) / np.maximum(strength, 1e-9)
    spread = np.sqrt((w * var).sum(axis=2) / sw)
    return point, direction, good, spread


def _intersect(point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Corner i is where edge i-1 (ending at it) meets edge i (starting at it)."""
    p1, d1 = point[:, _PREV], direction[:, _PREV]
    p2, d2 = point, direction
    den = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    q = p2 - p1
    num = q[..., 0] * d2[..., 1] - q[..., 1] * d2[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return p1 + (num / den)[..., None] * d1
