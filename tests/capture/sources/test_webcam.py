"""The webcam grabber: a slow consumer only ever gets the newest frame; drops are counted; frame
indices count grabs; an unplugged camera is reopened. The cameras are stand-ins that serve a
video file's frames; no assertion depends on how fast anything runs."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

from fanfive.capture.errors import SourceUnavailable
from fanfive.capture.frame import Frame
from fanfive.capture.sources.webcam import WebcamSource

from video_files import decoded_index, write_video

WAIT_S = 30.0
"""How long a test waits for the grabber before failing (generous: only a hang takes it)."""


class GatedCamera:
    """A camera (the cv2.VideoCapture API) serving a video file's frames one at a time, only as
    many as the test has allowed (``allow``); ``unplug`` makes every later read fail.

    Records, on the monotonic clock, when each read began (``began``) and, for each frame
    served, when its read returned and the index decoded from its image (``served``)."""

    def __init__(self, path, allowed: int = 1) -> None:
        self.cap = cv2.VideoCapture(str(path))
        self._cond = threading.Condition()
        self._allowed, self._unplugged = allowed, False
        self.began: list[float] = []
        self.served: list[tuple[float, int]] = []

    def allow(self, n: int) -> None:
        with self._cond:
            self._allowed += n
            self._cond.notify_all()

    def unplug(self) -> None:
        with self._cond:
            self._unplugged = True
            self._cond.notify_all()

    def isOpened(self) -> bool:
        return self.cap.isOpened()

    def read(self):
        self.began.append(time.monotonic())
        with self._cond:
            self._cond.wait_for(lambda: self._allowed > 0 or self._unplugged, timeout=WAIT_S)
            if self._unplugged or self._allowed <= 0:
                return False, None
            self._allowed -= 1
        ok, image = self.cap.read()
        assert ok, "the test video ran out of frames"
        self.served.append((time.monotonic(), decoded_index(image)))
        return ok, image

    def set(self, prop, value):
        return True

    def release(self):
        self.cap.release()


def _wait_for_grabs(src: WebcamSource, n: int) -> None:
    """Wait until the grabber has grabbed ``n`` frames (it then waits on the gated camera)."""
    end = time.monotonic() + WAIT_S
    while src.grabbed < n:
        assert time.monotonic() < end, f"grabbed {src.grabbed} of {n} frames"
        time.sleep(0.001)


def _check_frames_against_camera(frames: list[Frame], cam: GatedCamera) -> None:
    """Each frame is the one the camera served at its index (the grab count), timestamped at its
    grab: after its read returned, before the next read began; so timestamps strictly increase."""
    for f in frames:
        assert decoded_index(f.image) == cam.served[f.index][1], f.index
        assert cam.served[f.index][0] <= f.t <= cam.began[f.index + 1], f.index
    assert all(b.t > a.t for a, b in itertools.pairwise(frames)), [f.t for f in frames]


def _check_accounting(src: WebcamSource, frames: list[Frame]) -> None:
    """After close: every frame grabbed was delivered, dropped or is still pending, and the gaps
    in the delivered indices (0 .. grabbed - 1) are exactly the dropped frames."""
    indices = [f.index for f in frames]
    assert indices == sorted(set(indices)), indices  # strictly increasing: no frame twice
    assert src.delivered == len(frames)
    assert src.delivered + src.dropped + src.pending == src.grabbed
    skipped = indices[0] + sum(b - a - 1 for a, b in itertools.pairwise(indices))
    skipped += src.grabbed - 1 - indices[-1] - src.pending  # grabbed after the last delivery
    assert skipped == src.dropped, (indices, src.grabbed, src.dropped, src.pending)


def test_slow_consumer_gets_only_the_newest_frame_and_drops_are_counted(tmp_path):
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(30)])
    cam = GatedCamera(path)
    src = WebcamSource(opener=lambda *a: cam, timeout=WAIT_S)
    # Frames the camera serves between two reads: 1 is a consumer keeping up, more a slow one.
    bursts = [1, 4, 2, 6, 1, 5]
    got: list[Frame] = []
    total = 1  # the frame grabbed when the source opened
    try:
        for burst in bursts:
            cam.allow(burst)
            total += burst
            _wait_for_grabs(src, total)
            frame = src.read()
            assert frame is not None
            # The newest frame grabbed, the one the camera served last; the stale ones were
            # dropped, not queued: nothing is left pending and the count says so.
            assert frame.index == src.grabbed - 1 == len(cam.served) - 1
            assert decoded_index(frame.image) == cam.served[-1][1]
            assert src.pending == 0
            assert src.dropped == src.grabbed - src.delivered
            got.append(frame)
    finally:
        cam.unplug()
        src.close()
    assert src.grabbed == 1 + sum(bursts)
    assert src.dropped == src.grabbed - len(bursts) > 0
    assert [f.index for f in got] == np.cumsum(bursts).tolist()  # each the newest of its burst
    _check_frames_against_camera(got, cam)
    _check_accounting(src, got)


def test_frame_index_counts_grabs_so_gaps_show_drops(tmp_path):
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(20)])
    cam = GatedCamera(path)
    src = WebcamSource(opener=lambda *a: cam, timeout=WAIT_S)
    try:
        a = src.read()  # the frame grabbed when the source opened
        assert a is not None and src.dropped == 0
        cam.allow(3)
        _wait_for_grabs(src, 4)
        b = src.read()
        assert b is not None
        cam.allow(1)
        _wait_for_grabs(src, 5)
        c = src.read()
        assert c is not None
    finally:
        cam.unplug()
        src.close()
    assert (a.index, b.index, c.index) == (0, 3, 4)  # the grab count, gaps where frames dropped
    assert src.dropped == (b.index - a.index - 1) + (c.index - b.index - 1) == 2
    assert a.t < b.t < c.t
    _check_frames_against_camera([a, b, c], cam)
    _check_accounting(src, [a, b, c])


def test_unopenable_device_is_a_named_error():
    with pytest.raises(SourceUnavailable, match="webcam:97"):
        WebcamSource(97)


class Unplugged:
    """A camera that is unplugged after three frames (``dies``), or the same camera once it is
    plugged in again, serving a video's frames from number ``skip`` on, looping. Records when it
    was opened, when it first failed (``died_at``) and, per frame served, the index decoded from
    its image."""

    def __init__(self, path, dies: bool, skip: int = 0) -> None:
        self.opened_at = time.monotonic()
        self.path, self.skip, self.reads, self.dies = path, skip, 0, dies
        self.cap = self._rewound()
        self.died_at: float | None = None
        self.served: list[int] = []

    def _rewound(self):
        cap = cv2.VideoCapture(str(self.path))
        for _ in range(self.skip):
            cap.read()
        return cap

    def isOpened(self) -> bool:
        return True

    def read(self):
        self.reads += 1
        if self.dies and self.reads > 3:
            if self.died_at is None:
                self.died_at = time.monotonic()
            return False, None
        time.sleep(0.001)  # not flat out
        ok, image = self.cap.read()
        if not ok:
            self.cap.release()
            self.cap = self._rewound()
            ok, image = self.cap.read()
        self.served.append(decoded_index(image))
        return ok, image

    def set(self, prop, value):
        return True

    def release(self):
        self.cap.release()


def test_an_unplugged_camera_is_reopened_and_frames_come_again(tmp_path, caplog):
    path = write_video(tmp_path / "cam.mp4", [i / 100 for i in range(20)])
    opened: list[Unplugged] = []
    plugged_in = threading.Event()  # the camera can be reopened only once the test says so

    def opener(*args):
        if opened:
            plugged_in.wait(WAIT_S)
        # Unplugged, it served frames 0, 1, 2; plugged in again, it serves 10 .. 19 (looping).
        opened.append(Unplugged(path, dies=not opened, skip=10 if opened else 0))
        return opened[-1]

    with caplog.at_level("WARNING"), WebcamSource(opener=opener, timeout=WAIT_S) as src:
        try:
            frames = [src.read()]  # the unplugged camera's (it cannot be reopened yet)
            plugged_in.set()
            frames += [src.read() for _ in range(7)]
        finally:
            plugged_in.set()
    assert all(f is not None for f in frames)
    got = [f for f in frames if f is not None]
    assert src.reconnects == 1 and len(opened) == 2
    assert any("reopening" in r.message for r in caplog.records)
    dead, back = opened
    # The unplugged camera's frames first, then the reopened one's; the grab count goes on.
    from_back = [decoded_index(f.image) >= 10 for f in got]
    assert from_back == sorted(from_back) and not from_back[0] and from_back[-1], from_back
    assert dead.served == [0, 1, 2]
    for f in got:
        assert decoded_index(f.image) == (dead.served + back.served)[f.index], f.index
    # Every frame of the reopened camera comes after the unplug.
    assert dead.died_at is not None and dead.died_at < back.opened_at
    assert all(f.t <= dead.died_at for f, b in zip(got, from_back, strict=True) if not b)
    assert all(f.t >= back.opened_at for f, b in zip(got, from_back, strict=True) if b)
    assert all(b.t > a.t for a, b in itertools.pairwise(got))
    _check_accounting(src, got)


@pytest.mark.slow
def test_a_missing_camera_is_fanfives_one_line_without_v4ls_warnings(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_")}
    run = subprocess.run(
        [sys.executable, "-m", "fanfive.control", "probe", "webcam:7"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    err = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(err) == 1, err
    assert err[0].startswith("fanfive probe: error: webcam:7: cannot open the camera"), err
