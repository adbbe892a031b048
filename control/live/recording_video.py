"""The video of a live recording: writing it frame by frame, and the names and codecs both
the recorder and replay use.

A webcam's own JPEGs go into the AVI unchanged (MJPEG); any other frames are encoded with
FFmpeg's HuffYUV. See :mod:`fanfive.control.live.recording` for what each costs.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import BinaryIO

import av

from fanfive.capture.frame import Frame

VIDEO_NAME = "video.avi"
TIMESTAMPS_NAME = "video.timestamps.csv"
CODEC, PIXEL_FORMAT = "ffvhuff", "gbrp"
"""FFmpeg's HuffYUV on planar RGB: lossless from OpenCV's BGR, intra-only (every frame decodes
alone), and the cheapest lossless coder measured (see the module docstring)."""
JPEG_CODEC, JPEG_PIXEL_FORMAT = "mjpeg", "yuvj420p"
"""The stream of a webcam's own JPEGs (stored as sent; the pixel format is only the header's
guess, replay decodes each JPEG itself)."""
ENCODER_THREADS = 2
"""Frame threads of the encoder: about 20 -> 13 ms of wall time a frame at 720p on two cores."""
ENCODER_THREADS = 2
"""Frame threads of the encoder: about 20 -> 13 ms of wall time a frame at 720p on two cores."""
CONTAINER_RATE = 30
"""The AVI stream's nominal rate (the container's clock counts frames; the true times are in
``video.timestamps.csv``)."""
_IO_BUFFER = 16 << 20
"""PyAV's write buffer, larger than any frame: with a flush after each packet, one write per
frame (and one pass through the GIL)."""
_INDEX_SPACE = 1 << 16
"""Header space for AVI's OpenDML index of 1 GB parts: 4096 entries, 4 TB."""


def why(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        return exc.strerror or os.strerror(exc.errno)
    return str(exc) or type(exc).__name__


def reason(exc: BaseException) -> str:
    """``exc`` in a few words: the file (when known) and the operating system's reason."""
    if isinstance(exc, OSError) and exc.filename:
        return f"{Path(exc.filename).name}: {why(exc)}"
    return why(exc)


class VideoWriter:
    """The recording's video: frames in, written as soon as they are whole.

    The first frame decides how: a frame with its camera's JPEG (``Frame.encoded``) starts a
    stream of those JPEGs stored unchanged (MJPEG in AVI, no encoding at all); any other frame
    starts a HuffYUV stream that encodes every image. The capture thread checks that each
    later frame suits the stream (:meth:`takes`)."""

    def __init__(self, file: BinaryIO, size: tuple[int, int]) -> None:
        self._file, self._size = file, size
        self._container = av.open(
            file,
            "w",
            format="avi",
            buffer_size=_IO_BUFFER,
            container_options={
                "flush_packets": "1",
                "reserve_index_space": str(_INDEX_SPACE),
            },
        )
        self._stream: av.video.stream.VideoStream | None = None
        self.stores_jpeg: bool | None = None  # decided by the first frame
        self._in_encoder: deque[int] = deque()

    def takes(self, frame: Frame) -> bool:
        """Whether ``frame`` can go into the video (a stream of JPEGs needs the frame's own)."""
        if self.stores_jpeg is None:
            self.stores_jpeg = frame.encoded is not None
        return frame.encoded is not None or not self.stores_jpeg

    def _open_stream(self) -> av.video.stream.VideoStream:
        codec, pixels = (CODEC, PIXEL_FORMAT)
        if self.stores_jpeg:
            codec, pixels = (JPEG_CODEC, JPEG_PIXEL_FORMAT)
        stream = self._container.add_stream(codec, rate=CONTAINER_RATE)
        assert isinstance(stream, av.video.stream.VideoStream)
        stream.width, stream.height = self._size
        stream.pix_fmt = pixels
        if not self.stores_jpeg:
            stream.codec_context.thread_count = ENCODER_THREADS
            stream.codec_context.thread_type = "FRAME"
        return stream

    def write(self, number: int, frame: Frame) -> list[int]:
        """Store frame ``number``; the numbers of the frames now whole in the file."""
        if self._stream is None:
            self._stream = self._open_stream()
        if self.stores_jpeg:
            assert frame.encoded is not None  # see takes()
            packet = av.Packet(frame.encoded)
            packet.stream, packet.pts, packet.dts = self._stream, number, number
            self._container.mux(packet)
            return [number]
        image = av.VideoFrame.from_ndarray(frame.image, format="bgr24")
        image = image.reformat(format=PIXEL_FORMAT)
        image.pts = number
        self._in_encoder.append(number)
        return self._mux(self._stream.encode(image))

    def finish(self) -> list[int]:
        """Drain the encoder; the numbers of the frames it still held."""
        if self._stream is None or self.stores_jpeg:
            return []
        return self._mux(self._stream.encode(None))

    def _mux(self, packets: Iterable[av.Packet]) -> list[int]:
        done = []
        for packet in packets:  # an intra-only codec: packets come out in frame order
            self._container.mux(packet)
            done.append(self._in_encoder.popleft())
        return done

    def close(self) -> None:
        try:
            self._container.close()
        finally:
            self._file.close()
