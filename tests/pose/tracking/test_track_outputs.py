"""``fanfive track``'s outputs: missing folders are made; a path that cannot be written is one
line naming the option and the reason, before any frame is processed."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import SixPoints, read_points_csv
from fanfive.control.commands.cli import main
from fanfive.pose.tracking.markers import run_tracking

SPEC = "synthetic:seconds=0.2,fps=10,size=320x180,script=idle"


def test_missing_folders_of_out_and_annotated_are_made(tmp_path, capsys):
    out, video = tmp_path / "new" / "dir" / "p.csv", tmp_path / "other" / "a.mp4"
    assert main(["track", SPEC, "--out", str(out), "--annotated", str(video)]) == 0, (
        capsys.readouterr().err
    )
    assert len(read_points_csv(out)) == 2
    assert video.stat().st_size > 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["p.csv"]  # no partial file left


def _blockers(tmp_path: Path) -> list[tuple[str, Path, str]]:
    (tmp_path / "a_file").write_text("in the way")
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "folder.mp4").mkdir()
    return [
        ("--out", tmp_path / "a_folder", "is a folder"),
        ("--out", tmp_path / "a_file" / "p.csv", "is a file, not a folder"),
        ("--annotated", tmp_path / "folder.mp4", "is a folder"),
        ("--annotated", tmp_path / "a_file" / "a.mp4", "is a file, not a folder"),
    ]


def test_an_output_that_cannot_be_written_is_one_line_before_any_frame(tmp_path):
    measured: list[float] = []

    def measure(frame: Frame) -> SixPoints:
        measured.append(frame.t)
        raise AssertionError("a frame was processed")

    for option, path, reason in _blockers(tmp_path):
        out = path if option == "--out" else tmp_path / "p.csv"
        annotated = path if option == "--annotated" else None
        with pytest.raises(InputError) as err:
            run_tracking(SPEC, out, measure, lambda f: f.image, annotated=annotated)
        message = str(err.value)
        assert message.startswith(option) and reason in message and "\n" not in message, message
    assert measured == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_folder_without_write_permission_gives_the_os_reason(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    assert main(["track", SPEC, "--out", str(locked / "p.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "Permission denied" in err[0], err
