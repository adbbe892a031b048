"""The live loop's plumbing: newest-frame hand-over, failure survival, loss-free recording."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from fanfive.capture.points import SixPoints
from fanfive.capture.sources.video import VideoFileSource
from fanfive.control.live.latest import LatestSlot
from fanfive.control.live.loop import LiveLoop
from fanfive.control.live.recorded import read_recording
from fanfive.control.live.recording import SessionRecorder

from video_files import decoded_index, write_video


@dataclass
class Result:
    points: SixPoints
    stage_seconds: dict[str, float] = field(default_factory=dict)


class SlowPipeline:
    """Stands in for track->IK->control: takes ``delay`` s, fails on chosen frames."""

    def __init__(self, delay: float, fail_on: set[int] = frozenset()) -> None:  # type: ignore[assignment]
        self.delay, self.fail_on, self.seen = delay, fail_on, []

    def process(self, frame, participants):
        index = decoded_index(frame.image)
        if index in self.fail_on:
            raise ValueError("bad frame")
        time.sleep(self.delay)
        self.seen.append(index)
        return Result(SixPoints.unseen(frame.t), {"track": self.delay})

    def reset(self) -> None:
        self.seen.clear()


def test_latest_slot_keeps_only_the_newest_and_counts_the_rest():
    slot: LatestSlot[int] = LatestSlot()
    for i in range(5):
        slot.put(i)
    assert slot.take() == 4 and slot.dropped == 4
    slot.close()
    assert slot.take() is None
    slot2: LatestSlot[int] = LatestSlot()
    threading.Timer(0.05, slot2.put, args=(7,)).start()
    assert slot2.take(timeout=2.0) == 7


class SlowReads:
    """A source whose every read takes ``read_s`` (a decoder on a starved machine); it records
    whether it was closed while a read was under way."""

    def __init__(self, read_s: float) -> None:
        from fanfive.capture.camera_model import CameraModel

        self.read_s, self.reading, self.closed_mid_read, self.closed = read_s, False, False, False
        self.camera, self.name, self.dropped = CameraModel.from_fov(64, 48, 1.0), "slow", 0

    def __iter__(self):
        from fanfive.capture.frame import Frame

        from video_files import frame_image

        for i in range(10**6):
            self.reading = True
            time.sleep(self.read_s)
            self.reading = False
            if self.closed:
                return
            yield Frame(frame_image(i), i * self.read_s, i, self.camera)

    def close(self) -> None:
        self.closed_mid_read |= self.reading
        self.closed = True


def test_stopping_waits_for_a_slow_read_instead_of_closing_the_source_under_it():
    source = SlowReads(read_s=1.2)
    loop = LiveLoop(source, SlowPipeline(0.0), seconds=1.5)  # type: ignore[arg-type]
    summary = loop.run()
    assert summary.frames_in >= 1
    assert source.closed and not source.closed_mid_read


def test_slow_pipeline_skips_stale_frames_and_survives_failures(tmp_path):
    n = 25
    video = write_video(tmp_path / "v.mp4", [i / 100 for i in range(n)])
    pipeline = SlowPipeline(delay=0.03, fail_on={3, 4})
    with VideoFileSource(video, realtime=True) as src:
        summary = LiveLoop(src, pipeline, status_interval=10).run()
    assert summary.frames_in == n
    assert summary.failed <= 2
    assert summary.frames_out + summary.dropped + summary.failed == n
    assert summary.dropped > 0  # a 30 ms stage on a 100 fps source must skip frames
    assert pipeline.seen == sorted(pipeline.seen)
    assert pipeline.seen[-1] == n - 1  # the last frame is always processed


def test_recording_keeps_every_captured_frame_bit_exact(tmp_path):
    times = [0.0, 0.02, 0.05, 0.09, 0.1, 0.2]
    video = write_video(tmp_path / "v.mp4", times)
    rec_dir = tmp_path / "rec"
    with VideoFileSource(video) as src:
        originals = [f.image.copy() for f in src]
    with VideoFileSource(video) as src:
        recorder = SessionRecorder(rec_dir, src.camera, "source = 'v.mp4'\n")
        LiveLoop(src, SlowPipeline(delay=0.0), recorder=recorder, status_interval=10).run()
    recording = read_recording(rec_dir)
    with VideoFileSource(recording.video) as replay:
        frames = list(replay)
    assert [f.t for f in frames] == times
    for f, original in zip(frames, originals, strict=True):
        assert np.array_equal(f.image, original)
    assert len(recording.processed_frames) >= 1
    assert np.all(np.diff(recording.processed_taken) > 0)


@pytest.mark.slow
def test_a_live_pipeline_has_its_per_frame_kernels_compiled_before_the_first_frame():
    """numba compiles the filter and IK kernels (seconds after installing) or loads them from its
    cache when the live pipeline is built, not on the first live frames: in a fresh process,
    after ``build_pipeline`` and before any frame, both kernels hold their compiled code."""
    script = (
        "from fanfive.capture.camera_model import CameraModel\n"
        "from fanfive.control.live.session import SessionSettings\n"
        "from fanfive.control.live.show import build_pipeline\n"
        "build_pipeline(SessionSettings(source='demo'), CameraModel.from_fov(1280, 720, 70.0))\n"
        "import sys\n"
        "ik = sys.modules.get('fanfive.pose.body.ik_frame')\n"
        "from fanfive.pose.filter import point_filter_frame as pf\n"
        "print(ik is not None and len(ik._solve.signatures), len(pf._update.signatures))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "1"], done.stdout
