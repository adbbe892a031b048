"""One captured image with its time, index, optional depth and camera model."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera_model import CameraModel
from .errors import InputError


@dataclass(frozen=True)
class Frame:
    """A captured frame.

    Attributes:
        image: (H, W, 3) uint8, BGR (OpenCV's order).
        t: capture time in seconds, from the media's own timestamps or a monotonic clock.
        index: position of the frame in its source's own sequence (a video's frame number, a
            webcam's grab count), so frames dropped before delivery leave gaps in it.
        camera: the camera that took it; ``camera.image_size`` equals (W, H).
        depth: optional (H, W) float32 depth along the camera's z axis in metres, aligned to
            ``image``; NaN where unknown.
        encoded: the image as the camera sent it, a JPEG file (a webcam's MJPEG), when the
            source keeps it; ``image`` is then its decoding by
            :func:`fanfive.capture.jpeg.decode_jpeg`. A recording stores these bytes unchanged.
    """

    image: np.ndarray
    t: float
    index: int
    camera: CameraModel
    depth: np.ndarray | None = None
    encoded: bytes | None = None

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3:
            raise InputError("Frame.image must be an (H, W, 3) uint8 array")
        if img.shape[2] != 3:
            raise InputError(f"Frame.image must have 3 channels, got {img.shape[2]}")
        h, w = img.shape[:2]
        if (w, h) != self.camera.image_size:
            raise InputError(
                f"Frame.image is {w}x{h} but the camera model is "
                f"{self.camera.image_size[0]}x{self.camera.image_size[1]}"
            )
        if not math.isfinite(self.t):
            raise InputError(f"Frame.t must be finite, got {self.t}")
        if self.depth is not None:
            d = np.asarray(self.depth)
            if d.shape != (h, w) or d.dtype != np.float32:
                raise InputError(f"Frame.depth must be ({h}, {w}) float32, got {d.shape} {d.dtype}")
        if self.encoded is not None and not isinstance(self.encoded, bytes):
            raise InputError("Frame.encoded must be bytes (a JPEG file) or None")
