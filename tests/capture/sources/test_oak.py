"""OAK camera: the pure RGB + depth + intrinsics -> Frame conversion, the real depthai read path
through a host-only pipeline (no device), and depth-based 3D of a landmark on a synthetic
RGB-D frame."""

from __future__ import annotations

import datetime
import math
import os
import sys

import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError, SourceUnavailable, StreamError
from fanfive.capture.points import LEFT_HAND, RIGHT_HAND
from fanfive.capture.sources.base import open_source
from fanfive.capture.sources.oak import (
    camera_from_intrinsics,
    depth_mm_to_metres,
    frame_from_group,
    frame_from_oak,
    intrinsics_from_calibration,
    parse_size,
    sync_rgb_depth,
)
from fanfive.pose.model.six_points import model_six_points

from synthetic_landmarks import synthetic_landmarks

K = np.array([[452.3, 0.0, 318.9], [0.0, 451.8, 242.1], [0.0, 0.0, 1.0]])
DIST = np.array([-0.071, 0.052, 0.0004, -0.0003, -0.011])


def _depthai():
    for key, value in (
        ("DEPTHAI_TELEMETRY", "0"),
        ("DEPTHAI_LEVEL", "error"),
        ("DEPTHAI_PROTOCOL", "usb"),
    ):
        os.environ[key] = value
    return pytest.importorskip("depthai", reason="depthai (extra 'oak') is not installed")


def test_depth_in_mm_becomes_metres_with_holes_nan() -> None:
    d = np.array([[0, 1000], [2345, 65535]], dtype=np.uint16)
    m = depth_mm_to_metres(d)
    assert m.dtype == np.float32
    assert np.isnan(m[0, 0])
    np.testing.assert_allclose(m[~np.isnan(m)], [1.0, 2.345, 65.535], rtol=1e-6)
    with pytest.raises(StreamError):
        depth_mm_to_metres(d.astype(np.float32))


def test_frame_from_oak_keeps_image_time_and_camera() -> None:
    cam = camera_from_intrinsics(K, DIST, (640, 480))
    bgr = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 1500, np.uint16)
    f = frame_from_oak(bgr, depth, cam, 12.5, 7)
    assert f.t == 12.5 and f.index == 7 and f.camera is cam
    np.testing.assert_array_equal(f.image, bgr)
    assert f.depth is not None and float(f.depth[10, 10]) == pytest.approx(1.5)
    np.testing.assert_allclose(cam.matrix, K)
    np.testing.assert_allclose(cam.distortion, DIST)
    with pytest.raises(StreamError, match="aligned"):
        frame_from_oak(bgr, depth[:240], cam, 0.0, 0)


def test_size_option_is_checked() -> None:
    assert parse_size("1280x720") == (1280, 720)
    for bad in ("640", "axb", "0x480"):
        with pytest.raises(InputError, match="size"):
            parse_size(bad)


def test_a_camera_model_of_another_size_is_refused_naming_both_sizes() -> None:
    from fanfive.capture.sources.oak import OakSource

    camera = CameraModel.from_fov(640, 480, 1.2)
    with pytest.raises(InputError) as refused:
        OakSource(camera=camera, size="1280x720")
    assert str(refused.value) == (
        "source 'oak': size is 1280x720 but the camera model is 640x480 (image_width, image_height)"
    )


def test_intrinsics_scale_from_the_device_calibration() -> None:
    dai = _depthai()
    calib = dai.CalibrationHandler()
    socket = dai.CameraBoardSocket.CAM_A
    calib.setCameraIntrinsics(socket, K.tolist(), 640, 480)
    calib.setDistortionCoefficients(socket, DIST.tolist())
    matrix, dist = intrinsics_from_calibration(calib, (1280, 960))
    np.testing.assert_allclose(matrix, np.diag([2.0, 2.0, 1.0]) @ K, rtol=1e-5)
    np.testing.assert_allclose(dist[: DIST.size], DIST, rtol=1e-5)


def _img_frame(dai, data: np.ndarray, t: datetime.timedelta, seq: int):  # type: ignore[no-untyped-def]
    f = dai.ImgFrame()
    if data.ndim == 3:
        f.setCvFrame(data, dai.ImgFrame.Type.BGR888i)
    else:
        f.setFrame(data)
        f.setType(dai.ImgFrame.Type.RAW16)
        f.setWidth(data.shape[1])
        f.setHeight(data.shape[0])
    f.setTimestamp(t)
    f.setTimestampDevice(t)
    f.setSequenceNum(seq)
    return f


def test_host_only_pipeline_delivers_synced_rgb_depth_frames() -> None:
    dai = _depthai()

    class Feeder(dai.node.ThreadedHostNode):  # type: ignore[misc, name-defined]
        def __init__(self, messages: list) -> None:
            super().__init__()
            self.out = self.createOutput()
            self.messages = messages

        def run(self) -> None:
            for m in self.messages:
                if not self.isRunning():
                    break
                self.out.send(m)

    h, w, fps, n = 48, 64, 30.0, 4
    t0 = datetime.timedelta(seconds=100.0)
    rgb_msgs, depth_msgs = [], []
    for i in range(n):
        t = t0 + datetime.timedelta(seconds=i / fps)
        rgb_msgs.append(_img_frame(dai, np.full((h, w, 3), 20 * i + 5, np.uint8), t, i))
        depth = np.full((h, w), 1000 + 250 * i, np.uint16)
        depth[0, :] = 0  # a row with no measurement
        # Depth arrives 3 ms after its RGB frame, well inside half a frame period.
        depth_msgs.append(_img_frame(dai, depth, t + datetime.timedelta(milliseconds=3), i))
    cam = camera_from_intrinsics(
        np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]), [], (w, h)
    )
    frames = []
    with dai.Pipeline(createImplicitDevice=False) as pipeline:
        rgb = pipeline.create(Feeder, rgb_msgs)
        depth = pipeline.create(Feeder, depth_msgs)
        queue = sync_rgb_depth(pipeline, rgb.out, depth.out, fps)
        pipeline.start()
        for i in range(n):
            frame, seq = frame_from_group(queue.get(), cam, i)
            frames.append(frame)
            assert seq == i
        pipeline.stop()
    for i, f in enumerate(frames):
        assert f.t == pytest.approx(100.0 + i / fps, abs=1e-6)
        assert int(f.image[5, 5, 0]) == 20 * i + 5
        assert f.depth is not None
        assert float(f.depth[10, 10]) == pytest.approx(1.0 + 0.25 * i)
        assert np.all(np.isnan(f.depth[0]))
        assert f.camera.image_size == (w, h)


def test_depth_based_3d_of_a_landmark_matches_a_synthetic_rgbd_frame_within_1_cm() -> None:
    world_from_camera = camera_pose((0.1, 1.25, -0.2), yaw=0.08, pitch=0.12)
    cam = CameraModel(K, DIST, (640, 480), world_from_camera)
    lm, truth_cam = synthetic_landmarks(cam, np.array([0.2, 0.95, 2.4]))
    rng = np.random.default_rng(5)
    # The room: a wall 4.2 m away; in front of it a patch of hand at the wrist's true depth,
    # ending 3 px to the right of the wrist's pixel (an edge), with sensor noise and holes.
    depth_m = np.full((480, 640), 4.2)
    u, v = lm.image[15, :2]
    z_hand = truth_cam[15, 2]
    cols, rows = np.meshgrid(np.arange(640), np.arange(480))
    hand = (np.abs(rows - v) < 25) & (cols > u - 30) & (cols < u + 3)
    depth_m[hand] = z_hand
    depth_m += rng.normal(0.0, 0.002, depth_m.shape)
    depth_mm = np.rint(depth_m * 1000).astype(np.uint16)
    depth_mm[rng.random(depth_mm.shape) < 0.25] = 0  # a quarter of the pixels unmeasured
    bgr = np.zeros((480, 640, 3), np.uint8)
    frame = frame_from_oak(bgr, depth_mm, cam, 3.0, 0)
    # The PnP placement is made wrong on purpose (world landmarks scaled) so only depth can
    # put the hand right.
    wrong = type(lm)(lm.image, lm.visibility, lm.presence, lm.world * 1.3, 1.0, lm.roi, lm.aux)
    sample = model_six_points(wrong, frame.camera, frame.t, frame.depth)
    truth_world = cam.camera_to_world(truth_cam[15])
    err = float(np.linalg.norm(sample.positions[LEFT_HAND] - truth_world))
    assert err < 0.01, err
    without_depth = model_six_points(wrong, frame.camera, frame.t)
    assert np.linalg.norm(without_depth.positions[LEFT_HAND] - truth_world) > 0.05
    # The right wrist is in front of the wall only in the model's eyes: depth gives the wall.
    right = cam.world_to_camera(sample.positions[RIGHT_HAND])
    assert right[2] == pytest.approx(4.2, abs=0.01)
    assert math.isfinite(sample.confidence[LEFT_HAND]) and sample.confidence[LEFT_HAND] > 0


def test_oak_without_depthai_is_source_unavailable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "depthai", None)  # import depthai now raises ImportError
    with pytest.raises(SourceUnavailable, match="depthai is not installed"):
        open_source("oak")
    with pytest.raises(InputError, match="fps"):
        open_source("oak:fps=fast")
