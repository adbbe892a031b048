"""The camera image on the stage view: the frame the show processed, downscaled, with the six
tracked points drawn where the pose step measured them, as a JPEG for the operator's tab.

Steps, on the bridge's sender thread (never the show's processing thread; OpenCV's resize,
drawing and encoding release the interpreter):

1. project the frame's measured points (world frame, metres) into its image with the frame's
   own calibrated camera model; a point not seen (NaN, confidence 0) or behind the camera is
   not drawn;
2. downscale the image to at most :data:`MAX_WIDTH_PX` wide (:func:`downscale`);
3. draw each point as a disc of its own colour (:data:`POINT_COLOURS`) in a dark ring;
4. encode it as a JPEG.

:class:`CameraFeed` holds the one piece of state, when it last made an image, so images go at
most :data:`RATE_HZ` whatever the show's frame rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fanfive.capture.frame import Frame
from fanfive.capture.points import POINT_NAMES, SixPoints

MAX_WIDTH_PX = 480
"""The stage's image is at most this wide (the operator's panel shows it about 300 px wide)."""
RATE_HZ = 10.0
"""Images a second at most: 10 a second cost the sender thread about 2 % of a core
(``CameraFeed.image``: 1.5 ms a 640x360 frame, 2.1 ms a 1280x720 one, load average 6.4)."""
JPEG_QUALITY = 80
POINT_COLOURS: dict[str, tuple[int, int, int]] = {
    "head": (255, 230, 0),
    "left_hand": (0, 220, 0),
    "right_hand": (255, 30, 30),
    "waist": (255, 0, 255),
    "left_foot": (0, 230, 255),
    "right_foot": (255, 140, 0),
}
"""Each point's disc colour, sRGB 0-255, by :data:`~fanfive.capture.points.POINT_NAMES`:
saturated hues no performer, skin or room of the synthetic renderer has."""
POINT_RADIUS_PX = 5
RING_PX = 1


@dataclass(frozen=True)
class CameraImage:
    """One stage image: the JPEG file, its size (width, height) in pixels, the frame's time
    (seconds) and how many of the six points are drawn on it."""

    jpeg: bytes
    size: tuple[int, int]
    t: float
    points: int


def image_points(frame: Frame, points: SixPoints, width: int) -> np.ndarray:
    """(6, 2) where ``points`` lie in ``frame``'s image scaled to ``width`` pixels wide, pixels;
    NaN rows for points not seen or behind the camera."""
    seen = points.confidence > 0
    px = np.full((len(seen), 2), np.nan)
    if np.any(seen):
        px[seen] = frame.camera.project(points.positions[seen])
    return px * (width / frame.camera.image_size[0])


def draw_points(image: np.ndarray, px: np.ndarray) -> int:
    """Draw the points ``px`` (6, 2), pixels, onto the BGR ``image`` in place; the number drawn
    (NaN rows and points outside the image are not)."""
    h, w = image.shape[:2]
    drawn = 0
    for name, (x, y) in zip(POINT_NAMES, px.tolist(), strict=True):  # six points, not per client
        if not (0.0 <= x < w and 0.0 <= y < h):  # False for NaN too
            continue
        centre = (round(x), round(y))
        r, g, b = POINT_COLOURS[name]
        cv2.circle(image, centre, POINT_RADIUS_PX + RING_PX, (20, 20, 20), -1, cv2.LINE_AA)
        cv2.circle(image, centre, POINT_RADIUS_PX, (b, g, r), -1, cv2.LINE_AA)
        drawn += 1
    return drawn


def downscale(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``image`` downscaled to ``width`` x ``height``: averaging whole blocks of pixels (OpenCV's
    fast integer-factor area path), then linearly by what is left, under 2x. At 1280x720 to
    480x270, 1.8 ms against 8.2 ms for one area resize (load 7), the mean difference 0.2 grey
    levels on a synthetic frame."""
    h, w = image.shape[:2]
    k = w // width
    if k >= 2:
        image = cv2.resize(image, (w // k, h // k), interpolation=cv2.INTER_AREA)
    if image.shape[:2] == (height, width):
        return image
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)


class CameraFeed:
    """Makes the stage's :class:`CameraImage` of a processed frame at most ``rate_hz`` times a
    second (see the module docstring).

    Args:
        rate_hz: images a second at most, by the frames' own times.
        max_width: the image's width at most, pixels (a smaller frame keeps its size).
    """

    def __init__(self, rate_hz: float = RATE_HZ, max_width: int = MAX_WIDTH_PX) -> None:
        self.period_s, self.max_width = 1.0 / rate_hz, max_width
        self.reset()

    def reset(self) -> None:
        self.last_t = -np.inf

    def due(self, t: float) -> bool:
        """Whether a frame at ``t`` seconds gets an image (a frame earlier than the last one's,
        a source that started again, does)."""
        # 1 us of slack: three steps of 1/30 s sum to just under 0.1 s
        return not 0.0 <= t - self.last_t < self.period_s - 1e-6

    def image(self, frame: Frame, points: SixPoints) -> CameraImage | None:
        """The stage image of ``frame`` with its measured ``points`` drawn, or None when the
        last one was made less than a period ago or the image does not encode."""
        if not self.due(frame.t):
            return None
        self.last_t = frame.t
        h, w = frame.image.shape[:2]
        width = min(w, self.max_width)
        height = max(1, round(h * width / w))
        small = downscale(frame.image, width, height) if width < w else frame.image.copy()
        drawn = draw_points(small, image_points(frame, points, width))
        ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return None
        return CameraImage(jpeg.tobytes(), (width, height), frame.t, drawn)
