"""A live webcam or network stream: a background grabber that always hands out the newest frame.

The grabber thread reads the device as fast as it delivers and keeps only the newest frame, so a
slow consumer never sees a stale one; every frame overwritten before it was taken counts in
``dropped``. Frames are timestamped with ``time.monotonic()`` at grab. When the device stops
delivering (unplugged), the grabber reopens it with exponential back-off and says so in the log.

A camera that sends MJPEG (most webcams do at 720p and above) is read raw: the grabber keeps each
JPEG as sent (``Frame.encoded``) and decodes it with :func:`fanfive.capture.jpeg.decode_jpeg`, the
decoding OpenCV would have done itself, so a recording can store the camera's own bytes and replay
decodes exactly the same pixels. A camera sending another format is decoded by OpenCV as before.
:class:`NetworkStreamSource` is the same for a URL (``rtsp://``, ``http://``, ``udp://`` ...)
opened through OpenCV's FFmpeg capture with open and read timeouts.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import SourceUnavailable
from fanfive.capture.frame import Frame
from fanfive.capture.jpeg import decode_jpeg, is_jpeg

from .base import FrameSource, quiet_native_logging, size_mismatch
from .video import default_camera

log = logging.getLogger(__name__)

RECONNECT_BACKOFF_S = (0.25, 0.5, 1.0, 2.0, 4.0)
"""Waits between attempts to reopen a device that stopped delivering (the last one repeats)."""

STREAM_TIMEOUT_S = 5.0
"""How long FFmpeg waits for a network stream to open, and for each read, before giving up
(OpenCV's own default is 30 s: a mistyped address would hang the command that long)."""


class Capture(Protocol):
    """What the grabber needs of ``cv2.VideoCapture``."""

    def isOpened(self) -> bool: ...
    def read(self) -> tuple[bool, np.ndarray | None]: ...
    def set(self, prop: int, value: float) -> bool: ...
    def release(self) -> None: ...


def open_device(
    device: int | str,
    width: int | None = None,
    height: int | None = None,
    fps: float | None = None,
    fourcc: str | None = None,
) -> Capture:
    """Open a capture device (or a video file standing in for one) with the requested format."""
    quiet_native_logging()
    cap = cv2.VideoCapture(device)
    if fourcc:
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*fourcc))
    if width:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
    if height:
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
    if fps:
        cap.set(cv2.CAP_PROP_FPS, fps)
    return cap


class WebcamSource(FrameSource):
    """Newest-frame webcam source.

    Args:
        device: device number (``webcam:N``), or a path OpenCV opens in its place.
        camera: camera model; default an uncalibrated guess for the delivered size (logged).
        width, height, fps, fourcc: requested format (the device may choose another).
        opener: how to open the device (tests pass a stand-in); default :func:`open_device`.
        keep_jpeg: read the device raw and keep an MJPEG camera's JPEG images as sent (see
            the module docstring); False has OpenCV decode every frame. Afterwards the
            attribute says whether the frames do carry their JPEG.
        timeout: seconds a consumer waits for a new frame before the source raises
            :class:`~fanfive.capture.errors.StreamError`; None waits for ever.
        name: the source's name (default ``webcam:N``).

    Attributes:
        grabbed: frames read from the device so far.
        delivered: frames handed out.
        dropped: frames overwritten by a newer one before anyone took them.
    """

    def __init__(
        self,
        device: int | str = 0,
        camera: CameraModel | None = None,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        fourcc: str | None = None,
        opener: Callable[..., Any] | None = None,
        timeout: float | None = None,
        name: str | None = None,
        keep_jpeg: bool = True,
    ) -> None:
        self.name = name or f"webcam:{device}"
        self.keep_jpeg = keep_jpeg
        self._opener: Callable[[], Capture] = lambda: (opener or open_device)(
            device, width, height, fps, fourcc
        )
        self._cap = self._open()
        first = self._read() if self._cap.isOpened() else None
        if first is not None and first[0].ndim != 3 and first[0].size and self.keep_jpeg:
            # raw frames that are not JPEG (e.g. YUYV): let OpenCV convert them after all
            self.keep_jpeg = False
            self._cap.set(cv2.CAP_PROP_CONVERT_RGB, 1)
            first = self._read()
        if first is None or first[0].ndim != 3:
            self._cap.release()
            raise SourceUnavailable(f"{self.name}: {self._unavailable()}")
        image, encoded = first
        self.keep_jpeg = encoded is not None  # False: the device's frames came decoded
        h, w = image.shape[:2]
        self.camera = camera or default_camera(w, h, self.name)
        if (clash := size_mismatch(self.camera, w, h)) is not None:
            self._cap.release()
            raise SourceUnavailable(f"{self.name}: delivers {clash}")
        self.timeout = timeout
        self.grabbed = 1
        self.delivered = 0
        self.dropped = 0
        self.reconnects = 0
        self._newest: Frame | None = Frame(image, time.monotonic(), 0, self.camera, None, encoded)
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._ended = False
        self._thread = threading.Thread(target=self._grab_loop, name=self.name, daemon=True)
        self._thread.start()

    @property
    def sends_jpeg(self) -> bool:
        return self.keep_jpeg

    def _unavailable(self) -> str:
        return "cannot open the camera or it gives no frames"

    def _open(self) -> Capture:
        cap = self._opener()
        if self.keep_jpeg:
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)  # V4L2: hand out the device's own buffers
        return cap

    def _read(self) -> tuple[np.ndarray, bytes | None] | None:
        """The next image from the device and, from an MJPEG camera, its JPEG as sent; an
        image that does not decode is (an empty array, None); None when the read fails."""
        ok, data = self._cap.read()
        if not ok or data is None:
            return None
        if is_jpeg(data):
            encoded = data.tobytes()
            image = decode_jpeg(encoded)
            return (image, encoded) if image is not None else (np.empty(0, np.uint8), None)
        return data, None

    # ---- grabber thread ---------------------------------------------------------------
    def _grab_loop(self) -> None:
        failures = 0
        while not self._stop.is_set():
            got = self._read()
            t = time.monotonic()
            if got is None:
                failures += 1
                if not self._reconnect(failures):
                    break
                continue
            failures = 0
            image, encoded = got
            with self._cond:
                try:
                    frame = Frame(image, t, self.grabbed, self.camera, None, encoded)
                except ValueError:
                    what = (
                        "an image that does not decode"
                        if image.size == 0
                        else f"a frame of unexpected shape {image.shape}"
                    )
                    log.warning("%s: %s dropped", self.name, what)
                    self.grabbed += 1
                    self.dropped += 1
                    continue
                if self._newest is not None:
                    self.dropped += 1
                self._newest = frame
                self.grabbed += 1
                self._cond.notify_all()
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def _reconnect(self, failures: int) -> bool:
        """Reopen the device after a failed read; False once the source is closing."""
        wait = RECONNECT_BACKOFF_S[min(failures - 1, len(RECONNECT_BACKOFF_S) - 1)]
        log.warning("%s: no frame from the camera, reopening in %.2f s", self.name, wait)
        self._cap.release()
        if self._stop.wait(wait):
            return False
        self._cap = self._open()
        if self._cap.isOpened():
            self.reconnects += 1
            log.warning("%s: camera reopened", self.name)
        return True

    # ---- consumer side ----------------------------------------------------------------
    @property
    def pending(self) -> int:
        """1 when a grabbed frame waits to be taken, else 0."""
        with self._cond:
            return int(self._newest is not None)

    def read(self) -> Frame | None:
        """The newest frame not yet handed out; waits for one. None once the source closed."""
        from fanfive.capture.errors import StreamError

        with self._cond:
            if not self._cond.wait_for(
                lambda: self._newest is not None or self._ended, timeout=self.timeout
            ):
                raise StreamError(f"{self.name}: no frame for {self.timeout} s")
            frame, self._newest = self._newest, None
            if frame is not None:
                self.delivered += 1
            return frame

    def __iter__(self) -> Iterator[Frame]:
        while (frame := self.read()) is not None:
            yield frame

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._cap.release()


def open_stream(url: str, *_format: object, timeout_s: float = STREAM_TIMEOUT_S) -> Capture:
    """Open ``url`` with OpenCV's FFmpeg capture, giving up on opening or on a read after
    ``timeout_s`` seconds. The requested format (width ... fourcc) does not apply to a stream."""
    quiet_native_logging()
    ms = round(timeout_s * 1e3)
    return cv2.VideoCapture(
        url,
        cv2.CAP_FFMPEG,
        [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms],
    )


class NetworkStreamSource(WebcamSource):
    """A network stream (``rtsp://``, ``http://``, ``https://``, ``udp://`` ...) as a live source:
    the URL goes to FFmpeg unchanged, the newest frame is handed out, a dropped connection is
    reopened (see :class:`WebcamSource`).

    Args:
        url: the stream's URL, also the source's name.
        camera: camera model; default an uncalibrated guess for the delivered size (logged).
        open_timeout: seconds FFmpeg may take to open the stream, and each read.
        timeout: seconds a consumer waits for a new frame (see :class:`WebcamSource`).
        realtime: ignored: a stream is live already (accepted like every source's option).
        opener: how to open the URL (tests pass a stand-in); default :func:`open_stream`.
    """

    def __init__(
        self,
        url: str,
        camera: CameraModel | None = None,
        open_timeout: float = STREAM_TIMEOUT_S,
        timeout: float | None = None,
        realtime: bool = True,
        opener: Callable[..., Any] | None = None,
    ) -> None:
        del realtime
        self.open_timeout = open_timeout
        super().__init__(
            url,
            camera,
            opener=opener or (lambda u, *_: open_stream(u, timeout_s=open_timeout)),
            timeout=timeout,
            name=url,
            keep_jpeg=False,
        )

    def _unavailable(self) -> str:
        return (
            "cannot open the network stream (nothing answers at that address, or no video "
            f"within {self.open_timeout:g} s)"
        )
