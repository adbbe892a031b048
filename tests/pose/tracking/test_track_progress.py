"""``fanfive track``'s progress bar: on stderr, with the total when the source knows how many
frames it has (a video file, a rendering), shown on a terminal and never with ``-q``."""

from __future__ import annotations

import fcntl
import logging
import os
import pty
import struct
import subprocess
import sys
import termios

import pytest

from fanfive.pose.tracking import markers
from fanfive.pose.tracking.markers import show_progress, track_markers

from video_files import write_video

SPEC = "synthetic:seconds=0.5,fps=10,size=320x180,script=idle"


def test_the_bar_counts_to_the_frames_a_rendering_will_give(tmp_path, capsys):
    track_markers(SPEC, tmp_path / "p.csv", progress=True)
    err = capsys.readouterr().err
    assert "track" in err and "/5 " in err, err


def test_the_bar_counts_to_the_frames_a_video_file_holds(tmp_path, capsys):
    video = write_video(tmp_path / "v.mp4", [i / 30 for i in range(8)])
    track_markers(str(video), tmp_path / "p.csv", progress=True)
    assert "/8 " in capsys.readouterr().err


def test_by_default_a_bar_only_on_a_terminal_and_not_when_quiet(monkeypatch, caplog):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    caplog.set_level(logging.INFO, logger=markers.__name__)
    assert show_progress(None)
    caplog.set_level(logging.WARNING, logger=markers.__name__)  # what -q sets
    assert not show_progress(None)
    caplog.set_level(logging.INFO, logger=markers.__name__)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert not show_progress(None)
    assert show_progress(True) and not show_progress(False)


def _stderr_on_a_terminal(*argv: str) -> str:
    """What ``fanfive ARGV`` writes to stderr when stderr is a terminal (a pseudo-terminal, 100
    columns: tqdm draws nothing on a terminal without a width)."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    with subprocess.Popen(
        [sys.executable, "-m", "fanfive.control", *argv],
        stdout=subprocess.DEVNULL,
        stderr=follower,
    ) as proc:
        os.close(follower)
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the terminal closed with the process
                break
            if not chunk:
                break
            chunks.append(chunk)
        assert proc.wait(timeout=120) == 0
    os.close(leader)
    return b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_the_command_line_shows_the_bar_on_a_terminal_and_not_with_q(tmp_path):
    out = str(tmp_path / "p.csv")
    assert "/5 " in _stderr_on_a_terminal("track", SPEC, "--out", out)
    assert "track" not in _stderr_on_a_terminal("-q", "track", SPEC, "--out", out)
