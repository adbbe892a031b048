"""Replay of a recorded video file.

Timestamps come from the container (each frame's presentation time, not index × nominal fps),
or from a sidecar ``<video stem>.timestamps.csv`` (header ``frame,t``, seconds) when one lies
beside the video: fanfive's own recordings write one because OpenCV's video writer can only
store a constant frame rate. The camera model is ``camera.yaml`` beside the video unless one is
given.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError, SourceUnavailable
from fanfive.capture.frame import Frame

from .base import FrameSource

log = logging.getLogger(__name__)

UNCALIBRATED_HFOV_RAD = math.radians(60.0)
"""Horizontal field of view assumed for a video or webcam with no camera file."""

_MAX_BAD_FRAMES = 30  # consecutive undecodable frames before the file counts as ended


def timestamps_path(video: str | Path) -> Path:
    """Where the sidecar timestamps of ``video`` live."""
    video = Path(video)
    return video.with_name(video.stem + ".timestamps.csv")


def read_timestamps(path: Path) -> dict[int, float]:
    """Sidecar timestamps: frame number to seconds; a malformed file is an InputError."""
    stamps: dict[int, float] = {}
    for line_no, (frame, t) in rows_by_column(path, ("frame", "t"), "timestamps file"):
        try:
            stamps[int(frame)] = float(t)
        except ValueError:
            raise InputError(f"{path}:{line_no}: malformed frame or t") from None
    return stamps


def default_camera(width: int, height: int, what: str) -> CameraModel:
    """An uncalibrated camera model for ``what``; logs that it is a guess."""
    log.warning(
        "%s: no camera file, assuming %.0f° horizontal field of view and the default camera "
        "pose (run 'fanfive calibrate' for real intrinsics)",
        what,
        math.degrees(UNCALIBRATED_HFOV_RAD),
    )
    return CameraModel.from_fov(width, height, UNCALIBRATED_HFOV_RAD)


class VideoFileSource(FrameSource):
    """Frames of a video file, with their own timestamps.

    Args:
        path: the video file.
        camera: camera model; default ``camera.yaml`` beside the video, else an uncalibrated
            guess (logged).
        realtime: pace delivery to the wall clock at the frames' own timestamps (replay as
            live); a consumer that falls behind gets no catch-up burst, frames stay in order.
        start, end: seconds of media time to play (``end`` None plays to the end).
        loop: start again at ``start`` after ``end``; timestamps keep increasing.
    """

    def __init__(
        self,
        path: str | Path,
        camera: CameraModel | None = None,
        realtime: bool = False,
        start: float = 0.0,
        end: float | None = None,
        loop: bool = False,
    ) -> None:
        self.name = str(path)
        self.path = Path(path)
        if not self.path.is_file():
            raise SourceUnavailable(f"{self.path}: no such video file")
        if start < 0 or (end is not None and end <= start):
            raise InputError(f"{self.path}: need 0 <= start < end, got start={start} end={end}")
        self._cap = cv2.VideoCapture(str(self.path))
        ok, first = self._cap.read() if self._cap.isOpened() else (False, None)
        if not ok or first is None:
            self._cap.release()
            raise SourceUnavailable(f"{self.path}: not a readable video (no frame decodes)")
        height, width = first.shape[:2]
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        sidecar = timestamps_path(self.path)
        self._stamps = read_timestamps(sidecar) if sidecar.is_file() else None
        if camera is None:
            yaml = self.path.with_name("camera.yaml")
            camera = CameraModel.load(yaml) if yaml.is_file() else None
        self.camera = camera or default_camera(width, height, str(self.path))
        if self.camera.image_size != (width, height):
            raise InputError(
                f"{self.path}: video is {width}x{height} but the camera model is "
                f"{self.camera.image_size[0]}x{self.camera.image_size[1]}"
            )
        self.realtime, self.start, self.end, self.loop = realtime, start, end, loop
        self.dropped = 0

    def _frame_time(self, number: int) -> float:
        if self._stamps is not None and number in self._stamps:
            return self._stamps[number]
        return float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1e3

    def _one_pass(self) -> Iterator[tuple[int, float, np.ndarray]]:
        """(frame number, media time, image) of every decodable frame in [start, end)."""
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        number, bad = -1, 0
        while True:
            if not self._cap.grab():
                return
            number += 1
            ok, image = self._cap.retrieve()
            if not ok or image is None:
                bad += 1
                self.dropped += 1
                log.warning("%s: frame %d does not decode, skipped", self.path, number)
                if bad >= _MAX_BAD_FRAMES:
                    return
                continue
            bad = 0
            t = self._frame_time(number)
            if t < self.start:
                continue
            if self.end is not None and t >= self.end:
                return
            yield number, t, image

    def __iter__(self) -> Iterator[Frame]:
        offset = 0.0
        wall0: float | None = None
        index = 0
        while True:
            first_t = last_t = None
            frames_this_pass = 0
            for number, t, image in self._one_pass():
                media_t = t + offset
                if self.realtime:
                    now = time.monotonic()
                    if wall0 is None:
                        wall0 = now - media_t
                    delay = wall0 + media_t - now
                    if delay > 0:
                        time.sleep(delay)
                yield Frame(image, media_t, index if self.loop else number, self.camera)
                index += 1
                frames_this_pass += 1
                first_t = t if first_t is None else first_t
                last_t = t
            if not self.loop or first_t is None or last_t is None:
                return
            # The next pass starts one mean frame interval after this pass's last frame.
            span = last_t - first_t
            offset += span + (span / (frames_this_pass - 1) if frames_this_pass > 1 else 0.0)

    def close(self) -> None:
        self._cap.release()
