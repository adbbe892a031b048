"""``fanfive track --method model``: a frame source through BlazePose into a points file.

By default the points go through :class:`~fanfive.pose.filter.point_filter.PointFilter` (preset
``model``); ``raw=True`` writes the per-frame measurements. The loop, its outputs and the
annotation of the six points are :func:`~fanfive.pose.tracking.markers.run_tracking`'s; the
annotated video shows the skeleton of the 33 landmarks beneath them. Beside the points file, the
joint hints of every frame (shoulders, elbows, hips, knees; filtered by
:class:`~fanfive.pose.filter.hints_filter.HintsFilter` unless ``raw``) go into a joints file,
``points.joints.csv`` for ``points.csv`` unless named (:mod:`~fanfive.pose.model.joint_hints`);
it is written through a partial file as the points are, and keeps the same frames when the
video is damaged.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.output_file import writable_output, written_whole
from fanfive.capture.points import SixPoints
from fanfive.capture.sources.video import DamagedVideo
from fanfive.pose.filter.hints_filter import HintsFilter
from fanfive.pose.model.blazepose import PoseLandmarks
from fanfive.pose.model.joint_hints import JointHints, JointHintsWriter, joint_hints_path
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
    threads: int | None = None,
    progress: bool | None = None,
    joints_out: str | Path | None = None,
) -> TrackSummary:
    """Track one person in every frame of ``source`` with BlazePose and write ``out`` and the
    joint hints file ``joints_out`` (default :func:`joint_hints_path` of ``out``)."""
    joints = Path(joints_out) if joints_out is not None else joint_hints_path(out)
    if joints.resolve() == Path(out).resolve():
        raise InputError(f"--joints-out {joints}: is the points file (--out); give another name")
    writable_output(out, "--out")
    cam = CameraModel.load(camera) if camera is not None else None
    tracker = ModelPointsTracker(landmarks, threads)
    hints_filter = None if raw else HintsFilter()

    def draw(frame: Frame) -> np.ndarray:
        return draw_landmarks(frame.image, tracker.last)

    damage: DamagedVideo | None = None
    with written_whole(joints, "--joints-out") as partial, JointHintsWriter(partial) as hints:

        def measure(frame: Frame) -> SixPoints:
            points = tracker.measure(frame)
            seen = tracker.hints
            if hints_filter is not None:
                positions, confidence = hints_filter.update(seen.t, seen.positions, seen.confidence)
                seen = JointHints(seen.t, positions, confidence)
            hints.write(seen)
            return points

        try:
            summary = run_tracking(
                source, out, measure, draw, cam, "model", raw, annotated, progress
            )
        except DamagedVideo as exc:
            damage = exc  # the frames that decoded are kept in both files
    if damage is not None:
        raise damage
    return summary
