"""A Luxonis OAK camera (depthai v3, extra ``oak``): RGB plus stereo depth aligned to the RGB.

Source name ``oak`` or ``oak:size=WxH,fps=F,device=ID`` (``device``: a device id or IP
address; default the first device found). The intrinsics come from the device's own
calibration, scaled and cropped as the RGB output is; timestamps are the device's,
synchronised to the host's monotonic clock by depthai; RGB and depth are paired by depthai's
``Sync`` node (running on the host) within half a frame period.

The depthai part is small: :func:`build_oak_pipeline` (device nodes), :func:`sync_rgb_depth`
(the read path, also used with host-only nodes in the tests), :func:`intrinsics_from_calibration`
and :func:`frame_from_group`. Turning an RGB image, a depth image in millimetres and the
intrinsics into a :class:`Frame` is :func:`frame_from_oak`, plain numpy.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError, SourceUnavailable, StreamError
from fanfive.capture.frame import Frame

from .base import FrameSource, size_mismatch

DEFAULT_SIZE = (640, 480)
DEFAULT_FPS = 30.0
RGB_STREAM, DEPTH_STREAM = "rgb", "depth"
_QUIET_DEPTHAI = {"DEPTHAI_TELEMETRY": "0", "DEPTHAI_LEVEL": "error"}


def depth_mm_to_metres(depth_mm: np.ndarray) -> np.ndarray:
    """(H, W) uint16 depth in millimetres (0 = no measurement, as depthai writes it) to
    float32 metres with NaN where unknown."""
    d = np.asarray(depth_mm)
    if d.ndim != 2 or d.dtype != np.uint16:
        raise StreamError(
            f"OAK depth must be an (H, W) uint16 image in mm, got {d.shape} {d.dtype}"
        )
    metres = d.astype(np.float32) * np.float32(1e-3)
    metres[d == 0] = np.nan
    return metres


def camera_from_intrinsics(
    matrix: np.ndarray,
    distortion: np.ndarray,
    size: tuple[int, int],
    world_from_camera: np.ndarray | None = None,
) -> CameraModel:
    """The camera model of an OAK RGB output: device intrinsics (3×3, pixels) and OpenCV
    distortion coefficients, at ``world_from_camera`` (default: the level default pose)."""
    return CameraModel(
        np.asarray(matrix, dtype=float),
        np.asarray(distortion, dtype=float),
        size,
        camera_pose() if world_from_camera is None else world_from_camera,
    )


def frame_from_oak(
    bgr: np.ndarray, depth_mm: np.ndarray, camera: CameraModel, t: float, index: int
) -> Frame:
    """A :class:`Frame` from an RGB image (H, W, 3 uint8, BGR), depth aligned to it (H, W
    uint16, mm) and the RGB camera's model; ``t`` in seconds."""
    depth = depth_mm_to_metres(depth_mm)
    if depth.shape != bgr.shape[:2]:
        raise StreamError(
            f"OAK depth is {depth.shape[1]}x{depth.shape[0]} but RGB is "
            f"{bgr.shape[1]}x{bgr.shape[0]}: depth must be aligned to the RGB output"
        )
    return Frame(np.ascontiguousarray(bgr), float(t), int(index), camera, depth)


def parse_size(text: str | tuple[int, int]) -> tuple[int, int]:
    """``"640x480"`` (or a tuple) to (width, height); an InputError names the option."""
    if isinstance(text, tuple):
        return int(text[0]), int(text[1])
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h)) if sep else None
    except ValueError:
        size = None
    if size is None or min(size) <= 0:
        raise InputError(f"source 'oak': size '{text}' must be WIDTHxHEIGHT, e.g. 640x480")
    return size


def import_depthai() -> Any:
    """depthai, imported with telemetry off and errors-only logging unless the user chose
    otherwise; a SourceUnavailable if the ``oak`` extra is not installed."""
    for key, value in _QUIET_DEPTHAI.items():
        os.environ.setdefault(key, value)
    try:
        import depthai
    except ImportError as exc:
        raise SourceUnavailable(
            f"source 'oak': depthai is not installed (pip install 'fanfive[oak]'): {exc}"
        ) from None
    return depthai


def intrinsics_from_calibration(
    calibration: Any, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(3×3 matrix, distortion) of the RGB camera (socket CAM_A) for an output of ``size``,
    from a ``dai.CalibrationHandler``; the matrix is scaled and cropped as depthai's default
    (crop) resize mode does."""
    dai = import_depthai()
    socket = dai.CameraBoardSocket.CAM_A
    matrix = np.array(calibration.getCameraIntrinsics(socket, size[0], size[1]), dtype=float)
    distortion = np.array(calibration.getDistortionCoefficients(socket), dtype=float)
    return matrix, distortion


def sync_rgb_depth(pipeline: Any, rgb: Any, depth: Any, fps: float) -> Any:
    """A host-side ``Sync`` of the ``rgb`` and ``depth`` outputs (pairs within half a frame
    period) and the output queue of its message groups."""
    dai = import_depthai()
    sync = pipeline.create(dai.node.Sync)
    sync.setRunOnHost(True)
    sync.setSyncThreshold(datetime.timedelta(seconds=0.5 / fps))
    rgb.link(sync.inputs[RGB_STREAM])
    depth.link(sync.inputs[DEPTH_STREAM])
    return sync.out.createOutputQueue(maxSize=4, blocking=False)


def frame_from_group(group: Any, camera: CameraModel, index: int) -> tuple[Frame, int]:
    """A Frame from a ``dai.MessageGroup`` of :func:`sync_rgb_depth` (time: the RGB frame's
    host-synchronised timestamp) and the RGB frame's sequence number."""
    rgb, depth = group[RGB_STREAM], group[DEPTH_STREAM]
    t = rgb.getTimestamp().total_seconds()
    frame = frame_from_oak(rgb.getCvFrame(), depth.getFrame(), camera, t, index)
    return frame, int(rgb.getSequenceNum())


def build_oak_pipeline(pipeline: Any, size: tuple[int, int], fps: float) -> Any:
    """RGB (CAM_A, BGR, ``size``) and stereo depth aligned to it at ``size``, into
    :func:`sync_rgb_depth`; returns its queue."""
    dai = import_depthai()
    rgb = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_A)
    rgb_out = rgb.requestOutput(size, dai.ImgFrame.Type.BGR888i, fps=fps)
    stereo = pipeline.create(dai.node.StereoDepth).build(autoCreateCameras=True, fps=fps)
    stereo.setLeftRightCheck(True)
    stereo.setDepthAlign(dai.CameraBoardSocket.CAM_A)
    stereo.setOutputSize(*size)
    return sync_rgb_depth(pipeline, rgb_out, stereo.depth, fps)


class OakSource(FrameSource):
    """Frames with depth from an OAK camera.

    Args:
        camera: overrides the device's camera model (e.g. a ``camera.yaml`` with the camera's
            place in the room); its image size must equal ``size``.
        size: RGB and depth size, ``"WxH"`` (default 640x480).
        fps: frame rate (default 30).
        device: device id or IP address (default: the first device found).
    """

    def __init__(
        self,
        camera: CameraModel | None = None,
        size: str | tuple[int, int] = DEFAULT_SIZE,
        fps: str | float = DEFAULT_FPS,
        device: str | None = None,
    ) -> None:
        self.name = "oak"
        self.size = parse_size(size)
        try:
            self.fps = float(fps)
        except ValueError:
            raise InputError(f"source 'oak': fps '{fps}' is not a number") from None
        if not self.fps > 0:
            raise InputError(f"source 'oak': fps must be > 0, got {fps}")
        if camera is not None and (clash := size_mismatch(camera, *self.size)) is not None:
            raise InputError(f"source 'oak': size is {clash}")
        dai = import_depthai()
        try:
            dev = dai.Device(device) if device else dai.Device()
        except RuntimeError as exc:
            raise SourceUnavailable(f"source 'oak': no OAK device ({exc})") from None
        try:
            self._pipeline = dai.Pipeline(dev)
            self._queue = build_oak_pipeline(self._pipeline, self.size, self.fps)
            if camera is None:
                matrix, distortion = intrinsics_from_calibration(dev.readCalibration(), self.size)
                camera = camera_from_intrinsics(matrix, distortion, self.size)
            self._pipeline.start()
        except RuntimeError as exc:
            dev.close()
            raise SourceUnavailable(
                f"source 'oak': the device cannot run RGB + stereo depth at "
                f"{self.size[0]}x{self.size[1]}, {self.fps:g} fps ({exc})"
            ) from None
        self.camera = camera
        self._closed = False

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        last_seq: int | None = None
        while not self._closed:
            try:
                group = self._queue.get()
            except RuntimeError as exc:
                raise StreamError(f"oak: the camera stopped delivering frames ({exc})") from None
            frame, seq = frame_from_group(group, self.camera, index)
            if last_seq is not None:
                self.dropped += max(0, seq - last_seq - 1)  # overwritten in the queue
            last_seq = seq
            yield frame
            index += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._pipeline.stop()
