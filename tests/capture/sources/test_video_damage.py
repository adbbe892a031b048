"""A damaged video: decoding goes as far as it can, skips what does not decode, and says so in one
line naming the file and how many of its frames it gave; a whole video of any container says
nothing. The damage is bytes overwritten in the middle of a real file (FFmpeg then fails to
decode those frames, as on a broken download or disk)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.points import read_points_csv
from fanfive.capture.sources.video import DamagedVideo, VideoFileSource, timestamps_path
from fanfive.control.commands.cli import main
from fanfive.pose.model.joint_hints import read_joint_hints_csv

from video_files import decoded_index, write_video

CFR = [i / 30 for i in range(120)]
IRREGULAR = [0.0, 0.033, 0.1, 0.12, 0.3, 0.31, 0.5, 0.533]


def damaged_copy(video: Path, out: Path, start: float, stop: float | None = None) -> Path:
    """``video`` with the bytes from ``start`` to ``stop`` (fractions of its frame data, the mp4
    ``mdat`` box; ``stop`` None: to its end) overwritten with noise."""
    data = bytearray(video.read_bytes())
    first, last = data.find(b"mdat") + 4, data.find(b"moov") - 4
    assert 0 < first < last, "an mp4 with its frame data before its index"
    lo = first + int((last - first) * start)
    hi = last if stop is None else first + int((last - first) * stop)
    data[lo:hi] = np.random.default_rng(0).integers(0, 256, hi - lo, dtype=np.uint8).tobytes()
    out.write_bytes(bytes(data))
    return out


def stopped_video(tmp_path: Path) -> Path:
    """120 frames of which only the first 40 decode (the rest of the frame data is noise)."""
    whole = write_video(tmp_path / "whole.mp4", CFR)
    return damaged_copy(whole, tmp_path / "video.mp4", 1 / 3)


def test_decoding_that_stops_early_says_at_which_frame_of_how_many(tmp_path):
    video = stopped_video(tmp_path)
    with VideoFileSource(video) as src:
        assert src.frame_count == 120
        got = []
        with pytest.raises(DamagedVideo) as err:
            got.extend(src)
    assert [f.index for f in got] == list(range(40))
    assert [decoded_index(f.image) % 32 for f in got] == [i % 32 for i in range(40)]
    message = str(err.value)
    assert message.startswith(f"{video}: decoding stopped at frame 40 of 120"), message
    assert "damaged" in message and "\n" not in message
    assert (err.value.decoded, err.value.expected) == (40, 120)


def test_frames_that_do_not_decode_are_skipped_and_the_rest_keep_their_numbers(tmp_path):
    whole = write_video(tmp_path / "whole.mp4", CFR)
    video = damaged_copy(whole, tmp_path / "video.mp4", 0.5, 0.52)
    with VideoFileSource(video) as src:
        got = []
        with pytest.raises(DamagedVideo, match=r"frames do not decode \(damaged from frame") as err:
            got.extend(src)
    numbers = [f.index for f in got]
    assert len(got) < 120 and numbers[-1] == 119  # decoding resumed after the damage
    missing = sorted(set(range(120)) - set(numbers))
    assert f"{len(missing)} of 120 frames do not decode" in str(err.value)
    np.testing.assert_allclose([f.t for f in got], [CFR[n] for n in numbers], atol=6e-4)  # ms clock
    after = [f for f in got if f.index > missing[-1] + 1]  # past the frame decoded from damage
    assert [decoded_index(f.image) % 32 for f in after] == [f.index % 32 for f in after]
    assert src.dropped == len(missing)


def test_sidecar_rows_are_the_frames_the_file_should_hold(tmp_path):
    video = stopped_video(tmp_path)
    timestamps_path(video).write_text(
        "frame,t\n" + "".join(f"{i},{t}\n" for i, t in enumerate(CFR))
    )
    with VideoFileSource(video) as src, pytest.raises(DamagedVideo, match="frame 40 of 120"):
        list(src)
    with VideoFileSource(video, end=1.0) as src:  # the damage lies beyond the end asked for
        assert len(list(src)) == 30


@pytest.mark.parametrize("suffix", ["mp4", "avi", "mkv", "mov"])
@pytest.mark.parametrize("times", [CFR, IRREGULAR], ids=["constant", "variable"])
def test_a_whole_video_of_any_container_is_not_called_damaged(tmp_path, suffix, times):
    video = write_video(tmp_path / f"v.{suffix}", times)
    with VideoFileSource(video) as src:
        frames = list(src)
        count = src.frame_count
    assert len(frames) == len(times)
    assert count in (len(times), None)  # avi and mkv at a millisecond clock do not know it


def test_frame_count_of_a_pass_follows_start_end_and_loop(tmp_path):
    video = write_video(tmp_path / "v.mp4", CFR)
    assert VideoFileSource(video).frame_count == 120
    assert VideoFileSource(video, loop=True).frame_count is None
    assert VideoFileSource(video, start=1.0).frame_count is None  # not known without a sidecar
    timestamps_path(video).write_text(
        "frame,t\n" + "".join(f"{i},{t}\n" for i, t in enumerate(CFR))
    )
    assert VideoFileSource(video, start=1.0, end=2.0).frame_count == 30


@pytest.mark.slow
@pytest.mark.parametrize("method", ["markers", "model"])
def test_track_of_a_damaged_video_keeps_its_points_and_exits_2_saying_how_many(
    tmp_path, capsys, method
):
    video = stopped_video(tmp_path)
    camera = tmp_path / "camera.yaml"
    CameraModel.from_fov(64, 48, math.radians(60)).save(camera)
    out = tmp_path / "points.csv"
    argv = ["track", str(video), "--method", method, "--camera", str(camera), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "decoding stopped at frame 40 of 120" in err[0]
    assert f"{out} holds 40 of 120 frames" in err[0]
    assert len(read_points_csv(out)) == 40
    if method == "model":  # the joint hints of the very frames the points file keeps
        hints = read_joint_hints_csv(tmp_path / "points.joints.csv")
        np.testing.assert_array_equal(hints.t, read_points_csv(out).t)
        assert not (tmp_path / ".points.joints.partial.csv").exists()


def fanfive_stderr(*argv: str, cwd: Path) -> tuple[int, list[str]]:
    """Exit status and stderr lines of ``fanfive ARGV`` in a fresh process, as a user sees them
    (no OpenCV or FFmpeg log settings inherited)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_")}
    run = subprocess.run(
        [sys.executable, "-m", "fanfive.control", *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=120,
    )
    return run.returncode, run.stderr.strip().splitlines()


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["stopped", "middle"])
def test_ffmpegs_own_messages_never_show_only_fanfives_one_line(tmp_path, damage):
    if damage == "stopped":
        stopped_video(tmp_path)
    else:
        damaged_copy(write_video(tmp_path / "w.mp4", CFR), tmp_path / "video.mp4", 0.5, 0.52)
    CameraModel.from_fov(64, 48, math.radians(60)).save(tmp_path / "camera.yaml")
    for argv in (
        ("probe", "video.mp4", "--frames", "200"),
        ("track", "video.mp4", "--out", "p.csv"),
    ):
        status, err = fanfive_stderr(*argv, cwd=tmp_path)
        assert status == 2 and len(err) == 1, err
        assert err[0].startswith(f"fanfive {argv[0]}: error: video.mp4: "), err


def test_a_video_closed_by_its_consumer_mid_pass_ends_without_calling_itself_damaged(tmp_path):
    video = write_video(tmp_path / "v.mp4", [i / 30 for i in range(60)])
    src = VideoFileSource(video)
    frames = iter(src)
    taken = [next(frames) for _ in range(5)]
    src.close()
    assert list(frames) == []  # no DamagedVideo: nothing is wrong with the file
    assert [decoded_index(f.image) for f in taken] == list(range(5))
