"""A show from an MJPEG webcam records the camera's own JPEGs unchanged and replays to the very
same points; a recording cut short says so; a frame without its JPEG in such a recording is
counted, never silently lost."""

from __future__ import annotations

import itertools
import logging
import os
import time

import av
import cv2
import numpy as np
import pytest

from fanfive.capture.frame import Frame
from fanfive.capture.jpeg import decode_jpeg
from fanfive.capture.points import SixPoints, read_points_csv
from fanfive.capture.sources.base import open_source
from fanfive.capture.sources.webcam import WebcamSource
from fanfive.control.live.loop import LiveLoop
from fanfive.control.live.recorded import RecordedVideo, read_recording
from fanfive.control.live.recording import SessionRecorder
from fanfive.control.live.session import SessionSettings
from fanfive.control.live.show import build_pipeline, replay_recording

SOURCE = "synthetic:seconds=3,fps=30,size=640x360,pitch=6,seed=5,script=session"


@pytest.fixture(scope="module")
def rendered() -> tuple[list[bytes], object]:
    """Three seconds of the synthetic performer as an MJPEG webcam would send them."""
    with open_source(SOURCE) as src:
        images = [f.image for f in itertools.islice(src, 90)]
        camera = src.camera
    quality = [cv2.IMWRITE_JPEG_QUALITY, 80]
    return [cv2.imencode(".jpg", im, quality)[1].tobytes() for im in images], camera


class MjpegCamera:
    """A V4L2 MJPEG camera stand-in: raw reads give each JPEG as a (1, N) row; every read
    waits until the show has taken the frame before (nothing is dropped, at any speed); once
    the show has taken the last one, ``at_end`` is called."""

    def __init__(self, jpegs: list[bytes]) -> None:
        self.jpegs, self.raw, self.served = jpegs, False, 0
        self.source: WebcamSource | None = None
        self.at_end = lambda: None

    def isOpened(self) -> bool:
        return True

    def set(self, prop, value) -> bool:
        self.raw = prop == cv2.CAP_PROP_CONVERT_RGB and not value
        return True

    def read(self):
        while self.served and (self.source is None or self.source.pending):
            os.sched_yield()  # the first frame is read as the source opens, the rest one by one
        if self.served >= len(self.jpegs):
            self.at_end()
            return False, None
        data = self.jpegs[self.served]
        self.served += 1
        return True, np.frombuffer(data, np.uint8)[None, :].copy()

    def release(self) -> None:
        pass


def _show(tmp_path, jpegs, camera):
    cam = MjpegCamera(jpegs)
    src = WebcamSource(camera=camera, opener=lambda *a: cam, timeout=5.0)
    cam.source = src
    settings = SessionSettings(source="webcam:0")
    rec = SessionRecorder(tmp_path / "rec", camera, settings.to_toml())
    pipeline = build_pipeline(settings, camera)
    loop = LiveLoop(src, pipeline, recorder=rec, seconds=60, status_interval=99)

    def at_end() -> None:  # the show stops once the recorder has the camera's last frame
        deadline = time.monotonic() + 30
        while rec.frames < len(jpegs) and time.monotonic() < deadline:
            time.sleep(0.01)
        loop.stop()

    cam.at_end = at_end
    loop.run()
    return rec


def test_the_cameras_jpegs_are_stored_unchanged_and_replay_gives_the_same_points(
    tmp_path, rendered
):
    jpegs, camera = rendered
    rec = _show(tmp_path, jpegs, camera)
    assert rec.written == len(jpegs) and rec.unrecorded == 0
    with av.open(str(rec.dir / "video.avi")) as video:
        stream = video.streams.video[0]
        assert stream.codec_context.name == "mjpeg"
        stored = [bytes(p) for p in video.demux(stream) if p.size]
    assert stored == jpegs  # byte for byte what the camera sent
    size = (rec.dir / "video.avi").stat().st_size
    assert size < 1.05 * sum(map(len, jpegs)) + 200_000  # the JPEGs and an AVI header, no more
    recording = read_recording(rec.dir)
    replay = replay_recording(rec.dir, tmp_path / "replay")
    assert replay.frames == len(recording.processed_frames) >= 10 and replay.video.complete
    live = read_points_csv(rec.dir / "points.csv")
    again = read_points_csv(tmp_path / "replay" / "points.csv")
    np.testing.assert_array_equal(again.t, live.t)
    np.testing.assert_array_equal(again.positions, live.positions)  # NaN where unseen, alike


def test_a_cut_mjpeg_recording_replays_the_whole_frames_and_says_it_is_cut(tmp_path, rendered):
    jpegs, camera = rendered
    rec = _show(tmp_path, jpegs[:40], camera)
    stored = rec.written  # 40, or fewer when a loaded machine's show skipped a frame
    video = rec.dir / "video.avi"
    os.truncate(video, video.stat().st_size * 6 // 10)
    recorded = RecordedVideo(read_recording(rec.dir), camera)
    frames = list(recorded.frames())
    assert 15 < len(frames) < stored
    for f in frames:
        assert f.encoded == jpegs[f.index]
        np.testing.assert_array_equal(f.image, decode_jpeg(jpegs[f.index]))
    assert recorded.check.cut and recorded.check.whole == len(frames)
    assert recorded.check.line().startswith(f"the video holds {len(frames)} of {stored}")


def test_a_frame_without_its_jpeg_in_an_mjpeg_recording_is_counted_not_lost(
    tmp_path, rendered, caplog
):
    jpegs, camera = rendered
    rec = SessionRecorder(tmp_path / "rec", camera, SessionSettings(source="x").to_toml())
    with caplog.at_level(logging.WARNING):
        for i, data in enumerate(jpegs[:6]):
            image = decode_jpeg(data)
            assert image is not None
            frame = Frame(image, i / 30, i, camera, None, None if i == 3 else data)
            number = rec.frame(frame, 100 + i / 30)
            if number is None:
                number = rec.taken(frame)
            rec.processed(number, frame.t, 100 + i / 30, SixPoints.unseen(frame.t), None)
        rec.close()
    assert rec.written == 5 and rec.unrecorded == 1
    said = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(said) == 1 and "t = 0.100 s is not recorded" in said[0], said
    recording = read_recording(rec.dir)
    assert recording.processed_frames.tolist() == [0, 1, 2, -1, 3, 4]  # -1: not recorded
    stored = [f.encoded for f in RecordedVideo(recording, camera).frames()]
    assert stored == [jpegs[i] for i in (0, 1, 2, 4, 5)]
