"""Replay of a recorded video file.

Timestamps come from the container (each frame's presentation time, not index × nominal fps),
or from a sidecar ``<video stem>.timestamps.csv`` (header ``frame,t``, seconds) when one lies
beside the video: fanfive's own recordings write one because OpenCV's video writer can only
store a constant frame rate. The camera model is ``camera.yaml`` beside the video unless one is
given.

A damaged file is decoded as far as it goes: frames that do not decode are skipped (FFmpeg
resumes at the next good one; the frame numbers stay those of the file), and when a pass ends
short of what the file says it holds (the sidecar's rows, else the container's duration) or
skipped frames, the iterator raises :class:`DamagedVideo` after handing out every frame that
decoded, e.g. ``video.mp4: decoding stopped at frame 39 of 120 (1.30 s of 4.00 s; damaged from
there)``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError, SourceUnavailable
from fanfive.capture.frame import Frame

from .base import FrameSource, WallClockPacing, quiet_native_logging, size_mismatch

log = logging.getLogger(__name__)

UNCALIBRATED_HFOV_RAD = math.radians(60.0)
"""Horizontal field of view assumed for a video or webcam with no camera file."""

MAX_NOMINAL_FPS = 500.0
"""A container reporting a higher frame rate is reporting its clock (avi and mkv give 1000 for
variable-rate video with a millisecond time base): its frame count is then duration × clock,
not a count of frames, and is not used."""

MAX_UNDECODABLE = 1000
"""Consecutive frames that do not decode before the rest of a file counts as lost (a failed
read costs about 30 µs, so giving up takes some 30 ms)."""

END_TOLERANCE = 0.02
"""Without a sidecar, a pass counts as complete when its last frame is within 2 % of the
container's duration (at least two frame intervals) of the end: the container's duration
includes any longer audio, and is a rounded estimate in some formats."""


class DamagedVideo(InputError):
    """A video that opened but does not decode whole: raised by the iterator after every frame
    that decodes was handed out. ``decoded``: frames that decoded in the pass; ``expected``:
    frames the file says it holds (None when it does not say)."""

    def __init__(self, message: str, decoded: int, expected: int | None) -> None:
        super().__init__(message)
        self.decoded, self.expected = decoded, expected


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

    Attributes:
        file_frames: frames the file says it holds: the sidecar's rows, else the container's
            count; None when the container does not know it (see :data:`MAX_NOMINAL_FPS`).
        duration: the container's duration in seconds (0 when unknown).
        fps: the container's nominal frame rate (0 when it has none).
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
        quiet_native_logging()
        self._cap = cv2.VideoCapture(str(self.path))
        ok, first = self._cap.read() if self._cap.isOpened() else (False, None)
        if not ok or first is None:
            self._cap.release()
            raise SourceUnavailable(f"{self.path}: not a readable video (no frame decodes)")
        height, width = first.shape[:2]
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        sidecar = timestamps_path(self.path)
        self._stamps = read_timestamps(sidecar) if sidecar.is_file() else None
        rate = float(self._cap.get(cv2.CAP_PROP_FPS))
        count = float(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.fps = rate if 0 < rate <= MAX_NOMINAL_FPS else 0.0
        self.duration = count / rate if rate > 0 and count > 0 else 0.0
        self.file_frames: int | None = (
            len(self._stamps) if self._stamps is not None else int(count) if self.fps else None
        )
        if camera is None:
            yaml = self.path.with_name("camera.yaml")
            camera = CameraModel.load(yaml) if yaml.is_file() else None
        self.camera = camera or default_camera(width, height, str(self.path))
        if (clash := size_mismatch(self.camera, width, height)) is not None:
            self._cap.release()
            raise InputError(f"{self.path}: video is {clash}")
        self.realtime, self.start, self.end, self.loop = realtime, start, end, loop
        self.dropped = 0
        self._closed = False

    @property
    def frame_count(self) -> int | None:
        """Frames one pass delivers, when known (None with ``loop``)."""
        if self.loop:
            return None
        if self.start == 0 and self.end is None:
            return self.file_frames
        if self._stamps is None:
            return None
        end = math.inf if self.end is None else self.end
        return sum(self.start <= t < end for t in self._stamps.values())

    def _frame_time(self, number: int, container_t: float) -> float:
        if self._stamps is not None and number in self._stamps:
            return self._stamps[number]
        return container_t

    def _ends_early(self, last_t: float | None, interval: float) -> bool:
        """Whether a pass whose last decoded frame has container time ``last_t`` stopped short
        of the container's duration (``interval``: the longest between two frames decoded)."""
        if self.duration <= 0 or last_t is None:
            return False  # the file does not say how long it is
        interval = max(interval, 1.0 / self.fps if self.fps else 0.0)
        return self.duration - last_t > max(2.0 * interval, END_TOLERANCE * self.duration)

    def _falls_short(self, frames: int) -> bool:
        """Whether ``frames`` read are fewer than the file says it holds (exactly, with a
        sidecar; within :data:`END_TOLERANCE` of the container's count otherwise)."""
        if self.file_frames is None:
            return False
        if self._stamps is not None:
            return frames < self.file_frames
        return frames < self.file_frames - max(2.0, END_TOLERANCE * self.file_frames)

    def _one_pass(self) -> Iterator[tuple[int, float, np.ndarray]]:
        """(frame number, media time, image) of every decodable frame in [start, end); raises
        :class:`DamagedVideo` at the end when frames did not decode."""
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        number = -1  # the newest frame read, decoded or not
        failed = 0  # frames that did not decode since the newest that did
        skipped: list[int] = []  # first frame of each damaged stretch decoding resumed after
        lost = decoded = 0
        last_t: float | None = None
        interval = 0.0
        while True:
            if self._closed:
                return  # closed by its consumer mid-pass: an end, not damage
            ok, image = self._cap.read()
            if self._closed:
                return
            if not ok or image is None:
                at_end = not (self._ends_early(last_t, interval) or self._falls_short(number + 1))
                if at_end or failed >= MAX_UNDECODABLE:
                    break
                failed += 1
                continue
            container_t = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1e3
            if failed:
                skipped.append(number + 1)
                lost += failed
                self.dropped += failed
                number, failed = number + failed, 0
            elif last_t is not None:
                interval = max(interval, container_t - last_t)
            number += 1
            decoded += 1
            last_t = container_t
            t = self._frame_time(number, container_t)
            if t < self.start:
                continue
            if self.end is not None and t >= self.end:
                return
            yield number, t, image
        early, short = self._ends_early(last_t, interval), self._falls_short(number + 1)
        if not (early or short or lost):
            return
        of = f" of {self.file_frames}" if self.file_frames else ""
        if early:
            seconds = f"{last_t or 0.0:.2f} s of {self.duration:.2f} s; "
            message = f"decoding stopped at frame {number + 1}{of} ({seconds}damaged from there)"
        elif short:
            message = f"only {number + 1 - lost}{of} frames decode (damaged)"
        else:
            message = f"{lost}{of} frames do not decode (damaged from frame {skipped[0]}), skipped"
        if lost and (early or short):
            message += f"; {lost} frames from frame {skipped[0]} do not decode either"
        raise DamagedVideo(f"{self.path}: {message}", decoded, self.file_frames)

    def __iter__(self) -> Iterator[Frame]:
        offset = 0.0
        pacing = WallClockPacing()
        index = 0
        while True:
            first_t = last_t = None
            frames_this_pass = 0
            for number, t, image in self._one_pass():
                media_t = t + offset
                if self.realtime:
                    pacing.wait_until_due(media_t)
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
        """Release the file; a pass under way ends at its next frame."""
        self._closed = True
        self._cap.release()
