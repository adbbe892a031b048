"""A webcam's JPEG images (MJPEG): recognising one and decoding it the one way fanfive does.

A webcam that sends MJPEG hands out each image as a JPEG file. fanfive keeps those bytes
(:attr:`fanfive.capture.frame.Frame.encoded`) so that a recording stores them unchanged, and
decodes them here both live and on replay, so the replayed pixels equal the live ones bit for
bit (the same libjpeg through OpenCV, the same flags).
"""

from __future__ import annotations

import cv2
import numpy as np

_START_OF_IMAGE = b"\xff\xd8\xff"


def is_jpeg(data: bytes | np.ndarray) -> bool:
    """True if ``data`` (bytes, or a flat uint8 buffer as OpenCV returns a raw frame) starts
    like a JPEG file."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8 or data.size < 3 or (data.ndim == 2 and data.shape[0] != 1):
            return False
        return bytes(data.reshape(-1)[:3]) == _START_OF_IMAGE
    return data[:3] == _START_OF_IMAGE


def decode_jpeg(data: bytes) -> np.ndarray | None:
    """The (H, W, 3) uint8 BGR image of a JPEG file, or None if it does not decode."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None or image.ndim != 3:
        return None
    return image
