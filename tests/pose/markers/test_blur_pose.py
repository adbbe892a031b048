"""The blur-aware pose's edge-line refinement: it lands on the true pose from a perturbed start,
and its compiled kernel agrees with the numpy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.pose.markers.blur_pose import refine_on_edges, reprojection_rms

CAMERA = CameraModel.from_fov(1280, 720, math.radians(70))
HALF = 0.05
SQUARE = np.array([[-HALF, HALF, 0], [HALF, HALF, 0], [HALF, -HALF, 0], [-HALF, -HALF, 0]])


def _markers(m: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Object points, exact corner pixels, true rotations and translations of m markers."""
    rng = np.random.default_rng(seed)
    obj = np.repeat(SQUARE[None], m, axis=0)
    facing = Rotation.from_euler("x", np.pi).as_matrix()
    r = Rotation.from_rotvec(rng.normal(0, 0.3, (m, 3))).as_matrix() @ facing
    t = np.c_[rng.uniform(-0.5, 0.5, (m, 2)), rng.uniform(1.5, 3.5, m)]
    x = np.einsum("mij,mkj->mki", r, obj) + t[:, None]
    px = x[..., :2] / x[..., 2:] * CAMERA.fx + np.array([CAMERA.cx, CAMERA.cy])
    return obj, px, r, t


@pytest.mark.parametrize("compiled", [True, False])
def test_refinement_on_exact_edges_recovers_the_true_pose(compiled: bool) -> None:
    obj, px, r, t = _markers(7, 1)
    rng = np.random.default_rng(2)
    r0 = Rotation.from_rotvec(rng.normal(0, 0.02, (7, 3))).as_matrix() @ r
    t0 = t + rng.normal(0, 0.01, (7, 3))
    weights = rng.uniform(10, 400, (7, 4))
    r_hat, t_hat = refine_on_edges(obj, px, weights, CAMERA, r0, t0, compiled=compiled)
    assert np.abs(t_hat - t).max() < 1e-9  # metres
    assert np.abs(r_hat - r).max() < 1e-9
    assert reprojection_rms(obj, px, CAMERA, r_hat, t_hat).max() < 1e-6  # pixels


def test_compiled_kernel_agrees_with_the_numpy_reference_on_noisy_corners() -> None:
    obj, px, r, t = _markers(9, 3)
    rng = np.random.default_rng(4)
    noisy = px + rng.normal(0, 0.5, px.shape)
    weights = rng.uniform(1, 400, (9, 4))
    ref = refine_on_edges(obj, noisy, weights, CAMERA, r, t, compiled=False)
    fast = refine_on_edges(obj, noisy, weights, CAMERA, r, t, compiled=True)
    assert np.abs(fast[0] - ref[0]).max() < 1e-10
    assert np.abs(fast[1] - ref[1]).max() < 1e-10


def test_reprojection_rms_matches_an_independent_projection() -> None:
    obj, px, r, t = _markers(3, 5)
    shifted = px + np.array([3.0, 4.0])  # every corner 5 px off
    assert np.allclose(reprojection_rms(obj, shifted, CAMERA, r, t), 5.0)
