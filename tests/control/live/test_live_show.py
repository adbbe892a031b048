"""A whole live show on a synthetic source: start-up lines, SIGTERM and SIGKILL mid-run, exact
replay, ``fanfive highfive`` on the recording."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import av
import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.points import read_points_csv
from fanfive.capture.sources.video import VideoFileSource, read_timestamps
from fanfive.control.live.recorded import RecordedVideo, read_recording
from fanfive.control.live.show import replay_recording
from fanfive.pose.body.solve import CALIBRATION_SECONDS

SOURCE = "synthetic:seconds=60,fps=30,size=640x360,pitch=6,seed=3,script=session"


def _rows(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.is_file() else 0


def _record_show(
    rec: Path, until: Callable[[], bool], stop: signal.Signals, source: str = SOURCE
) -> tuple[subprocess.Popen[str], float]:
    """Run ``fanfive live source --crowd 6 --record rec`` until ``until()``, then send it
    ``stop``; the process and the session clock (``time.monotonic``) at the signal."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "fanfive.control", "-q", "live", source, "--crowd", "6",
         "--record", str(rec)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while not until() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.05)
        signalled = time.monotonic()
        proc.send_signal(stop)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, signalled


@pytest.fixture(scope="module")
def stopped_show(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recorded show with a simulated crowd of 6, stopped by SIGTERM once avatar copies are
    being written (past the 2 s calibration pose)."""
    rec = tmp_path_factory.mktemp("show") / "rec"
    proc, _ = _record_show(rec, lambda: _rows(rec / "avatars.csv") >= 30, signal.SIGTERM)
    assert proc.returncode == 0
    return rec


@pytest.mark.slow
def test_sigterm_mid_run_loses_nothing_and_replays_to_the_same_outputs(stopped_show, tmp_path):
    rec = stopped_show
    recording = read_recording(rec)
    stamps = read_timestamps(rec / "video.timestamps.csv")
    with VideoFileSource(recording.video) as video:
        decoded = [f.index for f in video]
    assert decoded == sorted(stamps) == list(range(len(stamps)))  # every captured frame is there
    assert len(recording.processed_frames) == _rows(rec / "points.csv")
    # The show ran past its calibration (copies were written); how many frames that took
    # depends on how many a loaded machine skipped, so its span is checked, not a count.
    assert recording.processed_t[-1] - recording.processed_t[0] > CALIBRATION_SECONDS
    replay = replay_recording(rec, tmp_path / "replay")
    assert replay.frames == len(recording.processed_frames)
    live_points = read_points_csv(rec / "points.csv")
    replay_points = read_points_csv(tmp_path / "replay" / "points.csv")
    np.testing.assert_array_equal(replay_points.t, live_points.t)
    np.testing.assert_array_equal(replay_points.positions, live_points.positions)
    assert (tmp_path / "replay" / "avatars.csv").read_text() == (rec / "avatars.csv").read_text()
    assert (tmp_path / "replay" / "events.csv").read_text() == (rec / "events.csv").read_text()


@pytest.mark.slow
def test_highfive_on_a_recording_finds_the_crowd_it_recorded(stopped_show, tmp_path, capsys):
    """points.csv and participants.csv of a recording share the frames' time base."""
    from fanfive.control.commands.cli import main

    rec = stopped_show
    args = ["--performer", str(rec / "points.csv"), "--participants", str(rec / "participants.csv")]
    assert main(["-q", "highfive", *args, "--out", str(tmp_path / "hf")]) == 0
    assert "6 participants (at most 6 at once)" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("coding", ["", ",mjpeg=85"], ids=["huffyuv", "camera-jpeg"])
def test_sigkill_loses_at_most_a_second_and_replay_reconciles_the_rest(tmp_path, caplog, coding):
    rec = tmp_path / "rec"
    source = "synthetic:seconds=60,fps=30,size=320x180,seed=3,script=session" + coding
    proc, killed = _record_show(
        rec, lambda: _rows(rec / "video.timestamps.csv") >= 60, signal.SIGKILL, source
    )
    assert proc.returncode == -signal.SIGKILL
    with av.open(str(rec / "video.avi")) as stored:  # the camera's JPEGs, else HuffYUV
        assert stored.streams.video[0].codec_context.name == ("mjpeg" if coding else "ffvhuff")
    session_clock, t0 = map(float, (rec / "clock.csv").read_text().splitlines()[1].split(","))
    recording = read_recording(rec)
    video = RecordedVideo(recording, CameraModel.load(rec / "camera.yaml"))
    frames = [f.t for f in video.frames()]
    assert len(frames) >= 60
    # The newest frame captured before the kill: at the kill on the frames' time base, less
    # how late the source delivered then (a loaded machine renders slower than real time),
    # measured by the last frame the pipeline took; and never before that frame.
    late = recording.processed_taken[-1] - recording.processed_t[-1]
    newest = max(killed - (session_clock - t0) - late, recording.processed_t[-1])
    assert newest - frames[-1] <= 1.0
    with caplog.at_level(logging.WARNING):
        replay = replay_recording(rec, tmp_path / "replay")
    in_video = int(np.isin(recording.processed_frames, np.arange(len(frames))).sum())
    assert replay.frames == in_video == _rows(tmp_path / "replay" / "points.csv") > 30
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("replay:")]
    assert said == ([] if video.check.complete else [f"replay: {video.check.line()}"])


def test_a_show_says_what_it_opened_and_what_to_do_before_the_kernels_load(
    tmp_path, caplog, monkeypatch
):
    from types import SimpleNamespace

    from fanfive.control.live import show
    from fanfive.control.live.loop import LiveSummary
    from fanfive.control.live.session import SessionSettings

    before_pipeline: list[str] = []

    def build_pipeline(*args, **kwargs):
        before_pipeline.extend(r.getMessage() for r in caplog.records)
        return SimpleNamespace(on_calibrated=None, frozen=False, calibration=None)

    class Loop:
        def __init__(self, *args, recorder=None, **kwargs) -> None:
            self.recorder = recorder

        def run(self) -> LiveSummary:
            self.recorder.close()
            return LiveSummary()

    monkeypatch.setattr(show, "build_pipeline", build_pipeline)
    monkeypatch.setattr(show, "LiveLoop", Loop)
    rec = tmp_path / "rec"
    settings = SessionSettings(
        source="synthetic:seconds=1,fps=60,size=320x180",
        crowd=2,
        vmc="127.0.0.1:39539",
        vmt="127.0.0.1:39570",
        record=str(rec),
    )
    with caplog.at_level(logging.INFO, logger="fanfive.control.live.show"):
        show.run_show(settings)
    assert before_pipeline == [
        "source: synthetic:seconds=1,fps=60,size=320x180, 320x180, 60 fps",
        "outputs: VMC to 127.0.0.1:39539, VMT to 127.0.0.1:39570",
        "participants: a simulated crowd of 2",
        f"recording into {rec}, lossless: up to 0.3 GB a minute at 320x180 60 fps",
        "preparing the filter and IK kernels (compiled on the first run, about 10 s)",
    ]
    said = [r.getMessage() for r in caplog.records if r.name == "fanfive.control.live.show"]
    assert said[len(before_pipeline) :] == [
        "hold a T-pose, an A-pose or arms down for 2 s to calibrate (or move: calibrated "
        "from the motion in 10 s)",
        "Ctrl-C to stop",
    ]


@pytest.mark.slow
def test_bad_session_file_is_one_line_error(tmp_path):
    bad = tmp_path / "session.toml"
    bad.write_text('source = "synthetic"\nvmc = "localhost:notaport"\n')
    run = subprocess.run(
        [sys.executable, "-m", "fanfive.control", "live", "--config", str(bad)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "vmc" in lines[0] and str(bad) in lines[0]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("sorce = 'webcam:0'\n", "sorce"),
        ("seconds = 'ten'\n", "seconds"),
        ("crowd = -1\n", "crowd"),
        ("encoding_gamma = 9.0\n", "encoding_gamma"),
    ],
)
def test_session_file_errors_name_the_key(tmp_path, text, key):
    from fanfive.capture.errors import InputError
    from fanfive.control.live.session import load_settings

    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=key):
        load_settings(path)


def test_command_line_overrides_the_session_file(tmp_path):
    from fanfive.control.live.session import load_settings, merge

    path = tmp_path / "s.toml"
    path.write_text('source = "webcam:0"\ncamera = "cam.yaml"\nvmc = "127.0.0.1:39539"\n')
    s = merge(load_settings(path), {"source": "synthetic", "vmc": None, "crowd": 3})
    assert s.source == "synthetic" and s.crowd == 3
    assert s.vmc == "127.0.0.1:39539"
    assert s.camera == str(tmp_path / "cam.yaml")
