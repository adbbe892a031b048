"""``fanfive solve --joints``: the joint hints ``track --method model`` writes beside its points
reach the IK: hints that say "not seen" change nothing, seen ones move the elbows toward them,
and a hints file of other samples is one line and exit 2."""

from __future__ import annotations

import numpy as np
import pytest

from fanfive.capture.points import read_points_csv
from fanfive.control.commands.cli import main
from fanfive.pose.body.bvh import read_bvh
from fanfive.pose.model.joint_hints import JointHints, JointHintsWriter


@pytest.fixture(scope="module")
def points(tmp_path_factory):
    """The synthetic performer's true six points (a session: A-pose, then the show)."""
    out = tmp_path_factory.mktemp("synth")
    args = ["-q", "synth", "--out", str(out), "--seconds", "6", "--fps", "20"]
    assert main([*args, "--size", "320x180", "--script", "session"]) == 0
    return out / "truth.csv"


def _hints(path, points_path, see: bool, t_shift: float = 0.0, rows: int | None = None):
    track = read_points_csv(points_path)
    writer = JointHintsWriter(path)
    for i, t in enumerate(track.t[:rows]):
        if see:  # an elbow hint 0.3 m out to the side of each hand: far from the arm's plane
            positions = np.full((8, 3), np.nan)
            conf = np.zeros(8)
            for k, hand in ((2, 1), (3, 2)):  # LeftLowerArm, RightLowerArm
                side = -1 if k == 2 else 1
                positions[k] = track.positions[i, hand] + [0.3 * side, 0.1, -0.2]
                conf[k] = 1.0
            writer.write(JointHints(t + t_shift, positions, conf))
        else:
            writer.write(JointHints.unseen(t + t_shift))
    writer.close()
    return path


def test_unseen_hints_change_nothing_and_seen_ones_reach_the_ik(points, tmp_path, capsys):
    base = ["-q", "solve", str(points), "--at-joints"]
    assert main([*base, "--out", str(tmp_path / "plain.bvh")]) == 0
    unseen = _hints(tmp_path / "unseen.csv", points, see=False)
    assert main([*base, "--out", str(tmp_path / "unseen.bvh"), "--joints", str(unseen)]) == 0
    assert "joint hints from" in capsys.readouterr().out
    plain = (tmp_path / "plain.bvh").read_text()
    assert (tmp_path / "unseen.bvh").read_text() == plain
    seen = _hints(tmp_path / "seen.csv", points, see=True)
    assert main([*base, "--out", str(tmp_path / "seen.bvh"), "--joints", str(seen)]) == 0
    assert (tmp_path / "seen.bvh").read_text() != plain
    assert read_bvh(tmp_path / "seen.bvh") is not None


def test_hints_of_other_samples_are_one_line_and_exit_2(points, tmp_path, capsys):
    shifted = _hints(tmp_path / "shifted.csv", points, see=False, t_shift=0.5)
    out = str(tmp_path / "x.bvh")
    assert main(["solve", str(points), "--out", out, "--joints", str(shifted)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "are not" in err[0] and "samples" in err[0], err
    short = _hints(tmp_path / "short.csv", points, see=False, rows=10)
    assert main(["solve", str(points), "--out", out, "--joints", str(short)]) == 2


def test_the_hints_beside_the_points_are_used_unless_told_not_to(points, tmp_path, capsys):
    """What track --method model leaves (points.csv and points.joints.csv side by side) is
    solved with its hints by default; --no-joints solves the points alone."""
    import shutil

    here = tmp_path / "points.csv"
    shutil.copy(points, here)
    _hints(tmp_path / "seen.csv", here, see=True)
    named = ["-q", "solve", str(here), "--at-joints", "--out", str(tmp_path / "named.bvh")]
    assert main([*named, "--joints", str(tmp_path / "seen.csv")]) == 0
    capsys.readouterr()
    alone = ["-q", "solve", str(here), "--at-joints", "--out", str(tmp_path / "alone.bvh")]
    assert main(alone) == 0
    assert "joint hints" not in capsys.readouterr().out
    shutil.move(tmp_path / "seen.csv", tmp_path / "points.joints.csv")
    default = ["-q", "solve", str(here), "--at-joints", "--out", str(tmp_path / "default.bvh")]
    assert main(default) == 0
    assert f"joint hints from {tmp_path / 'points.joints.csv'}" in capsys.readouterr().out
    assert (tmp_path / "default.bvh").read_text() == (tmp_path / "named.bvh").read_text()
    unhinted = ["-q", "solve", str(here), "--at-joints", "--out", str(tmp_path / "no.bvh")]
    assert main([*unhinted, "--no-joints"]) == 0
    assert (tmp_path / "no.bvh").read_text() == (tmp_path / "alone.bvh").read_text()


def test_the_points_kinds_offered_are_the_calibrations():
    from fanfive.control.commands import cli
    from fanfive.pose.body.marker_placement import POINT_KINDS

    assert cli.POINT_KINDS == POINT_KINDS
