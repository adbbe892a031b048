"""The stage's camera image: the frame downscaled, each tracked point drawn in its own colour
where the camera sees it (checked against the synthetic renderer's truth, projected by an
independent pinhole formula), an unseen point nowhere, and at most 10 images a second."""

from __future__ import annotations

import cv2
import numpy as np

from fanfive.capture.points import POINT_NAMES, SixPoints
from fanfive.capture.sources.base import open_source
from fanfive.control.web.camera_view import MAX_WIDTH_PX, POINT_COLOURS, CameraFeed

SOURCE = "synthetic:seconds=3,fps=30,size=640x360,script=session"


def _frames(n: int):
    source = open_source(SOURCE)
    frames = []
    for frame in source:
        frames.append((frame, source.truth_at(frame.t)))
        if len(frames) == n:
            break
    source.close()
    return frames


def _pinhole(camera, world: np.ndarray) -> np.ndarray:
    """Pixels of world points by the pinhole formula (no lens distortion in this source)."""
    m = camera.world_from_camera
    pc = (world - m[:3, 3]) @ m[:3, :3]
    return np.column_stack([camera.fx * pc[:, 0] / pc[:, 2] + camera.cx,
                            camera.fy * pc[:, 1] / pc[:, 2] + camera.cy])  # fmt: skip


def _near(rgb: np.ndarray, colour: tuple[int, int, int], within: float = 60.0) -> np.ndarray:
    return np.linalg.norm(rgb.astype(float) - np.array(colour), axis=-1) < within


def test_each_seen_point_is_drawn_in_its_colour_where_the_camera_sees_it_and_unseen_nowhere():
    frame, truth = _frames(1)[0]
    unseen = POINT_NAMES.index("left_foot")
    positions, confidence = truth.positions.copy(), truth.confidence.copy()
    positions[unseen], confidence[unseen] = np.nan, 0.0
    seen = SixPoints(truth.t, positions, truth.rotations, confidence)
    image = CameraFeed().image(frame, seen)
    assert image is not None and image.points == 5
    rgb = cv2.imdecode(np.frombuffer(image.jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    assert rgb.shape[1] == MAX_WIDTH_PX == image.size[0]
    assert rgb.shape[0] == image.size[1] == round(360 * MAX_WIDTH_PX / 640)
    at = _pinhole(frame.camera, truth.positions) * MAX_WIDTH_PX / 640
    for k, name in enumerate(POINT_NAMES):
        x, y = np.round(at[k]).astype(int)
        mine = _near(rgb, POINT_COLOURS[name])
        if k == unseen:
            assert mine.sum() < 3, name  # not drawn anywhere
            continue
        assert _near(rgb[y - 1 : y + 2, x - 1 : x + 2], POINT_COLOURS[name]).all(), name
        ys, xs = np.nonzero(mine)  # ... and nowhere else: a disc of radius 5 around it
        assert np.hypot(xs - x, ys - y).max() <= 7, name
    # away from the discs the image is the frame's, downscaled
    small = cv2.resize(frame.image, image.size, interpolation=cv2.INTER_AREA)[:, :, ::-1]
    far = np.ones(rgb.shape[:2], bool)
    yy, xx = np.mgrid[: rgb.shape[0], : rgb.shape[1]]
    for x, y in at:
        far &= np.hypot(xx - x, yy - y) > 9
    assert np.abs(rgb.astype(int) - small)[far].mean() < 3


def test_images_come_at_most_ten_a_second_by_the_frames_own_times():
    feed = CameraFeed()
    frames = _frames(60)  # 2 s at 30 fps
    made = [feed.image(f, p) for f, p in frames]
    times = [f.t for (f, _), m in zip(frames, made, strict=True) if m is not None]
    assert len(times) == 20  # 2 s at 10 a second
    assert np.diff(times).min() >= 0.1 - 1e-9
    feed.reset()
    assert feed.image(*frames[0]) is not None


def test_larger_frames_are_averaged_down_to_480_wide_as_an_area_resize_would():
    from fanfive.control.web.camera_view import downscale

    source = open_source("synthetic:seconds=1,size=1280x720,noise=4")
    image = next(iter(source)).image
    source.close()
    for w, h in ((1280, 720), (1000, 562)):
        frame = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        small = downscale(frame, 480, round(h * 480 / w))
        area = cv2.resize(frame, small.shape[1::-1], interpolation=cv2.INTER_AREA)
        assert small.shape == area.shape
        assert np.abs(small.astype(int) - area).mean() < 2
