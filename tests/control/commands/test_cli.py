"""The command line: bad input is one line naming it with exit status 2; the demo runs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fanfive.capture.points import read_points_csv
from fanfive.control.commands.cli import main
from fanfive.fixtures import DEMO_RECORDING

DEMO = DEMO_RECORDING


def _one_line_error(capsys, argv: list[str], *needles: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if "error" in line]
    assert len(errors) == 1, err
    for needle in needles:
        assert needle in errors[0], errors[0]


def test_missing_video(capsys, tmp_path):
    missing = tmp_path / "nope.mp4"
    _one_line_error(capsys, ["track", str(missing), "--out", str(tmp_path / "p.csv")], str(missing))


def test_corrupt_video(capsys, tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all" * 100)
    _one_line_error(capsys, ["probe", str(bad)], str(bad), "not a readable video")


def test_malformed_camera_yaml(capsys, tmp_path):
    cam = tmp_path / "camera.yaml"
    cam.write_text("%YAML:1.0\nimage_width: 1280\nimage_height: 720\n")
    _one_line_error(
        capsys,
        ["track", str(DEMO / "video.mp4"), "--camera", str(cam), "--out", str(tmp_path / "p.csv")],
        str(cam),
        "camera_matrix",
    )


def test_points_file_missing_column(capsys, tmp_path):
    text = (DEMO / "truth.csv").read_text().splitlines()
    header = text[0].split(",")
    drop = header.index("waist_qz")
    bad = tmp_path / "points.csv"
    bad.write_text(
        "\n".join(",".join(v for i, v in enumerate(r.split(",")) if i != drop) for r in text[:20])
    )
    _one_line_error(capsys, ["solve", str(bad), "--out", str(tmp_path / "p.bvh")], "waist_qz")
    _one_line_error(
        capsys,
        ["highfive", "--performer", str(bad), "--crowd", "3", "--out", str(tmp_path / "h")],
        "waist_qz",
    )


def test_bad_option_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--nope"])
    assert exit_info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) <= 2  # usage line + the error


def test_python_dash_m_runs_the_cli():
    run = subprocess.run(
        [sys.executable, "-m", "fanfive.control", "--help"], capture_output=True, text=True
    )
    assert run.returncode == 0 and "demo" in run.stdout and "live" in run.stdout


@pytest.mark.slow
def test_demo_runs_the_whole_pipeline_and_scores_it_against_truth(tmp_path):
    from fanfive.control.commands.demo import run_demo

    out = tmp_path / "demo"
    summary = run_demo(out, DEMO, crowd=8, progress=False)
    for name in ("points.csv", "points_raw.csv", "annotated.mp4", "pose.bvh"):
        assert (out / name).stat().st_size > 0, name
    for name in ("avatars.csv", "events.csv", "highfive.png"):
        assert (out / "highfive" / name).stat().st_size > 0, name
    assert len(read_points_csv(out / "points.csv")) == summary.frames == 300
    # Raw markers at 2.5 m on this recording: a few millimetres (measured 1.5-1.7 mm median).
    assert (summary.raw.median < 0.005).all()
    assert (summary.raw.seen > 0.9).all()
    assert "fanfive demo: 300 frames" in summary.report()


def test_version_and_top_level_help_say_what_fanfive_is(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith("fanfive ")
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "high-fives" in out and "fanfive demo" in out and "``" not in out


def test_help_states_the_defaults(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["highfive", "--help"])
    highfive = " ".join(capsys.readouterr().out.split())
    assert "copy placement (default: in_front)" in highfive
    with pytest.raises(SystemExit):
        main(["live", "--help"])
    live = " ".join(capsys.readouterr().out.split())
    assert "where copies stand (default: booths)" in live
    assert "bare --vmc means 127.0.0.1:39539" in live


def test_a_bare_stream_option_takes_its_default_endpoint(monkeypatch) -> None:
    from fanfive.control.live import session, show
    from fanfive.control.outputs import avatar_copies, vmc, vmt, vrchat_osc
    from fanfive.control.participants import osc

    seen = {}

    def fake_show(settings):
        seen["settings"] = settings
        raise KeyboardInterrupt

    monkeypatch.setattr(show, "run_show", fake_show)
    assert main(["live", "synthetic", "--vmc", "--vrchat", "--vmt", "--avatars"]) == 130
    s = seen["settings"]
    ports = {name: s.endpoint(name).port for name in ("vmc", "vrchat", "vmt", "avatars")}
    assert ports == {
        "vmc": vmc.DEFAULT_VMC_PORT,
        "vrchat": vrchat_osc.DEFAULT_VRCHAT_PORT,
        "vmt": vmt.DEFAULT_VMT_PORT,
        "avatars": avatar_copies.DEFAULT_AVATARS_PORT,
    }
    assert session.DEFAULT_ENDPOINTS["listen"].endswith(f":{osc.DEFAULT_LISTEN_PORT}")
    assert main(["live", "synthetic", "--vmc", "127.0.0.1:7000"]) == 130
    assert seen["settings"].endpoint("vmc").port == 7000


def test_an_unexpected_exception_is_an_internal_error_not_a_traceback(
    monkeypatch, capsys, tmp_path
) -> None:
    from fanfive.capture.sources import probe
    from fanfive.control.commands import cli

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a fanfive bug")

    monkeypatch.setattr(probe, "probe_source", broken)
    monkeypatch.setattr(cli, "CRASH_DIR", tmp_path / "crashes")
    assert main(["probe", "synthetic"]) == cli.INTERNAL_ERROR == 70
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error (ZeroDivisionError: a fanfive bug" in err[0]
    (log,) = (tmp_path / "crashes").iterdir()
    assert str(log) in err[0] and "Traceback" in log.read_text()
