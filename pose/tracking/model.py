"""``fanfive track --method model``: a frame source through BlazePose into a points file.

By default the points go through :class:`~fanfive.pose.filter.point_filter.PointFilter` (preset
``model``); ``raw=True`` writes the per-frame measurements. The loop, its outputs and the
annotation of the six points are :func:`~fanfive.pose.tracking.markers.run_tracking`'s; the
annotated video shows the skeleton of the 33 landmarks beneath them.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.frame import Frame
from fanfive.pose.model.blazepose import PoseLandmarks
from fanfive.pose.model.six_points import MIN_VISIBILITY, ModelPointsTracker

from .markers import TrackSummary, run_tracking

SKELETON: tuple[tuple[int, int], ...] = (
    (11, 12), (11, 13), (13, 15), (12, 14), (14, 16), (11, 23), (12, 24), (23, 24),
    (23, 25), (25, 27), (27, 29), (29, 31), (27, 31), (24, 26), (26, 28), (28, 30),
    (30, 32), (28, 32), (0, 7), (0, 8), (15, 17), (15, 19), (16, 18), (16, 20),
)  # fmt: skip
"""BlazePose landmark pairs drawn as bones (a subset of MediaPipe's POSE_CONNECTIONS)."""


def draw_landmarks(image: np.ndarray, lm: PoseLandmarks | None) -> np.ndarray:
    """A copy of ``image`` (BGR) with the skeleton of the visible landmarks drawn."""
    out = image.copy()
    if lm is None:
        return out
    scale = max(1, round(max(image.shape[:2]) / 640))
    xy = lm.image[:, :2]
    for a, b in SKELETON:
        if min(lm.visibility[a], lm.visibility[b]) >= MIN_VISIBILITY:
            pa, pb = np.rint(xy[a]).astype(int), np.rint(xy[b]).astype(int)
            cv2.line(out, tuple(pa), tuple(pb), (255, 200, 0), 2 * scale, cv2.LINE_AA)
    return out


def track_model(
    source: str,
    out: str | Path,
    camera: str | Path | None = None,
    annotated: str | Path | None = None,
    raw: bool = False,
    landmarks: str = "full",
    threads: int = 1,
    progress: bool | None = None,
) -> TrackSummary:
    """Track one person in every frame of ``source`` with BlazePose and write ``out``."""
    cam = CameraModel.load(camera) if camera is not None else None
    tracker = ModelPointsTracker(landmarks, threads)

    def draw(frame: Frame) -> np.ndarray:
        return draw_landmarks(frame.image, tracker.last)

    return run_tracking(source, out, tracker.measure, draw, cam, "model", raw, annotated, progress)
