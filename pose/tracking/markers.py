"""``fanfive track``: a frame source through the marker stage into a points file.

By default the measured points go through :class:`~fanfive.pose.filter.point_filter.PointFilter`
(preset ``markers``); ``raw=True`` writes the per-frame measurements as they are. The
annotated video shows the detected markers, their axes and the six labelled (raw) points.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import N_POINTS, POINT_NAMES, PointsWriter, SixPoints
from fanfive.capture.sources.base import open_source
from fanfive.pose.filter.point_filter import PointFilter
from fanfive.pose.markers.detection import MarkerTracker, draw_tracked
from fanfive.pose.markers.marker_set import MarkerSet

ANNOTATED_FPS = 30.0
"""Frame rate written into the annotated video's header when the source's is unknown."""


@dataclass(frozen=True)
class TrackSummary:
    """What a tracking run did: frames, each point's detection rate, median ms per frame."""

    frames: int
    seen: np.ndarray
    ms_per_frame: float

    def report(self) -> str:
        rates = ", ".join(
            f"{n} {100 * r:.0f} %" for n, r in zip(POINT_NAMES, self.seen, strict=True)
        )
        return f"{self.frames} frames, {self.ms_per_frame:.2f} ms/frame; seen: {rates}"


def run_tracking(
    source: str,
    out: str | Path,
    measure: Callable[[Frame], SixPoints],
    draw: Callable[[Frame], np.ndarray],
    camera: CameraModel | None = None,
    preset: str = "markers",
    raw: bool = False,
    annotated: str | Path | None = None,
    progress: bool = False,
) -> TrackSummary:
    """Every frame of ``source`` through ``measure`` into the points file ``out``.

    ``measure`` gives the frame's raw six points; unless ``raw``, they go through a
    :class:`PointFilter` with ``preset`` before writing. With ``annotated``, ``draw`` (called
    right after ``measure`` on the same frame) gives each frame of that video. ``progress``
    shows a progress bar (frames per second, and the total when the source knows it).
    """
    from tqdm import tqdm

    point_filter = None if raw else PointFilter(preset, camera=camera)
    if annotated is not None and Path(annotated).suffix.lower() not in (".mp4", ".avi", ".mkv"):
        raise InputError(f"--annotated: '{annotated}' must end in .mp4, .avi or .mkv")
    writer: cv2.VideoWriter | None = None
    seen = np.zeros(N_POINTS)
    times: list[float] = []
    try:
        with open_source(source, camera=camera) as src, PointsWriter(out) as points_out:
            frames = tqdm(src, desc="track", unit="frame", disable=not progress, leave=False)
            for frame in frames:
                t0 = time.perf_counter()
                sample = measure(frame)
                times.append(time.perf_counter() - t0)
                seen += sample.confidence > 0
                points_out.write(sample if point_filter is None else point_filter.update(sample))
                if annotated is None:
                    continue
                if writer is None:
                    fps = float(getattr(src, "fps", 0.0) or ANNOTATED_FPS)
                    fourcc = cv2.VideoWriter.fourcc(*"mp4v")
                    writer = cv2.VideoWriter(str(annotated), fourcc, fps, frame.camera.image_size)
                    if not writer.isOpened():
                        raise InputError(f"--annotated: cannot write video '{annotated}'")
                writer.write(draw(frame))
    finally:
        if writer is not None:
            writer.release()
    ms = float(np.median(times) * 1e3) if times else float("nan")
    return TrackSummary(len(times), seen / max(len(times), 1), ms)


def track_markers(
    source: str,
    out: str | Path,
    camera: str | Path | None = None,
    markers: str | Path | None = None,
    annotated: str | Path | None = None,
    raw: bool = False,
    refinement: str = "fanfive",
    preset: str = "markers",
    progress: bool = False,
) -> TrackSummary:
    """Track the markers of every frame of ``source`` and write ``out`` (points CSV)."""
    cam = CameraModel.load(camera) if camera is not None else None
    marker_set = MarkerSet.load(markers) if markers is not None else MarkerSet.default()
    tracker = MarkerTracker(marker_set, refinement)

    def draw(frame: Frame) -> np.ndarray:
        assert tracker.last is not None
        return draw_tracked(frame.image, tracker.last, frame.camera)

    return run_tracking(source, out, tracker, draw, cam, preset, raw, annotated, progress)
