"""Video replay: container timestamps, sidecar timestamps, pacing, looping, bad files."""

from __future__ import annotations

import time

import numpy as np
import pytest

from fanfive.capture.errors import SourceUnavailable
from fanfive.capture.sources.base import open_source
from fanfive.capture.sources.probe import probe_source
from fanfive.capture.sources.video import VideoFileSource, timestamps_path

from video_files import decoded_index, write_video

IRREGULAR = [0.0, 0.033, 0.1, 0.12, 0.3, 0.31, 0.5, 0.533]


def test_timestamps_come_from_the_container_not_index_times_fps(tmp_path):
    path = write_video(tmp_path / "vfr.mp4", IRREGULAR)
    with open_source(str(path)) as src:
        frames = list(src)
    np.testing.assert_allclose([f.t for f in frames], IRREGULAR, atol=1e-6)
    assert [decoded_index(f.image) for f in frames] == list(range(len(IRREGULAR)))
    assert [f.index for f in frames] == list(range(len(IRREGULAR)))


def test_sidecar_timestamps_win(tmp_path):
    path = write_video(tmp_path / "rec.mp4", [i / 30 for i in range(4)])
    stamps = [10.0, 10.5, 10.51, 12.0]
    timestamps_path(path).write_text(
        "frame,t\n" + "".join(f"{i},{t}\n" for i, t in enumerate(stamps))
    )
    with VideoFileSource(path) as src:
        assert [f.t for f in src] == stamps


def test_start_end_and_loop_keep_time_increasing(tmp_path):
    path = write_video(tmp_path / "v.mp4", IRREGULAR)
    with VideoFileSource(path, start=0.1, end=0.35) as src:
        assert [round(f.t, 3) for f in src] == [0.1, 0.12, 0.3, 0.31]
    with VideoFileSource(path, loop=True) as src:
        it = iter(src)
        ts = [next(it).t for _ in range(2 * len(IRREGULAR) + 2)]
    assert np.all(np.diff(ts) > 0)
    period = IRREGULAR[-1] + IRREGULAR[-1] / (len(IRREGULAR) - 1)
    np.testing.assert_allclose(ts[len(IRREGULAR)], period, atol=1e-6)


def test_realtime_pacing_follows_the_media_clock(tmp_path):
    path = write_video(tmp_path / "v.mp4", [0.0, 0.05, 0.15, 0.2])
    wall = []
    with VideoFileSource(path, realtime=True) as src:
        for f in src:
            wall.append((time.monotonic(), f.t))
    elapsed = wall[-1][0] - wall[0][0]
    assert elapsed >= 0.2 - 0.005  # never early; lateness is the machine's, not the source's


def test_missing_and_corrupt_videos_are_named(tmp_path):
    with pytest.raises(SourceUnavailable, match="no such video file"):
        open_source(str(tmp_path / "missing.mp4"))
    bad = tmp_path / "corrupt.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 40)
    with pytest.raises(SourceUnavailable, match="not a readable video") as err:
        open_source(str(bad))
    assert str(bad) in str(err.value) and "\n" not in str(err.value)


def test_probe_says_how_many_frames_the_file_holds(tmp_path):
    path = write_video(tmp_path / "v.mp4", IRREGULAR)
    report = probe_source(str(path), frames=3)
    assert report.startswith(f"{path}: 3 of {len(IRREGULAR)} frames 64x48"), report
