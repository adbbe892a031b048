"""An MJPEG webcam is read raw: each frame keeps the camera's JPEG as sent and its image is that
JPEG decoded; a camera sending another raw format falls back to OpenCV's conversion; a JPEG that
does not decode is dropped and counted, and the frames after it come through. The cameras are
stand-ins for OpenCV's V4L2 capture (raw buffers come as one row of bytes)."""

from __future__ import annotations

import logging
import threading

import cv2
import numpy as np
import pytest

from fanfive.capture.jpeg import decode_jpeg, is_jpeg
from fanfive.capture.sources.webcam import WebcamSource

WAIT_S = 30.0


def _jpeg(i: int) -> bytes:
    """Frame ``i``: a distinct noisy image as a webcam would send it."""
    rng = np.random.default_rng(i)
    image = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    cv2.putText(image, str(i), (4, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 2)
    return cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()


class V4l2Camera:
    """Serves ``buffers`` in turn, one per permit the test gives (``allow``). Raw (convert RGB
    switched off) a buffer comes as OpenCV's V4L2 backend gives it, a (1, N) uint8 row; with
    conversion on, decoded by ``convert`` (OpenCV's own decoding)."""

    def __init__(self, buffers: list[bytes], convert=None) -> None:
        self.buffers, self.convert = buffers, convert or decode_jpeg
        self.raw, self.served = False, 0
        self._permits = threading.Semaphore(1)

    def allow(self, n: int) -> None:
        for _ in range(n):
            self._permits.release()

    def isOpened(self) -> bool:
        return True

    def set(self, prop, value) -> bool:
        if prop == cv2.CAP_PROP_CONVERT_RGB:
            self.raw = not value
        return True

    def read(self):
        if self.served >= len(self.buffers) or not self._permits.acquire(timeout=WAIT_S):
            return False, None
        data = self.buffers[self.served]
        self.served += 1
        if self.raw:
            return True, np.frombuffer(data, np.uint8)[None, :].copy()
        return True, self.convert(data)

    def release(self) -> None:
        pass


def _take(src: WebcamSource, cam: V4l2Camera, n: int) -> list:
    """Take ``n`` frames one at a time: each read is allowed only after the frame before it was
    taken, so none is overwritten."""
    frames = [src.read()]
    for _ in range(n - 1):
        cam.allow(1)
        frames.append(src.read())
    return frames


def test_an_mjpeg_camera_keeps_each_jpeg_as_sent_and_decodes_it_once():
    jpegs = [_jpeg(i) for i in range(6)]
    cam = V4l2Camera(jpegs)
    with WebcamSource(opener=lambda *a: cam, timeout=WAIT_S) as src:
        frames = _take(src, cam, 6)
    assert cam.raw and src.keep_jpeg
    assert [f.encoded for f in frames] == jpegs
    for f, data in zip(frames, jpegs, strict=True):
        expected = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        np.testing.assert_array_equal(f.image, expected)
    assert [f.index for f in frames] == list(range(6))


def test_a_camera_whose_raw_frames_are_not_jpeg_is_converted_by_opencv():
    rng = np.random.default_rng(0)
    yuyv = [rng.integers(0, 255, 48 * 64 * 2, dtype=np.uint8).tobytes() for _ in range(3)]
    images = {d: rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for d in yuyv}
    cam = V4l2Camera(yuyv, convert=images.__getitem__)
    cam.allow(1)  # the source reads twice as it opens: the raw probe, then a converted frame
    with WebcamSource(opener=lambda *a: cam, timeout=WAIT_S) as src:
        frames = _take(src, cam, 2)
    assert not src.keep_jpeg and not cam.raw
    assert all(f.encoded is None for f in frames)
    # the first raw buffer was the probe; the frames are the converted ones after it
    for f, d in zip(frames, yuyv[1:], strict=True):
        np.testing.assert_array_equal(f.image, images[d])


def test_a_jpeg_that_does_not_decode_is_dropped_and_counted(caplog):
    jpegs = [_jpeg(i) for i in range(5)]
    jpegs[2] = jpegs[2][: len(jpegs[2]) // 3].replace(b"\xff\xda", b"\x00\x00")  # no scan left
    assert decode_jpeg(jpegs[2]) is None and is_jpeg(jpegs[2])
    cam = V4l2Camera(jpegs)
    with (
        caplog.at_level(logging.WARNING),
        WebcamSource(opener=lambda *a: cam, timeout=WAIT_S) as src,
    ):
        first = _take(src, cam, 2)
        cam.allow(2)  # the damaged frame, then frame 3
        later = src.read()
        cam.allow(1)
        last = src.read()
    assert [f.encoded for f in (*first, later, last)] == [jpegs[0], jpegs[1], jpegs[3], jpegs[4]]
    assert [later.index, last.index] == [3, 4]  # the grab count still counts the damaged one
    assert src.dropped == 1
    assert any("does not decode" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    ("data", "jpeg"),
    [
        (b"\xff\xd8\xff\xe0rest", True),
        (np.frombuffer(b"\xff\xd8\xff\xdb....", np.uint8)[None, :], True),
        (np.frombuffer(b"\xff\xd8\xff\xdb....", np.uint8), True),
        (np.zeros((4, 4, 3), np.uint8), False),  # a decoded image
        (np.frombuffer(b"\xff\xd8\xff\xdb....", np.uint8).reshape(2, 4), False),
        (b"RIFF....", False),
        (b"\xff\xd8", False),
    ],
)
def test_what_counts_as_a_jpeg(data, jpeg):
    assert is_jpeg(data) is jpeg
