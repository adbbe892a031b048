"""The recording of a live show: never overwritten, one time base, a full disk, an encoder that
falls behind, and replay of a video cut short."""

from __future__ import annotations

import errno
import io
import logging
import os
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import SixPoints, read_points_csv
from fanfive.capture.sources.video import VideoFileSource
from fanfive.control.live import recording
from fanfive.control.live.loop import LiveLoop
from fanfive.control.live.recorded import RecordedVideo, VideoCheck, read_recording
from fanfive.control.live.recording import (
    ENCODER_QUEUE_FRAMES,
    ENCODER_RESERVE_FRAMES,
    SessionRecorder,
)
from fanfive.control.live.recording_video import ENCODER_THREADS
from fanfive.control.participants.file import read_participants_csv
from fanfive.control.participants.table import INTERACTION_KINDS, ParticipantsSample

from video_files import decoded_index, write_video

CAMERA = CameraModel.from_fov(64, 48, 1.2)


def noisy_frame(i: int, t: float) -> Frame:
    """Frame ``i``: its mean grey level says ``i`` (see video_files), plus noise to encode."""
    rng = np.random.default_rng(i)
    image = np.clip(16 + 8 * i + rng.integers(-3, 4, (48, 64, 3)), 0, 255).astype(np.uint8)
    return Frame(image, t, i, CAMERA)


def test_a_directory_holding_a_recording_is_refused_and_nothing_in_it_is_overwritten(tmp_path):
    SessionRecorder(tmp_path / "new" / "rec", CAMERA, "").close()  # a directory not there yet
    (tmp_path / "empty").mkdir()
    first = SessionRecorder(tmp_path / "empty", CAMERA, "source = 'a'\n")  # an empty one
    first.frame(noisy_frame(0, 0.0), 10.0)
    first.close()
    before = {p.name: p.read_bytes() for p in (tmp_path / "empty").iterdir()}
    with pytest.raises(InputError) as refused:
        SessionRecorder(tmp_path / "empty", CAMERA, "source = 'b'\n")
    message = str(refused.value)
    assert message.startswith(f"--record {tmp_path / 'empty'}: already holds a recording")
    assert "choose a new directory" in message and "\n" not in message
    assert {p.name: p.read_bytes() for p in (tmp_path / "empty").iterdir()} == before


def test_live_refuses_a_recording_directory_in_one_line_before_opening_the_source(tmp_path, capsys):
    from fanfive.control.commands.cli import main

    SessionRecorder(tmp_path / "rec", CAMERA, "").close()
    assert main(["live", "webcam:99", "--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--record" in err[0] and str(tmp_path / "rec") in err[0]


def test_every_file_shares_the_frames_time_base(tmp_path):
    """The session clock runs 1000 s ahead of the frames' time: messages (before and after the
    first frame), the processed frames and the participants all land on the frames' time."""
    rec = SessionRecorder(tmp_path / "rec", CAMERA, "")
    rec.message(1000.5, "head", ["p1", 0.0, 1.6, 2.0])  # before the first frame: waits for it
    for i in range(3):
        rec.frame(noisy_frame(i, 0.5 + i / 10), 1001.0 + i / 10)
    rec.message(1001.25, "leave", ["p1"])
    one = ParticipantsSample(1001.2, ("p1",), [[0.0, 1.6, 2.0]], [[0.3, 1.0, 1.8]])
    rec.processed(1, 0.6, 1001.12, SixPoints.unseen(0.6), one)
    rec.close()
    d = tmp_path / "rec"
    assert (d / "clock.csv").read_text().splitlines() == ["session_clock,t", "1001.0,0.5"]
    messages = [line.split(",")[0] for line in (d / "messages.csv").read_text().splitlines()]
    assert [float(t) for t in messages[1:]] == pytest.approx([0.0, 0.75])
    r = read_recording(d)
    assert r.processed_frames.tolist() == [1] and r.processed_t.tolist() == [0.6]
    assert r.processed_taken == pytest.approx([0.62])
    assert [s.t for s in read_participants_csv(d / "participants.csv").samples] == [0.6]
    assert r.frame_times == {0: 0.5, 1: 0.6, 2: 0.7}


def test_the_participants_file_keeps_each_ones_interaction(tmp_path):
    """participants.csv of a recording carries each participant's choice (none: empty), as the
    participants file does, so a replay or fanfive highfive of it does what each one chose."""
    rec = SessionRecorder(tmp_path / "rec", CAMERA, "")
    rec.frame(noisy_frame(0, 0.5), 1000.5)
    two = ParticipantsSample(
        1000.5,
        ("p1", "p2"),
        [[0.0, 1.6, 2.0], [1.0, 1.6, 2.0]],
        [[0.3, 1.0, 1.8], [1.3, 1.0, 1.8]],
        interaction=np.array([INTERACTION_KINDS.index("head_pat"), -1], np.int8),
    )
    rec.processed(0, 0.5, 1000.5, SixPoints.unseen(0.5), two)
    rec.processed(None, 0.6, 1000.6, SixPoints.unseen(0.6), two.at(1000.6))
    rec.processed(None, 0.7, 1000.7, SixPoints.unseen(0.7), replace(two, interaction=None))
    rec.close()
    samples = read_participants_csv(tmp_path / "rec" / "participants.csv").samples
    choices = [None if s.interaction is None else s.interaction.tolist() for s in samples]
    assert choices == [[3, -1], [3, -1], None]


@dataclass
class Disk:
    """Files sharing ``free`` bytes: a write beyond them writes what fits, then fails as a full
    disk does. ``only``: the one file that counts (the others are written freely)."""

    free: int
    only: str
    full: int = 0

    def open(self, path: Path) -> io.RawIOBase:
        return _DiskFile(self if path.name == self.only else Disk(1 << 40, ""), path)


class _WrappedFile(io.RawIOBase):
    """A file the recorder writes through ``self.file``; subclasses change ``write``."""

    file: BinaryIO

    def seek(self, offset: int, whence: int = 0) -> int:
        return self.file.seek(offset, whence)

    def tell(self) -> int:
        return self.file.tell()

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def close(self) -> None:
        self.file.close()
        super().close()


class _DiskFile(_WrappedFile):
    def __init__(self, disk: Disk, path: Path) -> None:
        self.disk, self.file = disk, recording.create_new(path)

    def write(self, data) -> int:
        n = min(len(data), self.disk.free)
        if n:
            n = self.file.write(memoryview(data)[:n])
            self.disk.free -= n
        if n < len(data):
            self.disk.full += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return n


@dataclass
class Points:
    points: SixPoints
    stage_seconds: dict[str, float] = field(default_factory=dict)


class Unseen:
    def process(self, frame, participants):
        return Points(SixPoints.unseen(frame.t))

    def reset(self) -> None:
        pass


class Collect:
    def __init__(self) -> None:
        self.got: list[float] = []

    def send(self, result) -> None:
        self.got.append(result.points.t)

    def close(self) -> None:
        pass


class Frames:
    """A source of ``n`` noisy frames, each taken only once the recorder has written the one
    before it (so the disk fills at a known frame, whatever the machine's speed)."""

    name = "frames"
    camera = CAMERA

    def __init__(self, n: int) -> None:
        self.n = n
        self.recorder: SessionRecorder | None = None

    def __iter__(self):
        for i in range(self.n):
            # The encoder's two threads hold up to two frames before the first comes out.
            while self.recorder is not None and self.recorder.recording:
                if self.recorder.written >= i - ENCODER_THREADS:
                    break
                time.sleep(0.001)
            yield noisy_frame(i, i / 30)

    def close(self) -> None:
        pass


@pytest.mark.parametrize(
    ("full", "free"),
    [("video.avi", 80_000 + 20 * 6000), ("processed.csv", 500)],
)  # the AVI header is 70 kB, a frame about 6 kB; a row of processed.csv 40 bytes
def test_a_full_disk_stops_the_recording_once_and_the_show_goes_on(tmp_path, caplog, full, free):
    disk = Disk(free, only=full)
    source = Frames(60)
    rec = SessionRecorder(tmp_path / "rec", CAMERA, "", opener=disk.open)
    source.recorder = rec
    collect = Collect()
    with caplog.at_level(logging.WARNING):
        summary = LiveLoop(source, Unseen(), [collect], recorder=rec, status_interval=99).run()
    assert disk.full >= 1 and rec.stopped is not None and "No space left" in rec.stopped
    assert summary.frames_in == 60 and summary.failed == 0
    assert collect.got[-1] == pytest.approx(59 / 30)  # the network outputs went on to the end
    stops = [r.getMessage() for r in caplog.records if "recording stopped" in r.getMessage()]
    assert len(stops) == 1, stops
    assert 5 < rec.written < 60
    # Every file is valid up to the stop: whole rows, and the video holds every listed frame.
    for csv_file in (tmp_path / "rec").glob("*.csv"):
        assert csv_file.read_bytes().endswith(b"\n"), csv_file
    r = read_recording(tmp_path / "rec")
    assert sorted(r.frame_times) == list(range(rec.written))
    points = read_points_csv(tmp_path / "rec" / "points.csv")
    assert len(points) == len(r.processed_frames)
    video = RecordedVideo(r, CAMERA)
    frames = list(video.frames())
    assert (
        [f.index for f in frames]
        == list(range(rec.written))
        == [decoded_index(f.image) for f in frames]
    )
    assert video.check.whole == video.check.listed == rec.written


class SlowFile(_WrappedFile):
    """A file whose video writes take 25 ms (a disk far slower than the frames come)."""

    def __init__(self, path: Path) -> None:
        self.file, self.slow = recording.create_new(path), path.suffix == ".avi"

    def write(self, data) -> int:
        if self.slow:
            time.sleep(0.025)
        return self.file.write(data)


def test_frames_the_encoder_cannot_take_are_counted_and_logged_never_silently_lost(
    tmp_path, caplog
):
    rec = SessionRecorder(tmp_path / "rec", CAMERA, "", opener=SlowFile)
    with caplog.at_level(logging.WARNING):
        numbers = [rec.frame(noisy_frame(i, i / 100), 5.0 + i / 100) for i in range(40)]
    rec.processed(numbers[-1], 0.39, 5.4, SixPoints.unseen(0.39), None)
    rec.close()
    recorded = [n for n in numbers if n is not None]
    assert recorded == list(range(len(recorded)))
    assert len(recorded) >= ENCODER_QUEUE_FRAMES - ENCODER_RESERVE_FRAMES
    assert rec.unrecorded == 40 - len(recorded) > 0
    behind = [r for r in caplog.records if "encoder fell behind" in r.getMessage()]
    assert len(behind) == 1
    r = read_recording(tmp_path / "rec")
    assert sorted(r.frame_times) == recorded and rec.written == len(recorded)
    assert r.processed_frames.tolist() == [-1]  # processed, but not in the video


def test_an_encoder_behind_the_camera_records_the_frames_the_pipeline_takes_first(tmp_path):
    """The camera at 100 fps, an encoder at 40 fps, a pipeline taking every fourth frame:
    every frame it takes is recorded (so replay reproduces the show), in capture order."""
    rec = SessionRecorder(tmp_path / "rec", CAMERA, "", opener=SlowFile)
    numbers = []
    taken = []
    for i in range(40):
        frame = noisy_frame(i, i / 100)
        number = rec.frame(frame, 5.0 + i / 100)
        if i % 4 == 3:
            if number is None:
                number = rec.taken(frame)
            taken.append(number)
        numbers.append(number)
        time.sleep(0.01)
    rec.close()
    assert None not in taken
    recorded = [n for n in numbers if n is not None]
    assert recorded == list(range(len(recorded))) and rec.unrecorded == 40 - len(recorded) > 0
    r = read_recording(tmp_path / "rec")
    assert [r.frame_times[n] for n in taken] == [i / 100 for i in range(3, 40, 4)]


@pytest.mark.slow
def test_replay_of_a_video_cut_in_half_says_how_many_frames_it_replayed(tmp_path, capsys, caplog):
    from fanfive.control.commands.cli import main
    from fanfive.control.live.session import SessionSettings
    from fanfive.control.live.show import build_pipeline

    times = [i / 30 for i in range(40)]
    video_file = write_video(tmp_path / "v.mp4", times, 320, 180)
    with VideoFileSource(video_file, realtime=True) as src:
        settings = SessionSettings(source="v.mp4")
        rec = SessionRecorder(tmp_path / "rec", src.camera, settings.to_toml())
        pipeline = build_pipeline(settings, src.camera)
        LiveLoop(src, pipeline, recorder=rec, status_interval=99).run()
    processed = len(read_recording(tmp_path / "rec").processed_frames)
    video = tmp_path / "rec" / "video.avi"
    os.truncate(video, video.stat().st_size // 2)
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        status = main(["replay", str(tmp_path / "rec"), "--out", str(tmp_path / "out")])
    assert status == 0  # the outputs are right for the frames replayed; a warning says the rest
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1, warnings
    held = re.match(
        r"replay: the video holds (\d+) of 40 recorded frames; (\d+) at the end", warnings[0]
    )
    assert held is not None, warnings[0]
    assert 10 < int(held[1]) < 30 and int(held[1]) + int(held[2]) == 40
    replayed = len(read_points_csv(tmp_path / "out" / "points.csv"))
    assert 0 < replayed < processed
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"replayed {replayed} of {processed} processed frames"), out


@pytest.mark.parametrize(
    ("check", "line"),
    [
        (VideoCheck(240, 240), ""),
        (
            VideoCheck(240, 231, cut=True),
            "the video holds 231 of 240 recorded frames; 9 at the end are missing (the file "
            "ends partway through frame 231)",
        ),
        (
            VideoCheck(44, 44, unlisted=1),
            "the video holds 44 of 44 recorded frames; 1 whole frame after them is not in "
            "video.timestamps.csv (left out)",
        ),
        (
            VideoCheck(42, 42, cut=True),
            "the video holds 42 of 42 recorded frames; a frame after them is cut short (left out)",
        ),
        (
            VideoCheck(10, 4, damaged="frame 4 does not decode: Invalid data"),
            "the video holds 4 of 10 recorded frames; frame 4 does not decode: Invalid data; 6 "
            "from there are left out",
        ),
    ],
)
def test_replay_says_in_one_line_what_the_video_lacks_or_holds_beyond_its_list(check, line):
    assert check.line() == line and check.complete == (line == "")
