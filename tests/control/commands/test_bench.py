"""``fanfive bench --quick``: every stage runs (a smoke test; no timing is asserted)."""

from __future__ import annotations

import json
import math

import pytest

from fanfive.control.commands import bench
from fanfive.control.commands.cli import main


@pytest.mark.slow
@pytest.mark.parametrize("stage", sorted(bench.STAGES))
def test_every_bench_stage_runs_quick_and_reports_its_rows(stage: str) -> None:
    rows = bench.run([stage], quick=True)
    assert rows and {r.stage for r in rows} <= {stage, "ratio"}
    for r in rows:
        # A measured time is a positive finite number of milliseconds, over at least one call.
        assert math.isfinite(r.ms) and r.ms > 0, r
        assert r.p95_ms >= 0 and r.calls >= 1, r


@pytest.mark.slow
def test_bench_json_and_unknown_stage_through_the_cli(capsys) -> None:
    assert main(["bench", "--quick", "--json", "ik"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["stage"] for r in rows} == {"ik"}
    assert main(["bench", "--quick", "nosuchstage"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown stage 'nosuchstage'" in err[0]


def test_a_repeated_pose_is_timed_from_the_latest_frame_handed_before_it_arrived() -> None:
    from fanfive.control.web.load import ClientRecord

    pose, other = b"pose", b"other"
    # the same pose at t = 0 and t = 4 (a looping source), another pose at t = 2
    sent = {0.0: (("web-0",), pose), 2.0: (("web-0",), other), 4.0: (("web-0",), pose)}
    captured = {0.0: 100.0, 2.0: 102.0, 4.0: 104.0}
    handed = {0.0: 100.02, 2.0: 102.02, 4.0: 104.02}
    record = ClientRecord("web-0", [100.05, 104.06, 102.03], [pose, pose, other])
    ms = bench._web_latency([record], sent, captured, handed, lambda joints: [joints])
    assert ms == pytest.approx([50.0, 60.0, 30.0])
    assert bench._web_latency([record], sent, handed, handed, lambda joints: [joints]) == (
        pytest.approx([30.0, 40.0, 10.0])
    )
