"""A live recording read back for ``fanfive replay``: its frame lists, and its video's frames
decoded exactly as the live show saw them, with what the video lacks against its list."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.jpeg import decode_jpeg

from .recording_video import JPEG_CODEC, TIMESTAMPS_NAME, VIDEO_NAME, reason


@dataclass(frozen=True)
class Recording:
    """A recording directory read back.

    Attributes:
        frame_times: recorded frame number to its time (``video.timestamps.csv``).
        processed_frames: (K,) the frames the live pipeline processed, by number (-1: the frame
            was not recorded); ``processed_t`` (K,) their own times; ``processed_taken`` (K,)
            when the pipeline took them.
    """

    dir: Path
    frame_times: dict[int, float]
    processed_frames: np.ndarray
    processed_t: np.ndarray
    processed_taken: np.ndarray

    @property
    def video(self) -> Path:
        return self.dir / VIDEO_NAME

    @property
    def settings_toml(self) -> Path:
        return self.dir / "session.toml"


def read_recording(path: str | Path) -> Recording:
    """Read a recording directory; a missing or malformed file is named in the error."""
    d = Path(path)
    for name in (VIDEO_NAME, TIMESTAMPS_NAME, "camera.yaml", "session.toml", "processed.csv"):
        if not (d / name).is_file():
            raise InputError(f"{d}: not a fanfive recording (no {name})")
    stamps = d / TIMESTAMPS_NAME
    times: dict[int, float] = {}
    for line_no, (frame, t) in rows_by_column(stamps, ("frame", "t"), "timestamps file"):
        try:
            times[int(frame)] = float(t)
        except ValueError:
            raise InputError(f"{stamps}:{line_no}: malformed frame or t") from None
    rows: list[tuple[int, float, float]] = []
    processed = d / "processed.csv"
    columns = ("frame", "t", "taken")
    for line_no, (frame, t, taken) in rows_by_column(processed, columns, "frames file"):
        try:
            rows.append((int(frame), float(t), float(taken)))
        except ValueError:
            raise InputError(f"{processed}:{line_no}: malformed row") from None
    a = np.array(rows, dtype=float).reshape(-1, 3)
    return Recording(d, times, a[:, 0].astype(int), a[:, 1], a[:, 2])


@dataclass
class VideoCheck:
    """How a recording's video compares with its timestamps file, after reading it through.

    Attributes:
        listed: frames ``video.timestamps.csv`` lists; ``whole``: of them, frames the video
            holds whole; ``unlisted``: whole frames after them the timestamps file does not
            list (recorded as the session stopped, not replayed); ``cut``: a frame cut short at
            the end of the file (left out); ``damaged``: why decoding stopped before the end of
            the file, or None.
    """

    listed: int
    whole: int = 0
    unlisted: int = 0
    cut: bool = False
    damaged: str | None = None

    @property
    def complete(self) -> bool:
        return self.whole == self.listed and not (self.unlisted or self.cut or self.damaged)

    def line(self) -> str:
        """One line saying what the video lacks or holds beyond the list; '' if they agree."""
        if self.complete:
            return ""
        parts = [f"the video holds {self.whole} of {self.listed} recorded frames"]
        missing = self.listed - self.whole
        are = "is" if missing == 1 else "are"
        if self.damaged:
            parts.append(
                self.damaged + (f"; {missing} from there {are} left out" if missing else "")
            )
        elif missing > 0:
            end = f"partway through frame {self.whole}" if self.cut else "there"
            parts.append(f"{missing} at the end {are} missing (the file ends {end})")
        elif self.cut:
            parts.append("a frame after them is cut short (left out)")
        if self.unlisted:
            frames = f"{self.unlisted} whole frames after them are"
            if self.unlisted == 1:
                frames = "1 whole frame after them is"
            parts.append(f"{frames} not in {TIMESTAMPS_NAME} (left out)")
        return "; ".join(parts)


class RecordedVideo:
    """The frames of a recording's video, in order, each numbered by its place in the video and
    timed by ``video.timestamps.csv``; reading stops at the first frame not whole in the file.

    :meth:`frames` decodes the frames asked for and steps over the others (every frame decodes
    alone); afterwards :attr:`check` says how the video compares with the timestamps file.
    """

    def __init__(self, recording: Recording, camera: CameraModel) -> None:
        self.recording, self.camera = recording, camera
        self.check = VideoCheck(len(recording.frame_times))

    def frames(self, wanted: Iterable[int] | None = None) -> Iterator[Frame]:
        """Frames whose numbers are in ``wanted`` (default all), in order."""
        want = None if wanted is None else set(wanted)
        times, check = self.recording.frame_times, self.check
        try:
            container = av.open(str(self.recording.video))
        except av.error.FFmpegError as exc:
            check.damaged = f"{VIDEO_NAME} does not open ({reason(exc)})"
            return
        with container:
            stream = container.streams.video[0]
            stream.codec_context.thread_count = 1  # one frame out per packet in
            jpeg = stream.codec_context.name == JPEG_CODEC
            number = 0
            for packet in container.demux(stream):
                if packet.size == 0:
                    continue
                if packet.is_corrupt:
                    check.cut = True
                    break
                if number not in times:
                    check.unlisted += 1
                elif want is None or number in want:
                    try:
                        frame = self._decode(packet, number, jpeg)
                    except av.error.FFmpegError as exc:
                        check.damaged = f"frame {number} does not decode: {reason(exc)}"
                        break
                    if frame is None:
                        check.damaged = f"frame {number} does not decode"
                        break
                    yield frame
                    check.whole += 1
                else:
                    check.whole += 1
                number += 1

    def _decode(self, packet: av.Packet, number: int, jpeg: bool) -> Frame | None:
        """Frame ``number`` from its packet: a stored JPEG decoded as the live source decoded
        it (:func:`~fanfive.capture.jpeg.decode_jpeg`), else by the video's codec."""
        t = self.recording.frame_times[number]
        if jpeg:
            encoded = bytes(packet)
            image = decode_jpeg(encoded)
            return None if image is None else Frame(image, t, number, self.camera, None, encoded)
        decoded = packet.decode()
        if len(decoded) != 1:
            return None
        return Frame(decoded[0].to_ndarray(format="bgr24"), t, number, self.camera)
