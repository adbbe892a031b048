"""``fanfive track --method model``: a frame source through BlazePose into a points file.

By default the points go through :class:`~fanfive.pose.filter.point_filter.PointFilter` (preset
``model``); ``raw=True`` writes the per-frame measurements. The annotated video shows the
skeleton of the 33 landmarks and the six labelled points.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, POINT_NAMES, PointsWriter
from fanfive.capture.sources.base import open_source
from fanfive.pose.filter.point_filter import PointFilter
from fanfive.pose.model.blazepose import PoseLandmarks
from fanfive.pose.model.six_points import MIN_VISIBILITY, ModelPointsTracker, six_points_2d

from .markers import ANNOTATED_FPS, TrackSummary

SKELETON: tuple[tuple[int, int], ...] = (
    (11, 12), (11, 13), (13, 15), (12, 14), (14, 16), (11, 23), (12, 24), (23, 24),
    (23, 25), (25, 27), (27, 29), (29, 31), (27, 31), (24, 26), (26, 28), (28, 30),
    (30, 32), (28, 32), (0, 7), (0, 8), (15, 17), (15, 19), (16, 18), (16, 20),
)  # fmt: skip
"""BlazePose landmark pairs drawn as bones (a subset of MediaPipe's POSE_CONNECTIONS)."""


def draw_landmarks(image: np.ndarray, lm: PoseLandmarks | None) -> np.ndarray:
    """A copy of ``image`` (BGR) with the skeleton and the six named points drawn."""
    out = image.copy()
    if lm is None:
        return out
    scale = max(1, round(max(image.shape[:2]) / 640))
    xy = lm.image[:, :2]
    for a, b in SKELETON:
        if min(lm.visibility[a], lm.visibility[b]) >= MIN_VISIBILITY:
            pa, pb = np.rint(xy[a]).astype(int), np.rint(xy[b]).astype(int)
            cv2.line(out, tuple(pa), tuple(pb), (255, 200, 0), 2 * scale, cv2.LINE_AA)
    six, conf = six_points_2d(lm)
    for name, p, c in zip(POINT_NAMES, six, conf, strict=True):
        if c <= 0:
            continue
        q = tuple(np.rint(p).astype(int))
        cv2.circle(out, q, 6 * scale, (0, 0, 255), -1, cv2.LINE_AA)
        cv2.putText(
            out, name, (q[0] + 8 * scale, q[1]), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale,
            (0, 255, 255), scale, cv2.LINE_AA,
        )  # fmt: skip
    return out


def track_model(
    source: str,
    out: str | Path,
    camera: str | Path | None = None,
    annotated: str | Path | None = None,
    raw: bool = False,
    landmarks: str = "full",
    threads: int = 1,
) -> TrackSummary:
    """Track one person in every frame of ``source`` with BlazePose and write ``out``."""
    cam = CameraModel.load(camera) if camera is not None else None
    tracker = ModelPointsTracker(landmarks, threads)
    point_filter = None if raw else PointFilter("model", camera=cam)
    if annotated is not None and Path(annotated).suffix.lower() not in (".mp4", ".avi", ".mkv"):
        raise InputError(f"--annotated: '{annotated}' must end in .mp4, .avi or .mkv")
    writer: cv2.VideoWriter | None = None
    seen = np.zeros(N_POINTS)
    times: list[float] = []
    frames = 0
    try:
        with open_source(source, camera=cam) as src, PointsWriter(out) as points_out:
            for frame in src:
                t0 = time.perf_counter()
                sample = tracker.measure(frame)
                times.append(time.perf_counter() - t0)
                seen += sample.confidence > 0
                frames += 1
                points_out.write(sample if point_filter is None else point_filter.update(sample))
                if annotated is None:
                    continue
                if writer is None:
                    fps = float(getattr(src, "fps", 0.0) or ANNOTATED_FPS)
                    size = frame.camera.image_size
                    writer = cv2.VideoWriter(
                        str(annotated), cv2.VideoWriter.fourcc(*"mp4v"), fps, size
                    )
                    if not writer.isOpened():
                        raise InputError(f"--annotated: cannot write video '{annotated}'")
                writer.write(draw_landmarks(frame.image, tracker.last))
    finally:
        if writer is not None:
            writer.release()
    ms = float(np.median(times) * 1e3) if times else float("nan")
    return TrackSummary(frames, seen / max(frames, 1), ms)
