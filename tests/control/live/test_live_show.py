"""A whole live show on a synthetic source: outputs, SIGTERM mid-run, exact replay."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fanfive.capture.points import read_points_csv
from fanfive.capture.sources.video import VideoFileSource, read_timestamps
from fanfive.control.live.recording import read_recording
from fanfive.control.live.show import replay_recording

SOURCE = "synthetic:seconds=60,fps=30,size=640x360,pitch=6,seed=3,script=session"


def _rows(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.is_file() else 0


@pytest.mark.slow
def test_sigterm_mid_run_loses_nothing_and_replays_to_the_same_outputs(tmp_path):
    rec = tmp_path / "rec"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "fanfive.control", "-q", "live", SOURCE, "--crowd", "6",
         "--record", str(rec)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        # Past the 2 s calibration pose, so avatar copies are being written too.
        while _rows(rec / "avatars.csv") < 30 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    recording = read_recording(rec)
    stamps = read_timestamps(rec / "video.timestamps.csv")
    with VideoFileSource(recording.video) as video:
        decoded = [f.index for f in video]
    assert decoded == sorted(stamps) == list(range(len(stamps)))  # every captured frame is there
    assert len(recording.processed_frames) == _rows(rec / "points.csv") > 60
    replay = replay_recording(rec, tmp_path / "replay")
    assert replay.frames == len(recording.processed_frames)
    live_points = read_points_csv(rec / "points.csv")
    replay_points = read_points_csv(tmp_path / "replay" / "points.csv")
    np.testing.assert_array_equal(replay_points.t, live_points.t)
    np.testing.assert_array_equal(replay_points.positions, live_points.positions)
    assert (tmp_path / "replay" / "avatars.csv").read_text() == (rec / "avatars.csv").read_text()
    assert (tmp_path / "replay" / "events.csv").read_text() == (rec / "events.csv").read_text()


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
