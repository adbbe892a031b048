"""Blur-aware marker pose: each marker's pose from its edges, each edge trusted by its sharpness.

A blurred edge's fitted position is noisier than a sharp one's (fewer, flatter gradients under
the same pixel noise and codec loss), and on a moving marker the blur differs edge by edge:
the edges across the motion smear, those along it stay sharp. ``SOLVEPNP_IPPE_SQUARE`` weighs
the four corners alike, so one smeared edge tilts the whole pose, and a tilt moves the depth.

Here, for every detected marker and each of its two IPPE solutions:

1. the blur of each edge is what :func:`~.corner_refinement.refine_edges` measured (standard
   deviation across the edge, pixels);
2. the pose is refined by Gauss-Newton on the distances of the projected corners to the
   fitted edge lines (each edge's two end corners, along that edge's normal only: a blurred
   edge says nothing about where along it the corner lies), each edge weighted by the inverse
   of its expected position variance ``EDGE_FLOOR_PX**2 + (BLUR_NOISE_RATIO * blur)**2``: the
   rotation (and with it the depth) leans on the sharp edges, and the marker's apparent size
   across the blur, which the gradient centroids keep unbiased for a symmetric smear, sets
   the depth;
3. the solutions' reprojection errors are recomputed, so the ambiguity choice and the fusion
   weights (:mod:`.detection`) see the refined poses.

Stateless: a function of one frame's detections.
"""

from __future__ import annotations

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel

EDGE_FLOOR_PX = 0.05
"""Position noise of a sharp edge's fitted line, pixels."""
BLUR_NOISE_RATIO = 0.1
"""Position noise of a blurred edge's fitted line per pixel of blur."""
STEPS = 5
"""Gauss-Newton steps per solution."""

_NEXT = np.array([1, 2, 3, 0])


def edge_weights(blur: np.ndarray) -> np.ndarray:
    """(K, 4) inverse position variances (1/px²) of edges with blur ``blur`` (K, 4) pixels
    (NaN, unmeasured, counts as sharp)."""
    b = np.where(np.isfinite(blur), blur, 0.0)
    return 1.0 / (EDGE_FLOOR_PX**2 + (BLUR_NOISE_RATIO * b) ** 2)


def refine_on_edges(
    object_points: np.ndarray,
    corners: np.ndarray,
    weights: np.ndarray,
    camera: CameraModel,
    rotation: np.ndarray,
    translation: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """One marker's pose refined on its edge lines.

    Args:
        object_points: (4, 3) corners in the marker's frame, metres, ArUco order.
        corners: (4, 2) measured corners, pixels (corner i and i + 1 span edge i).
        weights: (4,) inverse variance of each edge's position, 1/px².
        rotation, translation: the start (marker to camera axes; camera frame, metres).

    Returns:
        rotation, translation and the RMS corner reprojection error (pixels).
    """
    edge = corners[_NEXT] - corners
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    # Residual rows: edge i at its corners i and i + 1.
    which = np.concatenate([np.arange(4), _NEXT])
    line = np.tile(np.arange(4), 2)
    n = normal[line]  # (8, 2)
    anchor = corners[line]
    sw = np.sqrt(weights[line])
    rvec = cv2.Rodrigues(rotation)[0]
    tvec = np.asarray(translation, float).reshape(3, 1).copy()
    for _ in range(STEPS):
        proj, jac = cv2.projectPoints(object_points, rvec, tvec, camera.matrix, camera.distortion)
        p = proj.reshape(-1, 2)[which]
        j = jac[:, :6].reshape(4, 2, 6)[which]  # (8, 2, 6)
        r = sw * np.einsum("ki,ki->k", n, p - anchor)
        jr = sw[:, None] * np.einsum("ki,kij->kj", n, j)
        step = np.linalg.lstsq(jr, -r, rcond=None)[0]
        rvec, tvec = rvec + step[:3, None], tvec + step[3:, None]
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec)) and tvec[2, 0] > 0):
        rvec, tvec = cv2.Rodrigues(rotation)[0], np.asarray(translation, float).reshape(3, 1)
    proj, _ = cv2.projectPoints(object_points, rvec, tvec, camera.matrix, camera.distortion)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners) ** 2, axis=1))))
    return cv2.Rodrigues(rvec)[0], tvec.ravel(), rms
