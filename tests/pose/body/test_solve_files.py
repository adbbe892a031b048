"""``fanfive solve`` writes its BVH into a new folder, refuses a folder as the file, and leaves
no half-written BVH behind."""

from __future__ import annotations

import numpy as np

from fanfive.capture.points import write_points_csv
from fanfive.capture.synthetic.performer import Performer
from fanfive.control.commands.cli import main


def _points(tmp_path):
    path = tmp_path / "points.csv"
    write_points_csv(path, Performer("session").truth(np.arange(0.0, 3.0, 1 / 30)))
    return path


def test_solve_into_a_new_folder(tmp_path, capsys) -> None:
    out = tmp_path / "new" / "pose.bvh"
    assert main(["solve", str(_points(tmp_path)), "--out", str(out)]) == 0
    assert out.read_text().startswith("HIERARCHY")
    assert not list(out.parent.glob(".*partial*"))


def test_solve_to_a_folder_is_one_line(tmp_path, capsys) -> None:
    assert main(["solve", str(_points(tmp_path)), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a folder" in err[0]


def test_a_failing_write_leaves_no_bvh(tmp_path, capsys, monkeypatch) -> None:
    from fanfive.pose.body import solve

    def broken(path, *args):
        path.write_text("HIERARCHY\nhalf")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(solve, "write_bvh", broken)
    out = tmp_path / "pose.bvh"
    assert main(["solve", str(_points(tmp_path)), "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".*partial*"))
