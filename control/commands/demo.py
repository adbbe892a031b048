"""``fanfive demo``: the whole pipeline on the bundled synthetic recording, scored against truth.

Stages, each writing into the output directory:

1. marker tracking of every frame: ``points_raw.csv`` (per-frame measurements) and
   ``points.csv`` (filtered), ``annotated.mp4``;
2. error of both against the recording's exact truth (per point, where the marker is visible);
3. body calibration and IK: ``pose.bvh``;
4. the high-five controller with a simulated crowd: ``highfive/avatars.csv``, ``events.csv``,
   ``highfive.png``;
5. the minimum-jerk step response of the default tracker.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import POINT_NAMES, PointsTrack, read_points_csv
from fanfive.capture.synthetic.recording import VISIBLE, read_visibility
from fanfive.control.controller.minimum_jerk import step_response
from fanfive.fixtures import DEMO_RECORDING
from fanfive.pose.body.solve import solve_points_to_bvh
from fanfive.pose.tracking.markers import track_markers

from .highfive import run_highfive


@dataclass(frozen=True)
class PointErrors:
    """Per point: median and 95th-percentile 3D error (metres) over the frames compared, and the
    fraction of visible frames that have a value."""

    median: np.ndarray
    p95: np.ndarray
    seen: np.ndarray


def point_errors(measured: PointsTrack, truth: PointsTrack, frames: np.ndarray) -> PointErrors:
    """Errors of ``measured`` against ``truth`` (same frames) over the (T, 6) mask ``frames``."""
    if len(measured) != len(truth):
        raise InputError(f"demo: {len(measured)} tracked frames but {len(truth)} truth frames")
    err = np.linalg.norm(measured.positions - truth.positions, axis=-1)
    med, p95, seen = (np.full(len(POINT_NAMES), np.nan) for _ in range(3))
    for j in range(len(POINT_NAMES)):
        e = err[frames[:, j], j]
        seen[j] = np.isfinite(e).mean() if e.size else np.nan
        e = e[np.isfinite(e)]
        if e.size:
            med[j], p95[j] = np.median(e), np.percentile(e, 95)
    return PointErrors(med, p95, seen)


@dataclass(frozen=True)
class DemoSummary:
    frames: int
    seconds: float
    track_ms: float
    raw: PointErrors
    filtered: PointErrors
    bridged: PointErrors
    bridged_frames: np.ndarray
    solve_line: str
    highfive_line: str
    step_settle_s: float
    step_overshoot: float
    out_dir: Path

    def report(self) -> str:
        lines = [
            f"fanfive demo: {self.frames} frames in {self.seconds:.1f} s "
            f"({self.frames / self.seconds:.1f} fps end to end; marker stage "
            f"{self.track_ms:.1f} ms/frame)",
            "error against truth, median / p95 mm: raw and filtered on the frames with a "
            "measurement; bridged: visible frames without one, filled by the filter",
        ]
        for j, name in enumerate(POINT_NAMES):
            r, f, b = self.raw, self.filtered, self.bridged
            lines.append(
                f"  {name:<11} raw {_mm(r.median[j])} / {_mm(r.p95[j])}  "
                f"filtered {_mm(f.median[j])} / {_mm(f.p95[j])}  "
                f"seen {100 * r.seen[j]:5.1f} %  bridged {self.bridged_frames[j]:3d} frames "
                f"{_mm(b.median[j])} / {_mm(b.p95[j])}"
            )
        lines += [
            f"IK: {self.solve_line}",
            f"high-five: {self.highfive_line}",
            f"minimum-jerk step 0.3 m: settles in {self.step_settle_s:.3f} s, overshoot "
            f"{100 * self.step_overshoot:.2f} %",
            f"outputs in {self.out_dir}",
        ]
        return "\n".join(lines)


def _mm(metres: float) -> str:
    """An error in millimetres, five wide; ``-`` where there was nothing to score."""
    return f"{1e3 * metres:5.1f}" if np.isfinite(metres) else "    -"


def run_demo(
    out_dir: str | Path = "fanfive-demo",
    recording: str | Path = DEMO_RECORDING,
    crowd: int = 40,
    progress: bool = True,
) -> DemoSummary:
    """Run every stage on ``recording`` (a ``fanfive synth`` directory) into ``out_dir``."""
    rec = Path(recording)
    for name in ("video.mp4", "camera.yaml", "truth.csv", "visibility.csv"):
        if not (rec / name).is_file():
            raise InputError(f"demo recording {rec}: missing {name} (give --recording DIR)")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create ({exc.strerror})") from None
    start = time.perf_counter()
    video, camera = str(rec / "video.mp4"), rec / "camera.yaml"
    # The recording is fanfive's own rendering: no encoding curve to undo.
    raw_run = track_markers(
        video, out / "points_raw.csv", camera=camera, raw=True, encoding_gamma=1.0
    )
    track_markers(
        video, out / "points.csv", camera=camera, annotated=out / "annotated.mp4",
        progress=progress, encoding_gamma=1.0,
    )  # fmt: skip
    truth = read_points_csv(rec / "truth.csv")
    visible = read_visibility(rec / "visibility.csv") >= VISIBLE
    raw_points = read_points_csv(out / "points_raw.csv")
    filtered_points = read_points_csv(out / "points.csv")
    # Raw and filtered on the same frames (where the marker was measured); the frames the filter
    # bridged (visible, no measurement, a predicted or held value) are scored on their own.
    measured = visible & np.all(np.isfinite(raw_points.positions), axis=-1)
    raw = point_errors(raw_points, truth, visible)
    filtered = point_errors(filtered_points, truth, measured)
    bridged = point_errors(filtered_points, truth, visible & ~measured)
    solved = solve_points_to_bvh(out / "points.csv", out / "pose.bvh")
    highfive = run_highfive(out / "points.csv", out / "highfive", crowd=crowd, progress=progress)
    settle, overshoot = step_response()
    return DemoSummary(
        raw_run.frames,
        time.perf_counter() - start,
        raw_run.ms_per_frame,
        raw,
        filtered,
        bridged,
        (visible & ~measured).sum(axis=0),
        solved.line(),
        highfive.line(),
        settle,
        overshoot,
        out,
    )
