"""The marker set file: what the tracker reads, what ``fanfive markers`` writes beside the
sheet, and the one line a bad file gets through the command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.control.commands.cli import main
from fanfive.pose.markers.marker_set import MarkerSet

GOOD = '[[marker]]\nid = 0\npoint = "head"\n'


def test_written_marker_set_reads_back_the_same_with_offsets_and_rotations(tmp_path) -> None:
    rotations = Rotation.from_euler("xyz", [[0, 0, 0], [10, 45, -30], [0, 90, 0]], degrees=True)
    ms = MarkerSet(
        "DICT_APRILTAG_36h11",
        np.array([5, 300, 12]),
        np.array([0, 3, 3]),
        np.array([0.08, 0.0625, 0.1]),
        np.array([[0, 0, 0], [0.0, 0.0, -0.12], [0.1, 0.0, 0.0]]),
        rotations.as_matrix(),
    )
    path = tmp_path / "markers.toml"
    path.write_text(ms.to_toml("a comment\nover two lines"))
    back = MarkerSet.load(path)
    assert back.same_markers(ms)
    np.testing.assert_allclose(back.rotations, rotations.as_matrix(), atol=1e-12)
    assert not back.same_markers(MarkerSet.default())


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    rc = main(["markers", *args])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (GOOD + '[[marker]]\nid = 0\npoint = "waist"\n', "marker 2: 'id' 0 is used twice"),
        ('dictionary = "DICT_9X9_50"\n' + GOOD, "'dictionary': unknown 'DICT_9X9_50'"),
        (GOOD + "size = 0\n", "marker 1: 'size' must be positive metres"),
        (GOOD + "size = -0.05\n", "marker 1: 'size' must be positive metres"),
        (GOOD + "size = nan\n", "marker 1: 'size' must be positive metres"),
        (GOOD + "size = inf\n", "marker 1: 'size' must be a finite number"),
        ("size = 0.0\n" + GOOD, "'size' must be positive metres"),
        ('[[marker]]\nid = 50\npoint = "head"\n', "marker 1: 'id' 50 must be 0..49"),
    ],
)
def test_bad_marker_set_is_one_line_naming_file_and_field_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "sheet.pdf"
    rc, err = _cli(capsys, "--out", str(out), "--markers", str(bad))
    assert rc == 2
    assert err.count("\n") == 1 and f"{bad}: {field}" in err, err
    assert not out.exists() and not out.with_suffix(".toml").exists()


def test_tracker_reads_the_same_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD + "size = 0\n")
    rc = main(["track", "synthetic", "--markers", str(bad), "--out", str(tmp_path / "p.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and f"{bad}: marker 1: 'size'" in err, err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--size", "0"], "--size"),
        (["--size", "0.5"], "does not fit on A4"),
        (["--ids", "1,2,3"], "--ids"),
        (["--ids", "0,1,2,3,4,99"], "--ids"),
        (["--dictionary", "DICT_7X7_9"], "--dictionary"),
        (["--markers", "x.toml", "--size", "0.1"], "--markers"),
        (["--dpi", "5"], "--dpi"),
    ],
)
def test_bad_options_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    out = tmp_path / ("m.png" if "--dpi" in args else "m.pdf")
    rc, err = _cli(capsys, "--out", str(out), *args)
    assert rc == 2 and err.count("\n") == 1 and needle in err, err


def test_an_other_markers_toml_is_never_silently_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "markers.pdf"
    mine = tmp_path / "markers.toml"
    mine.write_text("# my head cube\n" + GOOD)
    rc, err = _cli(capsys, "--out", str(out))
    assert rc == 2 and f"{mine}: exists" in err and "--force" in err
    assert mine.read_text() == "# my head cube\n" + GOOD and not out.exists()
    # The file's own markers: printed, and the file left as it was.
    rc, _ = _cli(capsys, "--out", str(out), "--markers", str(mine))
    assert rc == 0 and out.exists() and mine.read_text() == "# my head cube\n" + GOOD
    # Asked for: replaced.
    rc, _ = _cli(capsys, "--out", str(out), "--force")
    assert rc == 0 and MarkerSet.load(mine).same_markers(MarkerSet.default())
    # Written again with the same markers: kept, and said so.
    before = mine.stat().st_mtime_ns
    assert main(["markers", "--out", str(out)]) == 0
    assert "left as it was" in capsys.readouterr().out and mine.stat().st_mtime_ns == before


def test_the_readmes_marker_set_example_is_a_valid_file(tmp_path: Path) -> None:
    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text().splitlines()
    start = readme.index('    dictionary = "DICT_4X4_50"      # optional; this is the default')
    block = []
    for line in readme[start:]:
        if line and not line.startswith("    "):
            break
        block.append(line[4:])
    path = tmp_path / "markers.toml"
    path.write_text("\n".join(block))
    ms = MarkerSet.load(path)
    np.testing.assert_array_equal(ms.ids, [0, 1])
    np.testing.assert_allclose(ms.sizes, [0.08, 0.10])
    np.testing.assert_allclose(ms.offsets[0], [0.0, 0.0, -0.09])
