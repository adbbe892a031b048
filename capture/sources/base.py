"""Frame sources: the common interface and the one parser of source names.

A source is an iterator of :class:`~fanfive.capture.frame.Frame` with ``close()``, usable as a
context manager. Source names, parsed only by :func:`open_source`:

* ``webcam:N`` — camera device N (live; newest frame always, drops counted);
* ``oak`` — a Luxonis OAK camera, RGB plus depth (extra ``oak``);
* ``synthetic`` or ``synthetic:key=value,key=value`` — the ground-truth renderer;
* a URL, ``scheme://...`` (``rtsp://``, ``http://``, ``https://``, ``udp://`` ...) — a network
  stream, handed to OpenCV's FFmpeg capture unchanged (live, like a webcam);
* anything else — a video file path (replay).

OpenCV's and FFmpeg's own log lines (V4L's "can't open camera by index", FFmpeg's "header
damaged") are silenced by :func:`quiet_native_logging` before a source opens a capture: the
source reports every failure itself, in one line. ``-v`` (debug logging) leaves them on.
"""

from __future__ import annotations

import abc
import logging
import os
import re
import time
from collections.abc import Iterator
from types import TracebackType
from typing import Any

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError, SourceUnavailable
from fanfive.capture.frame import Frame

log = logging.getLogger(__name__)

_URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]+://")
"""A source name that is a URL: a scheme of two or more characters, then ``://``."""


def is_url(spec: str) -> bool:
    """Whether ``spec`` names a network stream (``rtsp://host/path`` ...), not a file."""
    return _URL.match(spec) is not None


def quiet_native_logging() -> None:
    """Keep OpenCV's and FFmpeg's own messages off stderr, unless fanfive logs at DEBUG.

    FFmpeg's level is read from ``OPENCV_FFMPEG_LOGLEVEL`` once, when OpenCV first uses FFmpeg,
    so this runs before any capture opens; a level the user set in the environment is kept.
    """
    if log.isEnabledFor(logging.DEBUG):
        return
    import cv2

    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET
    if "OPENCV_LOG_LEVEL" not in os.environ:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)


class WallClockPacing:
    """Paces a replayed source to the wall clock (``time.monotonic``) at the frames' own times
    (s), anchored when the first frame is ready: no frame goes out before its time after the
    first, and a frame that is late (the machine fell behind) goes at once. Anchoring at the
    first frame, not when the source started, keeps a slow first frame (a cold start) from
    sending the frames after it in a burst ahead of the clock."""

    def __init__(self) -> None:
        self._wall0: float | None = None

    def wait_until_due(self, t: float) -> None:
        """Sleep until the frame at media time ``t`` (s) is due."""
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now - t
        elif (delay := self._wall0 + t - now) > 0:
            time.sleep(delay)


def size_mismatch(camera: CameraModel, width: int, height: int) -> str | None:
    """Why ``camera`` cannot describe ``width`` x ``height`` images (naming its file), or None
    when the sizes agree."""
    if camera.image_size == (width, height):
        return None
    cw, ch = camera.image_size
    return (
        f"{width}x{height} but {camera.origin or 'the camera model'} is {cw}x{ch} "
        "(image_width, image_height)"
    )


class FrameSource(abc.ABC):
    """Base class of every frame source.

    Attributes:
        name: the source name it was opened with.
        camera: the camera model attached to every frame.
        dropped: frames the source had but never handed out (a slow consumer, a decode failure).
    """

    name: str
    camera: CameraModel
    dropped: int = 0

    @property
    def sends_jpeg(self) -> bool:
        """Whether the frames carry their camera's JPEG (``Frame.encoded``: an MJPEG webcam)."""
        return False

    @property
    def frame_count(self) -> int | None:
        """Frames one pass delivers, when known before it starts (a file, a rendering); None
        for a live source."""
        return None

    @abc.abstractmethod
    def __iter__(self) -> Iterator[Frame]: ...

    @abc.abstractmethod
    def close(self) -> None:
        """Release the device or file; safe to call twice."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def parse_options(text: str, where: str) -> dict[str, str]:
    """``"a=1,b=x"`` to ``{"a": "1", "b": "x"}``; a malformed item names ``where``."""
    options: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"{where}: option '{item}' is not key=value")
        options[key.strip()] = value.strip()
    return options


def open_source(spec: str, camera: CameraModel | None = None, **options: Any) -> FrameSource:
    """Open the source named by ``spec`` (see the module docstring).

    ``camera`` overrides the source's own camera model (a video's ``camera.yaml``, a webcam's
    default). ``options`` go to the source's constructor (e.g. ``realtime=True`` for a video).
    """
    if is_url(spec):
        from .webcam import NetworkStreamSource

        return NetworkStreamSource(spec, camera=camera, **options)
    kind, _, rest = spec.partition(":")
    if kind == "webcam":
        from .webcam import WebcamSource

        try:
            device = int(rest or "0")
        except ValueError:
            raise InputError(
                f"source '{spec}': webcam needs a device number, e.g. webcam:0"
            ) from None
        return WebcamSource(device, camera=camera, **options)
    if kind == "oak":
        from .oak import OakSource

        return OakSource(camera=camera, **parse_options(rest, f"source '{spec}'"), **options)
    if kind == "synthetic":
        from fanfive.capture.synthetic.source import SyntheticSource

        return SyntheticSource.from_options(
            parse_options(rest, f"source '{spec}'"), camera=camera, **options
        )
    from .video import VideoFileSource

    if not spec:
        raise SourceUnavailable("source: empty source name")
    return VideoFileSource(spec, camera=camera, **options)
