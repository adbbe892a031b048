"""The compiled edge fits equal their numpy reference bit for bit: on rendered markers at
several distances and blurs, with and without an encoding curve, and at the image border and
on a marker with an edge painted out (where the fit must fail the same way)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel
from fanfive.pose.evaluation.markers import random_marker_poses, render_markers
from fanfive.pose.markers.corner_refinement import WEBCAM_GAMMA, refine_edges
from fanfive.pose.markers.detection import MarkerDetector
from fanfive.pose.markers.marker_set import MarkerSet

CAMERA = CameraModel.from_fov(1280, 720, math.radians(70))
MARKERS = MarkerSet.default()


def _frame(distance: float, blur_px: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A grey render of the six markers and their detected (unrefined) corners."""
    rng = np.random.default_rng(seed)
    rots, centres = random_marker_poses(rng, CAMERA, distance, 6)
    image = render_markers(CAMERA, MARKERS, np.arange(6), rots, centres, blur_px, 3.0, rng)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found = MarkerDetector(MARKERS, "none").detect(gray)
    assert len(found) >= 4
    return gray, found.corners


def _assert_same(gray: np.ndarray, corners: np.ndarray, gamma: float) -> None:
    fast = refine_edges(gray, corners, 6, gamma, compiled=True)
    ref = refine_edges(gray, corners, 6, gamma, compiled=False)
    for a, b in zip(fast, ref, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("gamma", [1.0, WEBCAM_GAMMA, 2.4])
@pytest.mark.parametrize("distance, blur_px, seed", [(1.2, 0.5, 1), (2.5, 1.5, 2), (3.2, 1.5, 3)])
def test_compiled_edge_fits_equal_the_numpy_reference(distance, blur_px, seed, gamma) -> None:
    gray, corners = _frame(distance, blur_px, seed)
    _assert_same(gray, corners, gamma)
    # Starts off by up to a pixel, as a detector's corners are: the same again.
    shaken = corners + np.random.default_rng(seed).uniform(-1, 1, corners.shape)
    _assert_same(gray, shaken, gamma)


@pytest.mark.parametrize("gamma", [1.0, WEBCAM_GAMMA])
def test_they_agree_where_a_fit_fails_and_at_the_border(gamma) -> None:
    gray, corners = _frame(2.0, 1.0, 4)
    painted = gray.copy()
    # One marker's first edge painted white: too few profiles with an edge, the fit fails.
    a, b = corners[0, 0], corners[0, 1]
    cv2.line(painted, tuple(map(int, a)), tuple(map(int, b)), 255, 21)
    marked = refine_edges(painted, corners, 6, gamma, compiled=False)
    assert np.isnan(marked[1][0]).all()  # the reference does fail there
    _assert_same(painted, corners, gamma)
    # Markers shifted half out of the frame: samples clipped to the border.
    edge = corners - corners[:, :1].min(axis=1)[:, None] + np.array([-10.0, 3.0])
    _assert_same(gray, edge, gamma)
