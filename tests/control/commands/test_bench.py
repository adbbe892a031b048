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
