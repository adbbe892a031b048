"""The annotated video draws every frame: its time and number, the six written points (a dot
where measured, a ring where bridged, nothing where unknown), a stick figure and a legend, also
while the performer's back is turned and no marker is seen."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.frame import Frame
from fanfive.capture.points import (
    HEAD,
    LEFT_FOOT,
    LEFT_HAND,
    N_POINTS,
    RIGHT_FOOT,
    WAIST,
    SixPoints,
    read_points_csv,
)
from fanfive.capture.sources.base import open_source
from fanfive.pose.markers.detection import MarkerTracker
from fanfive.pose.tracking.markers import POINT_COLOURS, annotate, track_markers

CAMERA = CameraModel.from_fov(640, 360, math.radians(70))
STANDING = np.array(
    [[0.0, 1.6, 2.5], [-0.3, 1.0, 2.5], [0.3, 1.0, 2.5], [0.0, 1.0, 2.5], [-0.1, 0.1, 2.5],
     [0.1, 0.1, 2.5]]
)  # fmt: skip


def _points(t: float, positions: np.ndarray, seen: np.ndarray) -> SixPoints:
    conf = np.where(seen, 0.9, 0.0)
    return SixPoints(t, positions, np.tile([0.0, 0.0, 0.0, 1.0], (N_POINTS, 1)), conf)


def _frame(t: float = 1.0, index: int = 30) -> Frame:
    return Frame(np.full((360, 640, 3), 90, np.uint8), t, index, CAMERA)


def _pixel(point: int) -> tuple[int, int]:
    x, y = CAMERA.project(STANDING[point])
    return round(float(x)), round(float(y))


def test_measured_is_a_dot_bridged_a_ring_and_unknown_nothing():
    written = STANDING.copy()
    written[[WAIST, RIGHT_FOOT]] = np.nan  # lost: nothing drawn, nor the figure's lines to them
    measured = np.zeros(N_POINTS, bool)
    measured[HEAD] = True  # head measured this frame; the others bridged by the filter
    frame = _frame()
    seen, shown = _points(1.0, STANDING, measured), _points(1.0, written, measured)
    image = annotate(frame.image.copy(), frame, seen, shown)
    hx, hy = _pixel(HEAD)
    assert tuple(image[hy, hx]) == POINT_COLOURS[HEAD]  # a filled dot
    lx, ly = _pixel(LEFT_HAND)
    assert tuple(image[ly, lx]) == (90, 90, 90)  # a ring: hollow
    ring = image[ly - 8 : ly + 9, lx - 8 : lx + 9].reshape(-1, 3).astype(int)
    assert np.abs(ring - POINT_COLOURS[LEFT_HAND]).max(axis=1).min() < 40  # in its colour
    for lost in (WAIST, RIGHT_FOOT):
        x, y = _pixel(lost)
        assert (image[y - 6 : y + 7, x - 6 : x + 7] == 90).all()


def test_the_stick_figure_joins_the_known_points():
    frame = _frame()
    everything = _points(1.0, STANDING, np.ones(N_POINTS, bool))
    image = annotate(frame.image.copy(), frame, everything, everything)
    for a, b in ((HEAD, WAIST), (WAIST, LEFT_FOOT), (WAIST, RIGHT_FOOT)):
        x, y = (np.add(_pixel(a), _pixel(b)) / 2).round().astype(int)
        assert image[y, x].min() > 150, (a, b)  # a light line half-way


def test_the_time_label_and_legend_do_not_overlap_and_the_time_changes():
    frame_a, frame_b = _frame(1.0, 30), _frame(1.0333, 31)
    nothing = _points(1.0, np.full((N_POINTS, 3), np.nan), np.zeros(N_POINTS, bool))
    a = annotate(frame_a.image.copy(), frame_a, nothing, nothing)
    b = annotate(frame_b.image.copy(), frame_b, nothing, nothing)
    drawn = np.any(a != 90, axis=2)
    columns = np.flatnonzero(drawn.any(axis=0))
    rows = np.flatnonzero(drawn.any(axis=1))
    assert rows.max() < 360 // 2  # both at the top
    gaps = np.flatnonzero(np.diff(columns) > 1)
    assert gaps.size >= 1  # two boxes apart: the time on the left, the legend on the right
    assert columns[0] < 640 // 4 and columns[-1] > 3 * 640 // 4
    left_box = slice(0, columns[gaps[0]] + 1)
    assert np.any(a[:, left_box] != b[:, left_box])  # the time label shows the new time
    right_box = slice(columns[gaps[-1] + 1], 640)
    assert np.array_equal(a[:, right_box], b[:, right_box])


@pytest.mark.slow
def test_frames_with_no_marker_seen_are_still_drawn(tmp_path):
    spec = "synthetic:script=turn,seconds=2.6,fps=5,size=480x270"
    out, video = tmp_path / "p.csv", tmp_path / "a.mp4"
    track_markers(spec, out, annotated=video)
    written = read_points_csv(out)
    tracker = MarkerTracker()
    with open_source(spec) as src:
        raw = [
            (f.image, len(tracker.measure(f.image, f.camera, f.t).poses.detections)) for f in src
        ]
    capture = cv2.VideoCapture(str(video))
    drawn = [capture.read()[1] for _ in raw]
    capture.release()
    unseen = [k for k, (_, markers) in enumerate(raw) if markers == 0]
    assert len(unseen) >= 2, "the performer's back is turned in some frames"
    time_box = (slice(0, 20), slice(0, 100))
    for k in unseen:
        difference = np.abs(drawn[k].astype(int) - raw[k][0].astype(int))
        assert difference[time_box].max() > 100, k  # the time label, white on black
        assert np.abs(drawn[k][time_box].astype(int) - drawn[k - 1][time_box]).max() > 100, k
    bridged = [k for k in unseen if np.isfinite(written.positions[k]).all(axis=1).any()]
    assert bridged, "the filter bridges the first frames without markers"
    for k in bridged:
        known = np.flatnonzero(np.isfinite(written.positions[k]).all(axis=1))
        px = src.camera.project(written.positions[k, known])
        for x, y in np.rint(px).astype(int):
            patch = (slice(y - 6, y + 7), slice(x - 6, x + 7))
            assert np.abs(drawn[k][patch].astype(int) - raw[k][0][patch]).max() > 80, (k, x, y)
