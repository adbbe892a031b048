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
3. the solutions' reprojection errors are recomputed (RMS over the corners, pixels), so the
   ambiguity choice and the fusion weights (:mod:`.detection`) see the refined poses.

What removed the blur's depth bias on the webcam family is measuring the edges in linear light
(:data:`~.corner_refinement.WEBCAM_GAMMA`); this weighting changed little there (seed 0, 40
clips: median / p95 9.7 / 43.1 mm with equal weights, 9.8 / 42.7 with these), and a rotation
prior from the previous frame (tried: sigma 0.01 rad + 3 rad/s x age) changed nothing and cost
time, so it is not here.

Stateless: a function of one frame's detections.
"""

from __future__ import annotations

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel

from .blur_pose_kernel import refine_on_edges_kernel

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


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices of vectors (..., 3)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([o, -z, y, z, o, -x, -y, x, o], axis=-1).reshape(*v.shape[:-1], 3, 3)


def _exp(w: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of rotation vectors (..., 3) (Rodrigues' formula)."""
    angle = np.linalg.norm(w, axis=-1)[..., None, None]
    a = np.sinc(angle / np.pi)
    b = 0.5 * np.sinc(0.5 * angle / np.pi) ** 2
    k = _skew(w)
    return np.eye(3) + a * k + b * (k @ k)


def refine_on_edges(
    object_points: np.ndarray,
    corners: np.ndarray,
    weights: np.ndarray,
    camera: CameraModel,
    rotations: np.ndarray,
    translations: np.ndarray,
    compiled: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses of M markers refined on their edge lines, all at once.

    Args:
        object_points: (M, 4, 3) corners in each marker's frame, metres, ArUco order.
        corners: (M, 4, 2) measured corners, pixels (corner i and i + 1 span edge i).
        weights: (M, 4) inverse variance of each edge's position, 1/px².
        rotations, translations: (M, 3, 3) and (M, 3), the starts (marker to camera axes;
            camera frame, metres).

    Returns:
        the refined rotations (M, 3, 3) and translations (M, 3); a marker whose refinement
        leaves the front of the camera or diverges keeps its start.

    The corners are undistorted first (the camera's lens model) and the fit runs on the
    normalised image plane, residuals scaled by the focal length to pixels; each step
    updates the rotation on the left, ``R <- Exp(dw) R``. ``compiled`` runs the steps as the
    numba kernel (:mod:`.blur_pose_kernel`); False runs the numpy body below, its reference.
    """
    m = len(corners)
    if m == 0:
        return rotations.copy(), translations.copy()
    und = cv2.undistortPoints(
        corners.reshape(-1, 1, 2).astype(np.float64), camera.matrix, camera.distortion
    ).reshape(m, 4, 2)
    f = 0.5 * (camera.fx + camera.fy)
    if compiled:
        r_est, t_est = refine_on_edges_kernel(
            np.ascontiguousarray(object_points, dtype=np.float64),
            np.ascontiguousarray(und),
            np.ascontiguousarray(weights, dtype=np.float64),
            float(f),
            np.ascontiguousarray(rotations, dtype=np.float64),
            np.ascontiguousarray(translations, dtype=np.float64),
            STEPS,
        )
        return _keep_sane(r_est, t_est, rotations, translations)
    edge = und[:, _NEXT] - und
    normal = np.stack([-edge[..., 1], edge[..., 0]], axis=-1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    # Residual rows: edge i at its corners i and i + 1.
    which = np.concatenate([np.arange(4), _NEXT])
    line = np.tile(np.arange(4), 2)
    n = normal[:, line]  # (M, 8, 2)
    anchor = und[:, line]
    sw = f * np.sqrt(weights[:, line])  # (M, 8)
    obj = object_points[:, which]  # (M, 8, 3)
    r_est, t_est = rotations.copy(), translations.copy()
    for _ in range(STEPS):
        rp = np.einsum("mij,mkj->mki", r_est, obj)  # (M, 8, 3)
        x = rp + t_est[:, None]
        z = x[..., 2:3]
        proj = x[..., :2] / z
        # d(proj)/dX (M, 8, 2, 3)
        dp = np.zeros((m, 8, 2, 3))
        dp[..., 0, 0] = dp[..., 1, 1] = 1.0 / z[..., 0]
        dp[..., :, 2] = -proj / z
        dx = np.concatenate([-_skew(rp), np.broadcast_to(np.eye(3), (m, 8, 3, 3))], axis=-1)
        j = sw[..., None] * np.einsum("mki,mkij->mkj", n, dp @ dx)  # (M, 8, 6)
        r = sw * np.einsum("mki,mki->mk", n, proj - anchor)
        jtj = np.einsum("mki,mkj->mij", j, j) + 1e-9 * np.eye(6)
        step = -np.linalg.solve(jtj, np.einsum("mki,mk->mi", j, r)[..., None])[..., 0]
        r_est = _exp(step[:, :3]) @ r_est
        t_est = t_est + step[:, 3:]
    return _keep_sane(r_est, t_est, rotations, translations)


def _keep_sane(
    r_est: np.ndarray, t_est: np.ndarray, rotations: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The refined poses, each that diverged or left the front of the camera replaced by its
    start."""
    bad = ~(np.isfinite(t_est).all(axis=1) & np.isfinite(r_est).all(axis=(1, 2)))
    bad |= t_est[:, 2] <= 0
    r_est[bad], t_est[bad] = rotations[bad], translations[bad]
    return r_est, t_est


def reprojection_rms(
    object_points: np.ndarray,
    corners: np.ndarray,
    camera: CameraModel,
    rotations: np.ndarray,
    translations: np.ndarray,
) -> np.ndarray:
    """(M,) RMS distance (pixels) of M markers' projected corners (poses ``rotations`` (M, 3, 3),
    ``translations`` (M, 3); ``object_points`` (M, 4, 3)) from their ``corners`` (M, 4, 2), with
    the camera's lens model, in one ``cv2.projectPoints`` call."""
    if len(corners) == 0:
        return np.zeros(0)
    cam_points = np.einsum("mij,mkj->mki", rotations, object_points) + translations[:, None]
    proj, _ = cv2.projectPoints(
        cam_points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.matrix, camera.distortion
    )
    d = proj.reshape(corners.shape) - corners
    return np.sqrt((d**2).sum(axis=-1).mean(axis=-1))
