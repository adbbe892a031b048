"""The webcam grabber: a slow consumer only ever gets the newest frame; drops are counted."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from fanfive.capture.errors import SourceUnavailable
from fanfive.capture.sources.webcam import WebcamSource

from video_files import decoded_index, write_video


class PacedFile:
    """A video file read at a camera's pace, standing in for a webcam (cv2.VideoCapture API)."""

    def __init__(self, path, fps: float, frames: int) -> None:
        self.cap = cv2.VideoCapture(str(path))
        self.period, self.left, self.next_t = 1.0 / fps, frames, time.monotonic()
        self.served: list[tuple[float, int]] = []  # (time the frame became available, index)

    def isOpened(self) -> bool:
        return self.cap.isOpened()

    def read(self):
        if self.left <= 0:
            time.sleep(0.01)
            return False, None
        self.next_t += self.period
        time.sleep(max(0.0, self.next_t - time.monotonic()))
        ok, image = self.cap.read()
        if ok:
            self.left -= 1
            self.served.append((time.monotonic(), decoded_index(image)))
        return ok, image

    def set(self, prop, value):
        return True

    def release(self):
        self.cap.release()


def test_slow_consumer_gets_only_the_newest_frame_and_drops_are_counted(tmp_path):
    n = 30
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(n)])
    fake = PacedFile(path, fps=100.0, frames=n)
    src = WebcamSource(opener=lambda *a: fake, timeout=2.0)
    got = []
    try:
        for _ in range(6):
            frame = src.read()
            assert frame is not None
            taken = time.monotonic()
            # The newest frame the camera had served by the time we took this one.
            newest = max(i for t, i in fake.served if t <= taken)
            got.append(decoded_index(frame.image))
            assert got[-1] >= newest - 1  # at most one frame can land between take and check
            time.sleep(0.05)  # a consumer five times slower than the camera
    finally:
        src.close()
    assert got == sorted(got) and len(set(got)) == len(got)
    assert np.all(np.diff(got) >= 3), got  # stale frames were skipped, not queued
    assert src.dropped == src.grabbed - src.delivered - src.pending
    assert src.dropped >= 15


def test_frame_index_counts_grabs_so_gaps_show_drops(tmp_path):
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(20)])
    fake = PacedFile(path, fps=200.0, frames=20)
    with WebcamSource(opener=lambda *a: fake, timeout=2.0) as src:
        a = src.read()
        time.sleep(0.04)
        b = src.read()
    assert a is not None and b is not None
    assert b.index - a.index >= 3 and b.t > a.t


def test_unopenable_device_is_a_named_error():
    with pytest.raises(SourceUnavailable, match="webcam:97"):
        WebcamSource(97)


class Unplugged:
    """A camera standing in for one that is unplugged after three frames (``dies``), or for
    the same camera once it is plugged in again."""

    def __init__(self, path, dies: bool) -> None:
        self.cap, self.reads, self.dies = cv2.VideoCapture(str(path)), 0, dies

    def isOpened(self) -> bool:
        return True

    def read(self):
        self.reads += 1
        time.sleep(0.005)
        if self.dies and self.reads > 3:
            return False, None
        ok, image = self.cap.read()
        if not ok:
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, image = self.cap.read()
        return ok, image

    def set(self, prop, value):
        return True

    def release(self):
        self.cap.release()


def test_an_unplugged_camera_is_reopened_and_frames_come_again(tmp_path, caplog):
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(10)])
    opened: list[Unplugged] = []

    def opener(*args):
        opened.append(Unplugged(path, dies=not opened))
        return opened[-1]

    with caplog.at_level("WARNING"), WebcamSource(opener=opener, timeout=5.0) as src:
        frames = [src.read() for _ in range(8)]
    assert all(f is not None for f in frames)
    assert src.reconnects >= 1 and len(opened) >= 2
    assert any("reopening" in r.message for r in caplog.records)
    indices = [f.index for f in frames if f is not None]
    assert indices == sorted(indices)
