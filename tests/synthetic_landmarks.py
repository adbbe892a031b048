"""Made-up BlazePose landmarks with known 3D truth, for the six-point placement tests."""

from __future__ import annotations

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.pose.model.blazepose import N_LANDMARKS, PoseLandmarks, Roi


def synthetic_landmarks(
    camera: CameraModel, hips_world: np.ndarray, seed: int = 3
) -> tuple[PoseLandmarks, np.ndarray]:
    """Landmarks of a rigid made-up body of 33 points with its hip centre at ``hips_world``
    (world frame, metres) seen by ``camera``, all visible; and the true (33, 3) points in the
    OpenCV camera frame."""
    rng = np.random.default_rng(seed)
    body = rng.uniform([-0.3, -0.9, -0.15], [0.3, 0.8, 0.15], (N_LANDMARKS, 3))
    body[23], body[24] = [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]
    body -= (body[23] + body[24]) / 2  # world landmarks: origin between the hips
    truth_cam = body + camera.world_to_camera(hips_world)
    px = camera.project(camera.camera_to_world(truth_cam))
    lm = PoseLandmarks(
        image=np.concatenate([px, np.zeros((N_LANDMARKS, 1))], axis=1),
        visibility=np.ones(N_LANDMARKS),
        presence=np.ones(N_LANDMARKS),
        world=body,
        score=1.0,
        roi=Roi(px.mean(axis=0), 400.0, 0.0),
        aux=np.zeros((2, 2)),
    )
    return lm, truth_cam


def off_shape_landmarks(cam: CameraModel, seed: int) -> PoseLandmarks:
    """Synthetic landmarks whose 2D positions are moved 3–8 px off the rigid shape's
    projection (as a real person never matches the world landmarks' shape), so the PnP fit
    cannot put every landmark on its own ray."""
    lm, _ = synthetic_landmarks(cam, np.array([0.3, 0.9, 2.4]), seed=seed)
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, N_LANDMARKS)
    shift = rng.uniform(3.0, 8.0, N_LANDMARKS)[:, None] * np.stack(
        [np.cos(angle), np.sin(angle), 0.0 * angle], axis=1
    )
    return PoseLandmarks(
        lm.image + shift, lm.visibility, lm.presence, lm.world, 1.0, lm.roi, lm.aux
    )
