"""``fanfive bench scale``: a deployment of edges on this machine (:mod:`fanfive.control.edge.
scale`), as rows of the bench table.

Runs, each a broker, edges with simulated crowds and a replayed points file at 60 Hz:

1. idle: one edge, one participant: the broker hop with nothing else to do;
2. one edge of 25,000 alone: its whole frame, the controller's update, its CPU per frame and
   so the participants one core serves at 60 Hz; beside it the same update in this process,
   as ``fanfive bench controller`` times it (back to back, the crowd sampled beforehand, the
   performer standing still) and as the edge alone runs it (the same show replayed, the crowd
   behind booths, a frame every 1/60 s with the crowd sampled between: the caches hold other
   work's data when a frame starts), the edge's update a ratio of the latter;
3. the full show: 4 edges x 25,000 for 60 s: every frame received in order, the hop under
   that load (goal p95 <= 5 ms), the controller's update (wall time) and each edge's CPU per
   frame against (2), the fraction of frames each edge ran (it skips to the newest when it
   falls behind);
4. the largest crowd per edge that keeps up (4 edges, every edge runs >= 95 % of the frames
   and the hop p95 <= 5 ms), trying 10,000, 5,000, 2,500, 1,000, 500, 250 and 100 for 20 s
   each.

``--quick``: 2 edges x 200 for 4 s, no search. The rows' case text carries the counts.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.fixtures import DEMO_RECORDING

from .bench import BenchRow, controller_frames, paced_controller_ms, row, with_ratio

if TYPE_CHECKING:
    from fanfive.capture.points import SixPoints
    from fanfive.control.edge.scale import DeploymentRun
    from fanfive.pose.body.skeleton import SkeletonPose

Run = Callable[[int, int, float], "DeploymentRun"]

FULL = (4, 25_000, 60.0)
QUICK = (2, 200, 4.0)
KEEPS_UP = 0.95
HOP_GOAL_MS = 5.0
IN_PROCESS_CALLS = 100
"""Updates timed in this process (``fanfive bench controller``'s count)."""
SEARCH = (10_000, 5_000, 2_500, 1_000, 500, 250, 100)
RATE_HZ = 60.0


def scale_rows(quick: bool) -> list[BenchRow]:
    from fanfive.control.edge.scale import run_deployment

    points = DEMO_RECORDING / "truth.csv"

    def run(edges: int, crowd: int, seconds: float) -> DeploymentRun:
        return run_deployment(edges, crowd, seconds, points, RATE_HZ)

    rows: list[BenchRow] = []
    try:
        _measure(run, points, quick, rows)
    except InputError as exc:  # a run that could not finish (edges not seated in time ...)
        rows.append(BenchRow("scale", f"NOT COMPLETED: {exc}", float("nan"), float("nan"), 0))
    return rows


def _measure(run: Run, points: Path, quick: bool, rows: list[BenchRow]) -> None:
    """The runs of the module docstring, appending each one's rows as it ends."""

    idle = run(1, 1, 2.0 if quick else 10.0)
    s = idle.summaries[0]
    rows += [BenchRow("scale", "hop idle: 1 edge, 1 participant", s["hop_p50_ms"],
                     s["hop_p95_ms"], idle.published, goal="< 1 ms")]  # fmt: skip
    edges, crowd, seconds = QUICK if quick else FULL
    calls = IN_PROCESS_CALLS // 5 if quick else IN_PROCESS_CALLS
    in_process = row("scale", f"controller update N={crowd} in this process (as bench "
                     "controller)", controller_frames(crowd, calls), calls)  # fmt: skip
    paced = _as_the_edge_runs_it(points, crowd, round(seconds / 3 * RATE_HZ))
    in_process_paced = with_ratio(
        BenchRow("scale", f"the same as the edge alone runs it: the show replayed, booths, "
                 f"paced at {RATE_HZ:g} Hz, the crowd sampled between frames",
                 float(np.median(paced)), float(np.percentile(paced, 95)), len(paced)),
        in_process,
    )  # fmt: skip
    alone = run(1, crowd, seconds / 3)
    a = alone.summaries[0]
    cpu_ms = _cpu_per_frame_ms(a)
    per_core = crowd * 1e3 / (RATE_HZ * cpu_ms)
    control_alone = BenchRow(
        "scale", f"edge alone N={crowd}: controller update", a["control_p50_ms"],
        a["control_p95_ms"], a["processed"],
    )  # fmt: skip
    rows += [in_process, in_process_paced]
    cpu_alone = BenchRow("scale", f"edge alone N={crowd}: CPU per frame = {per_core:,.0f} "
                         f"participants per core at {RATE_HZ:g} Hz", cpu_ms, cpu_ms,
                         a["processed"])  # fmt: skip
    rows += [
        BenchRow("scale", f"edge alone N={crowd}: whole frame ({alone.kept_up:.0%} of frames run)",
                 a["frame_p50_ms"], a["frame_p95_ms"], a["processed"]),
        with_ratio(control_alone, in_process_paced, "~1 (as in one process, paced)"),
        cpu_alone,
    ]  # fmt: skip
    full = run(edges, crowd, seconds)
    rows += _show_rows(full, control_alone, cpu_alone)
    if not quick:
        rows.append(_largest(run, edges))


def _as_the_edge_runs_it(points: Path, crowd: int, calls: int) -> list[float]:
    """The controller's update (wall ms) in this process on what an edge alone gets: ``points``
    replayed as the publisher sends it (its calibration's skeleton, its pose), a crowd of
    ``crowd`` standing behind the stage's first booths, a frame every 1 / :data:`RATE_HZ` s."""
    from fanfive.control.controller.copies_controller import CopiesController
    from fanfive.control.controller.placement import BoothPlacement
    from fanfive.control.crowd.simulated import SimulatedCrowd
    from fanfive.control.edge.booths import DEFAULT_BOOTH_SPACING_M, DEFAULT_BOOTHS, BoothLayout
    from fanfive.control.edge.replay import PointsReplay

    replay = PointsReplay(points, RATE_HZ)
    slots = BoothLayout(DEFAULT_BOOTHS, DEFAULT_BOOTH_SPACING_M).slots()[:crowd]
    controller = CopiesController(BoothPlacement(slots), replay.solved.calibration.skeleton)

    def performer_at(t: float) -> tuple[SixPoints, SkeletonPose | None]:
        frame = replay.frame(t)
        return frame.points, frame.pose

    return paced_controller_ms(
        controller, SimulatedCrowd(crowd, booths=slots), performer_at, calls, RATE_HZ
    )


def _cpu_per_frame_ms(summary: dict[str, float]) -> float:
    """An edge's CPU time (every thread) per frame it ran, milliseconds."""
    ran = summary["processed"] + summary["held"]
    return 1e3 * summary["cpu_s"] / ran if ran else float("nan")


def _show_rows(r: DeploymentRun, control_alone: BenchRow, cpu_alone: BenchRow) -> list[BenchRow]:
    """The full show's rows: the hop; the controller's update against the edge alone's as wall
    time (on shared cores it includes the other edges' turns) and each edge's CPU per frame
    against the edge alone's (what the work itself cost)."""
    name = f"{r.edges} edges x {r.crowd}, {r.seconds:g} s"
    got = "yes" if r.all_received else "NO"
    worst = max(r.summaries, key=lambda s: s["control_p50_ms"])
    costliest = max(r.summaries, key=_cpu_per_frame_ms)
    cpu_ms = _cpu_per_frame_ms(costliest)
    return [
        BenchRow("scale", f"{name}: hop, worst edge (every frame received in order: {got}; run "
                 f"{r.wall_s:.0f} s incl. seating {r.seat_s:.0f} s, load {r.load:.1f})",
                 r.worst("hop_p50_ms"), r.worst("hop_p95_ms"), r.published,
                 goal=f"p95 <= {HOP_GOAL_MS:g} ms"),
        with_ratio(BenchRow("scale", f"{name}: controller update, worst edge ({r.kept_up:.0%} of "
                            "frames run by the slowest edge)", worst["control_p50_ms"],
                            worst["control_p95_ms"], worst["processed"]),
                   control_alone, "~1 (as alone)"),
        with_ratio(BenchRow("scale", f"{name}: CPU per frame, worst edge", cpu_ms, cpu_ms,
                            costliest["processed"]), cpu_alone, "~1 (as alone)"),
        BenchRow("scale", f"{name}: whole frame, worst edge", r.worst("frame_p50_ms"),
                 r.worst("frame_p95_ms"), worst["processed"]),
    ]  # fmt: skip


def _largest(run: Run, edges: int) -> BenchRow:
    for crowd in SEARCH:
        r = run(edges, crowd, 20.0)
        hop = r.worst("hop_p95_ms")
        if r.all_received and r.kept_up >= KEEPS_UP and hop <= HOP_GOAL_MS:
            what = f"{edges} edges x {crowd}"
            break
    else:
        what = f"none of {edges} edges x {SEARCH[-1]} or more; last"
    return BenchRow(
        "scale",
        f"largest keeping up: {what} ({r.kept_up:.0%} of frames run, hop p95 {hop:.1f} ms)",
        r.worst("frame_p50_ms"),
        r.worst("frame_p95_ms"),
        r.published,
    )
