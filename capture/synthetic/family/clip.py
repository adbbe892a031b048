"""A clip of the family rendered, through the camera and the codec: what the stage is fed.

:func:`render_clip` is a pure function of the :class:`~.scene.ClipSpec`. Truth is every
marker's pose at each frame's time (the middle row's mid-exposure), OpenCV camera frame.
``in_view`` marks markers whose whole sheet lies inside the image, the ones a detector should
find (a fingertip may still cover part of one).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel

from .camera_response import background_reflectance, to_pixels, vignette
from .codec import round_trip
from .footprint import camera_matrix, cells_of, outline
from .paper import cell_table
from .raycast import RayCaster
from .scene import ClipSpec, sample_clip
from .warp import WarpRenderer


@dataclass(frozen=True)
class Clip:
    """Decoded frames and their truth.

    Attributes:
        spec: what was rendered.
        camera: the pinhole camera (no distortion; ``world_from_camera`` the identity's
            y flip: world = OpenCV camera frame with y up).
        images: (F,) list of (H, W, 3) uint8 BGR, as decoded.
        times: (F,) seconds.
        ids: (K,) marker ids.
        rotations: (F, K, 3, 3) true marker axes to camera axes.
        centres: (F, K, 3) true black-square centres, metres, OpenCV camera frame.
        in_view: (F, K) bool.
    """

    spec: ClipSpec
    camera: CameraModel
    images: list[np.ndarray]
    times: np.ndarray
    ids: np.ndarray
    rotations: np.ndarray
    centres: np.ndarray
    in_view: np.ndarray


def clip_camera(spec: ClipSpec) -> CameraModel:
    """The clip's camera: its intrinsics; OpenCV camera frame = world with y up."""
    world_from_camera = np.diag([1.0, -1.0, 1.0, 1.0])
    return CameraModel(
        camera_matrix(spec), np.zeros(5), (spec.width, spec.height), world_from_camera
    )


def render_clip(spec: ClipSpec) -> Clip:
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    tables = [cell_table(dictionary, tr.marker_id) for tr in spec.tracks]
    background = background_reflectance(spec)
    renderer = (RayCaster if spec.renderer == "raycast" else WarpRenderer)(spec, tables, background)
    fall_off = vignette(spec)
    noise = np.random.default_rng([spec.seed, spec.index, 11])
    frames = [to_pixels(spec, renderer.render(float(t)), fall_off, noise) for t in spec.times]
    images = round_trip(spec, frames)
    poses = [tr.poses(spec.times) for tr in spec.tracks]
    rotations = np.stack([p[0] for p in poses], axis=1)
    centres = np.stack([p[1] for p in poses], axis=1)
    k = camera_matrix(spec)
    cells = cells_of(dictionary)
    in_view = np.zeros((spec.frames, len(spec.tracks)), bool)
    for m in range(len(spec.tracks)):
        local = outline(spec, m, cells)
        cam = np.einsum("fij,kj->fki", rotations[:, m], local) + centres[:, m, None]
        px = (cam @ k.T)[..., :2] / np.maximum(cam[..., 2:3], 1e-9)
        in_view[:, m] = (
            np.all(cam[..., 2] > 0.05, axis=1)
            & np.all((px[..., 0] >= 0) & (px[..., 0] <= spec.width - 1), axis=1)
            & np.all((px[..., 1] >= 0) & (px[..., 1] <= spec.height - 1), axis=1)
        )
    ids = np.array([tr.marker_id for tr in spec.tracks])
    return Clip(spec, clip_camera(spec), images, spec.times, ids, rotations, centres, in_view)


def family_clip(seed: int, index: int) -> Clip:
    """Clip ``index`` of the family ``seed``, rendered."""
    return render_clip(sample_clip(seed, index))
