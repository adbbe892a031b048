"""The marker stage on the seeded webcam family (:mod:`fanfive.capture.synthetic.family`),
beside bare OpenCV and the AprilTag 3 library, with bootstrap confidence intervals.

Every clip is measured by every method on the same decoded frames, in the same process:

* ``fanfive``: :class:`~fanfive.pose.markers.detection.MarkerTracker` with a webcam's encoding
  curve (``encoding_gamma=WEBCAM_GAMMA``, 2.1) and its blur-aware pose, over the clip's frames
  in order (its temporal state reset per clip), raw per-frame output;
* ``fanfive-filtered``: that raw output through the ``markers`` preset of
  :class:`~fanfive.pose.filter.point_filter.PointFilter` (reset per clip), what ``fanfive
  track`` writes by default, scored on the frames where the marker was measured (as ``fanfive
  demo`` and ``filter-accuracy`` score it: raw has no error to compare on the others);
* ``fanfive-bridged``: the same filter's output on the frames it bridged (a marker in view
  but not measured: predicted or held), scored on its own;
* ``fanfive-plain``: the stage as before issue 15 (gamma 1, no blur-aware pose);
* ``opencv-none``, ``-subpix``, ``-contour``, ``-apriltag``: ``ArucoDetector`` with that
  ``CORNER_REFINE_*``, then ``SOLVEPNP_IPPE_SQUARE``, the lower-error solution;
* ``apriltag3``: on tag36h11 clips, the AprilTag 3 library (PyPI ``pupil-apriltags``, full
  resolution ``quad_decimate=1``, edge refinement on) with its own detection and pose.

Errors are the 3D distances between measured and true black-square centres (OpenCV camera
frame) of detected markers; the signed depth error is measured minus true camera z.
Detection rate: detections of markers whose whole sheet is in view over those markers. Cells
are distance x size bins; the confidence intervals resample whole clips (markers of one clip
share their camera, light and codec), and a comparison of two methods resamples their
difference on the same clips. Time: median over frames of each method's time over
``opencv-subpix``'s on the same frame.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.synthetic.family.clip import Clip, render_clip
from fanfive.capture.synthetic.family.scene import ClipSpec, sample_clip
from fanfive.pose.filter.point_filter import PointFilter
from fanfive.pose.markers.corner_refinement import WEBCAM_GAMMA
from fanfive.pose.markers.detection import (
    MarkerDetector,
    MarkerTracker,
    best_solution,
    marker_poses,
)
from fanfive.pose.markers.marker_set import MarkerSet

log = logging.getLogger(__name__)

DISTANCE_BINS = (1.0, 2.0, 3.0, 4.0)
SIZE_BINS = (0.06, 0.08, 0.10, 0.12)
OPENCV_METHODS = ("opencv-none", "opencv-subpix", "opencv-contour", "opencv-apriltag")
METHODS = ("fanfive", "fanfive-filtered", "fanfive-plain", *OPENCV_METHODS, "apriltag3")
FILTER_METHODS = ("fanfive", "fanfive-filtered")
"""The methods of a report on the filter alone: raw and filtered fanfive, no baselines (OpenCV's
APRILTAG refinement, about 430 ms a 720p frame, is most of a full report's time)."""
BRIDGED = "fanfive-bridged"
"""Not a method of its own: ``fanfive-filtered``'s output on the frames it bridged."""
REFERENCE = "opencv-apriltag"
BOOTSTRAP = 1000
HELD_OUT_SEED = 2
"""The family seed the report is made on by default: seeds 0 and 1 were used in tuning (the
stage was developed on seed 0; the encoding gamma, :data:`WEBCAM_GAMMA`, and the edge noise
floor were chosen on seed 1), so a report on them is not on held-apart clips."""
TUNING_SEEDS = (0, 1)


def apriltag3_missing() -> str:
    """Why the AprilTag 3 reference cannot run here ("" when it can)."""
    try:
        import pupil_apriltags  # noqa: F401
    except ImportError:
        return "pupil-apriltags is not installed (pip install 'fanfive[apriltag]')"
    return ""


Runner = Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""A grey frame and its time to (detected ids, (n, 3) marker centres, OpenCV camera frame, and
(n,) whether each was bridged by a filter rather than measured)."""


def _opencv(refinement: str, ms: MarkerSet, camera: CameraModel) -> Runner:
    detector = MarkerDetector(ms, refinement)

    def run(gray: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        poses = marker_poses(detector.detect(gray), ms, camera)
        choice = best_solution(poses)
        k = len(choice)
        return poses.detections.ids, poses.translations[np.arange(k), choice], np.zeros(k, bool)

    return run


def _fanfive(ms: MarkerSet, camera: CameraModel, blur_aware: bool, filtered: bool) -> Runner:
    gamma = WEBCAM_GAMMA if blur_aware else 1.0
    tracker = MarkerTracker(ms, blur_aware=blur_aware, encoding_gamma=gamma)
    point_filter = PointFilter("markers", camera=camera) if filtered else None

    def run(gray: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        points = tracker.measure(gray, camera, t).points
        measured = points.confidence > 0
        if point_filter is not None:
            points = point_filter.update(points)
        seen = np.flatnonzero(points.confidence > 0)
        return ms.ids[seen], camera.world_to_camera(points.positions[seen]), ~measured[seen]

    return run


_APRILTAG3: list[object] = []
"""One AprilTag 3 detector per process: pupil-apriltags' Detector can crash when one is freed
after another was made (a segmentation fault in its ``__del__``), so it is made once and kept."""


def _apriltag3(size: float, camera: CameraModel) -> Runner:
    from pupil_apriltags import Detector

    if not _APRILTAG3:
        _APRILTAG3.append(Detector(families="tag36h11", nthreads=1, quad_decimate=1.0))
    detector = _APRILTAG3[0]
    params = (camera.fx, camera.fy, camera.cx, camera.cy)

    def run(gray: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        found = detector.detect(  # type: ignore[attr-defined]
            gray, estimate_tag_pose=True, camera_params=params, tag_size=size
        )
        ids = np.array([d.tag_id for d in found], dtype=int)
        centres = np.array([np.asarray(d.pose_t).ravel() for d in found]).reshape(-1, 3)
        return ids, centres, np.zeros(len(ids), bool)

    return run


@dataclass(frozen=True)
class ClipResult:
    """One clip measured by every method that ran on it.

    Attributes:
        spec: the clip.
        errors: method -> (n,) 3D errors of its detections, metres.
        depth_errors: method -> (n,) measured minus true camera z, metres.
        speeds: method -> (n,) true marker speed at each detection, m/s.
        found: method -> detections of in-view markers. in_view: markers in view, summed.
        time_ratio: method -> (F,) its time over opencv-subpix's, frame by frame.
        ms: method -> (F,) milliseconds per frame.
    """

    spec: ClipSpec
    errors: dict[str, np.ndarray]
    depth_errors: dict[str, np.ndarray]
    speeds: dict[str, np.ndarray]
    found: dict[str, int]
    in_view: int
    time_ratio: dict[str, np.ndarray]
    ms: dict[str, np.ndarray]


def measure_clip(clip: Clip, methods: tuple[str, ...] = METHODS) -> ClipResult:
    spec = clip.spec
    ms = MarkerSet.uniform(spec.dictionary, clip.ids.tolist(), spec.size)
    camera = clip.camera
    runners: dict[str, Runner] = {}
    for m in methods:
        if m in ("fanfive", "fanfive-filtered", "fanfive-plain"):
            runners[m] = _fanfive(ms, camera, m != "fanfive-plain", m == "fanfive-filtered")
        elif m in OPENCV_METHODS:
            runners[m] = _opencv(m.removeprefix("opencv-"), ms, camera)
        elif m == "apriltag3":
            if spec.dictionary == "DICT_APRILTAG_36h11" and not apriltag3_missing():
                runners[m] = _apriltag3(spec.size, camera)
        else:
            raise InputError(f"markers-accuracy: unknown method {m!r}")
    names = list(runners)
    scored = names + ([BRIDGED] if "fanfive-filtered" in names else [])
    errors: dict[str, list[float]] = {m: [] for m in scored}
    depth: dict[str, list[float]] = {m: [] for m in scored}
    speeds: dict[str, list[float]] = {m: [] for m in scored}
    found = dict.fromkeys(names, 0)
    times: dict[str, list[float]] = {m: [] for m in names}
    dt = 1e-3
    speed = np.stack(
        [
            np.linalg.norm(tr.poses(clip.times + dt)[1] - tr.poses(clip.times - dt)[1], axis=1)
            / (2 * dt)
            for tr in spec.tracks
        ],
        axis=1,
    )  # (F, K)
    for f, image in enumerate(clip.images):
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        t = float(clip.times[f])
        for m in names[f % len(names) :] + names[: f % len(names)]:
            t0 = time.perf_counter()
            ids, centres, bridged = runners[m](gray, t)
            times[m].append(time.perf_counter() - t0)
            col = np.array([np.flatnonzero(clip.ids == i)[0] if i in clip.ids else -1 for i in ids])
            keep = col >= 0
            col, centres, bridged = col[keep].astype(int), centres[keep], bridged[keep]
            found[m] += int(clip.in_view[f, col].sum())
            for name, rows in ((m, ~bridged), (BRIDGED, bridged)):
                if rows.any():
                    truth = clip.centres[f, col[rows]]
                    errors[name] += np.linalg.norm(centres[rows] - truth, axis=1).tolist()
                    depth[name] += (centres[rows, 2] - truth[:, 2]).tolist()
                    speeds[name] += speed[f, col[rows]].tolist()
    ref = np.array(times["opencv-subpix"]) if "opencv-subpix" in times else None
    return ClipResult(
        spec,
        {m: np.array(v) for m, v in errors.items()},
        {m: np.array(v) for m, v in depth.items()},
        {m: np.array(v) for m, v in speeds.items()},
        found,
        int(clip.in_view.sum()),
        {
            m: np.array(v) / ref if ref is not None else np.full(len(v), np.nan)
            for m, v in times.items()
        },
        {m: np.array(v) * 1e3 for m, v in times.items()},
    )


def _measure_index(args: tuple[int, int, tuple[str, ...]]) -> ClipResult:
    seed, index, methods = args
    return measure_clip(render_clip(sample_clip(seed, index)), methods)


def measure_family(
    clips: int,
    seed: int = HELD_OUT_SEED,
    methods: tuple[str, ...] = METHODS,
    jobs: int = 1,
    start: int = 0,
) -> list[ClipResult]:
    """Clips ``start .. start + clips - 1`` of family ``seed``, each rendered and measured
    (``jobs`` processes)."""
    if clips <= 0:
        raise InputError("--family must be a positive number of clips")
    if jobs <= 0:
        raise InputError("--jobs must be positive")
    work = [(seed, start + i, methods) for i in range(clips)]
    t0 = time.perf_counter()
    results: list[ClipResult] = []
    for result in _measured(work, jobs):
        results.append(result)
        log.info(
            "family seed %d: %d/%d clips measured, %.0f s",
            seed,
            len(results),
            clips,
            time.perf_counter() - t0,
        )
    return results


def _measured(work: list[tuple[int, int, tuple[str, ...]]], jobs: int) -> Iterator[ClipResult]:
    """Each clip of ``work`` measured, in order, as it finishes (``jobs`` processes)."""
    if jobs == 1:
        yield from map(_measure_index, work)
        return
    with ProcessPoolExecutor(jobs) as pool:
        yield from pool.map(_measure_index, work)


def cell_of(spec: ClipSpec) -> tuple[int, int]:
    d = int(np.clip(np.searchsorted(DISTANCE_BINS, spec.distance, side="right") - 1, 0, 2))
    s = int(np.clip(np.searchsorted(SIZE_BINS, spec.size, side="right") - 1, 0, 2))
    return d, s


def _stat(samples: list[np.ndarray], pick: np.ndarray, q: float) -> float:
    pooled = np.concatenate([samples[i] for i in pick]) if len(pick) else np.zeros(0)
    return float(np.percentile(pooled, q)) if pooled.size else math.nan


@dataclass(frozen=True)
class CellRow:
    """One method in one distance x size cell: errors (mm) with 95 % bootstrap intervals,
    detection rate, and against :data:`REFERENCE` (and ``apriltag3``) on the same clips:
    the bootstrap interval of the difference of medians and of p95s (mm)."""

    distance: tuple[float, float]
    size: tuple[float, float]
    method: str
    clips: int
    samples: int
    median_mm: float
    median_ci: tuple[float, float]
    p95_mm: float
    p95_ci: tuple[float, float]
    detection_rate: float
    detection_ci: tuple[float, float]
    time_ratio: float
    vs: dict[str, tuple[tuple[float, float], tuple[float, float]]]


def _ci(values: np.ndarray) -> tuple[float, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan
    return float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))


def cell_rows(results: list[ClipResult], seed: int = 0) -> list[CellRow]:
    """Every method in every cell that has clips."""
    rng = np.random.default_rng(seed)
    out = []
    for d in range(3):
        for s in range(3):
            mine = [r for r in results if cell_of(r.spec) == (d, s)]
            if not mine:
                continue
            picks = rng.integers(0, len(mine), (BOOTSTRAP, len(mine)))
            methods = [m for m in METHODS if any(m in r.errors for r in mine)]
            stats: dict[str, dict[str, np.ndarray]] = {}
            for m in methods:
                have = [r for r in mine if m in r.errors]
                # Clips the method did not run on (apriltag3 on 4x4) count as no samples.
                samples = [r.errors.get(m, np.zeros(0)) * 1e3 for r in mine]
                found = np.array([r.found.get(m, 0) for r in mine], float)
                views = np.array([r.in_view if m in r.errors else 0 for r in mine], float)
                boot_med = np.array([_stat(samples, p, 50) for p in picks])
                boot_p95 = np.array([_stat(samples, p, 95) for p in picks])
                with np.errstate(invalid="ignore", divide="ignore"):
                    boot_det = found[picks].sum(axis=1) / views[picks].sum(axis=1)
                stats[m] = {"median": boot_med, "p95": boot_p95, "det": boot_det}
                all_idx = np.arange(len(mine))
                ratios = np.concatenate([r.time_ratio[m] for r in have])
                out.append(
                    CellRow(
                        (DISTANCE_BINS[d], DISTANCE_BINS[d + 1]),
                        (SIZE_BINS[s], SIZE_BINS[s + 1]),
                        m,
                        len(have),
                        int(sum(x.size for x in samples)),
                        _stat(samples, all_idx, 50),
                        _ci(boot_med),
                        _stat(samples, all_idx, 95),
                        _ci(boot_p95),
                        float(found.sum() / views.sum()) if views.sum() else math.nan,
                        _ci(boot_det),
                        float(np.median(ratios)) if ratios.size else math.nan,
                        {},
                    )
                )
            for row in out[-len(methods) :]:
                for ref in (REFERENCE, "apriltag3"):
                    if ref in stats and row.method != ref:
                        row.vs[ref] = (
                            _ci(stats[row.method]["median"] - stats[ref]["median"]),
                            _ci(stats[row.method]["p95"] - stats[ref]["p95"]),
                        )
    return out


def verdict(row: CellRow, ref: str) -> str:
    """``ahead``/``behind`` when the difference's interval excludes 0, else ``tie`` (both the
    median and the p95); ``lost`` only when an interval lies wholly above 0."""
    if ref not in row.vs:
        return ""
    words = []
    for name, (lo, hi) in zip(("median", "p95"), row.vs[ref], strict=True):
        words.append(f"{name} " + ("lost" if lo > 0 else "ahead" if hi < 0 else "tie"))
    return ", ".join(words)


def _fmt_ci(ci: tuple[float, float], scale: float = 1.0) -> str:
    return f"[{ci[0] * scale:.1f}, {ci[1] * scale:.1f}]"


def format_cells(rows: list[CellRow]) -> str:
    lines = [
        f"{'dist m':>7} {'size cm':>7} {'method':<16} {'clips':>5} {'n':>5} "
        f"{'median mm [95% CI]':>22} {'p95 mm [95% CI]':>24} {'det % [95% CI]':>20} "
        f"{'t/subpix':>8}  vs opencv-apriltag; vs apriltag3"
    ]
    for r in rows:
        vs = "; ".join(v for v in (verdict(r, REFERENCE), verdict(r, "apriltag3")) if v)
        cell = f"{r.distance[0]:.0f}-{r.distance[1]:.0f}"
        size = f"{100 * r.size[0]:.0f}-{100 * r.size[1]:.0f}"
        lines.append(
            f"{cell:>7} {size:>7} {r.method:<16} {r.clips:>5} {r.samples:>5} "
            f"{r.median_mm:8.2f} {_fmt_ci(r.median_ci):>13} "
            f"{r.p95_mm:9.2f} {_fmt_ci(r.p95_ci):>14} "
            f"{100 * r.detection_rate:6.1f} {_fmt_ci(r.detection_ci, 100):>13} "
            f"{r.time_ratio:8.2f}  {vs}"
        )
    return "\n".join(lines)


def family_summary(rows: list[CellRow]) -> list[str]:
    """fanfive's standing against the references, cell by cell, in words."""
    lines = []
    ff = [r for r in rows if r.method == "fanfive"]
    for ref in (REFERENCE, "apriltag3"):
        lost = [r for r in ff if "lost" in verdict(r, ref)]
        cells = [r for r in ff if ref in r.vs]
        if not cells:
            continue
        lines.append(
            f"fanfive vs {ref}: {len(cells) - len(lost)} of {len(cells)} cells not lost"
            + (
                "; lost: "
                + ", ".join(
                    f"{r.distance[0]:.0f}-{r.distance[1]:.0f} m {100 * r.size[0]:.0f}-"
                    f"{100 * r.size[1]:.0f} cm ({verdict(r, ref)})"
                    for r in lost
                )
                if lost
                else ""
            )
        )
    det = {(r.distance, r.size): r for r in rows if r.method in OPENCV_METHODS}
    worse = [
        r
        for r in ff
        if any(
            o.detection_rate > r.detection_rate and o.detection_ci[0] > r.detection_ci[1]
            for o in rows
            if o.method in OPENCV_METHODS and (o.distance, o.size) == (r.distance, r.size)
        )
    ]
    if det:
        lines.append(
            f"detection: fanfive below an OpenCV refinement (intervals apart) in {len(worse)} "
            f"of {len(ff)} cells"
        )
    return lines


FAST_SPEED_M_S = 2.0
FAST_DISTANCE_M = 2.5
FAST_EXPOSURE_S = 0.010
FAST_METHODS = ("fanfive", "fanfive-plain", "opencv-subpix", "opencv-apriltag")


def fast_motion_spec(seed: int, index: int, readout_s: float = 0.0) -> ClipSpec:
    """A hand marker moving fast: clip ``index`` of family ``seed`` with four 0.10 m
    DICT_4X4_50 markers (fanfive's default set, ids 0-3) at 2.5 m (± 5 %), 1280x720 at 60 fps,
    each moving at 2 m/s in its own direction across the view, 10 ms exposure, flat paper
    without glare or fingertip; light, noise, defocus and codec as drawn, renderer
    alternating; global shutter unless ``readout_s``."""
    import dataclasses

    from fanfive.capture.synthetic.family.scene import Print

    base = sample_clip(seed, index)
    w, h, f = 1280, 720, 0.5 * 1280 / math.tan(0.5 * math.radians(base.hfov_deg))
    rng = np.random.default_rng([seed, index, 3])
    tracks = []
    for k, tr in enumerate(base.tracks):
        px = np.array([(0.25 + 0.5 * (k % 2)) * w, (0.3 + 0.4 * (k // 2)) * h])
        z = FAST_DISTANCE_M * (1 + rng.uniform(-0.05, 0.05))
        c0 = np.array([(px[0] - w / 2) / f * z, (px[1] - h / 2) / f * z, z])
        a = rng.uniform(0, 2 * np.pi)
        v = FAST_SPEED_M_S * np.array([np.cos(a), np.sin(a), 0.0])
        # Centred on the middle frame, so the clip's path stays in view.
        mid = 0.5 * (base.frames - 1) / 60.0
        tracks.append(
            dataclasses.replace(
                tr,
                marker_id=k,
                centre0=c0 - v * mid,
                velocity=v,
                amplitude=np.zeros(3),
                wobble=np.zeros(3),
            )
        )
    flat = Print(0.0, 0.0, 1.0, np.zeros(3), 0.0)
    return dataclasses.replace(
        base,
        width=w,
        height=h,
        fps=60.0,
        exposure_s=FAST_EXPOSURE_S,
        readout_s=readout_s,
        size=0.10,
        distance=FAST_DISTANCE_M,
        dictionary="DICT_4X4_50",
        motion="fast",
        tracks=tuple(tracks),
        prints=(flat,) * len(tracks),
        codec="mjpeg" if base.codec == "raw" else base.codec,
    )


@dataclass(frozen=True)
class BiasRow:
    """Median signed depth error (measured minus true camera z, mm) with its 95 % bootstrap
    interval over clips, the median 3D error and the detection rate."""

    method: str
    samples: int
    bias_mm: float
    bias_ci: tuple[float, float]
    median_mm: float
    detection_rate: float


def fast_motion_bias(
    clips: int = 8,
    seed: int = HELD_OUT_SEED,
    readout_s: float = 0.0,
    jobs: int = 1,
    methods: tuple[str, ...] = FAST_METHODS,
) -> list[BiasRow]:
    """Depth bias of each method on :func:`fast_motion_spec` clips."""
    work = [(fast_motion_spec(seed, i, readout_s), methods) for i in range(clips)]
    if jobs == 1:
        results = [_measure_spec(w) for w in work]
    else:
        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(_measure_spec, work))
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(results), (BOOTSTRAP, len(results)))
    out = []
    for m in methods:
        depth = [r.depth_errors[m] * 1e3 for r in results]
        boot = np.array([_stat(depth, p, 50) for p in picks])
        allp = np.arange(len(results))
        out.append(
            BiasRow(
                m,
                int(sum(d.size for d in depth)),
                _stat(depth, allp, 50),
                _ci(boot),
                _stat([r.errors[m] * 1e3 for r in results], allp, 50),
                sum(r.found[m] for r in results) / max(sum(r.in_view for r in results), 1),
            )
        )
    return out


def _measure_spec(args: tuple[ClipSpec, tuple[str, ...]]) -> ClipResult:
    spec, methods = args
    return measure_clip(render_clip(spec), methods)


def format_bias(rows: list[BiasRow]) -> str:
    lines = [
        f"{'method':<16} {'n':>5} {'depth bias mm [95% CI]':>26} {'median mm':>9} {'det %':>6}"
    ]
    for r in rows:
        lines.append(
            f"{r.method:<16} {r.samples:>5} {r.bias_mm:+9.2f} {_fmt_ci(r.bias_ci):>16} "
            f"{r.median_mm:9.2f} {100 * r.detection_rate:6.1f}"
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class FilteredRow:
    """Raw against filtered fanfive at one distance bin (all sizes), on the frames where the
    marker was measured: median and p95 (mm) and the 95 % bootstrap intervals of filtered minus
    raw; and the filter's output on the frames it bridged: how many, median and p95 (mm)."""

    distance: tuple[float, float]
    raw: tuple[float, float]
    filtered: tuple[float, float]
    median_diff_ci: tuple[float, float]
    p95_diff_ci: tuple[float, float]
    bridged: int
    bridged_mm: tuple[float, float]


def filtered_rows(results: list[ClipResult], seed: int = 0) -> list[FilteredRow]:
    rng = np.random.default_rng(seed)
    out = []
    for d in range(3):
        mine = [r for r in results if cell_of(r.spec)[0] == d and "fanfive-filtered" in r.errors]
        if not mine:
            continue
        raw = [r.errors["fanfive"] * 1e3 for r in mine]
        flt = [r.errors["fanfive-filtered"] * 1e3 for r in mine]
        picks = rng.integers(0, len(mine), (BOOTSTRAP, len(mine)))
        allp = np.arange(len(mine))
        diffs = {
            q: np.array([_stat(flt, p, q) - _stat(raw, p, q) for p in picks]) for q in (50, 95)
        }
        bridged = [r.errors.get(BRIDGED, np.zeros(0)) * 1e3 for r in mine]
        out.append(
            FilteredRow(
                (DISTANCE_BINS[d], DISTANCE_BINS[d + 1]),
                (_stat(raw, allp, 50), _stat(raw, allp, 95)),
                (_stat(flt, allp, 50), _stat(flt, allp, 95)),
                _ci(diffs[50]),
                _ci(diffs[95]),
                int(sum(b.size for b in bridged)),
                (_stat(bridged, allp, 50), _stat(bridged, allp, 95)),
            )
        )
    return out


def _held_apart(seed: int) -> str:
    """What the report's seed is to the tuning."""
    if seed in TUNING_SEEDS:
        return (
            f"Seed {seed} was used in tuning (seed 0 to develop the stage, seed 1 to choose the "
            "encoding gamma): these are not held-apart figures."
        )
    tuned = " and ".join(map(str, TUNING_SEEDS))
    return f"Seed {seed} is held apart from the tuning (seeds {tuned})."


def family_report(
    clips: int,
    seed: int = HELD_OUT_SEED,
    jobs: int = 1,
    fast_clips: int = 16,
    methods: tuple[str, ...] = METHODS,
) -> str:
    """``fanfive markers-accuracy --family N``: the cells, the filter on the same clips and its
    response, and the fast-motion depth bias, with the run's time. ``methods``: the methods
    measured (:data:`FILTER_METHODS` for the filter's figures alone)."""
    from fanfive.pose.evaluation.filter_response import filter_response

    if fast_clips < 0:
        raise InputError("--fast-clips must be >= 0")
    t0 = time.perf_counter()
    results = measure_family(clips, seed, methods, jobs=jobs)
    rows = cell_rows(results, seed)
    missing = apriltag3_missing()
    cast = sum(r.spec.renderer == "raycast" for r in results)
    lines = [
        f"Webcam family seed {seed}, clips 0-{clips - 1} ({cast} ray cast, the rest warped); "
        f"{len(results[0].spec.tracks)} markers x {results[0].spec.frames} frames a clip. "
        f"{_held_apart(seed)} 3D error of "
        "detected marker centres; det %: detections of markers wholly in view; 95 % "
        "intervals resample clips; 'lost' only where the interval of the difference lies "
        "above 0.",
        format_cells(rows),
        *family_summary(rows),
    ]
    if missing and "apriltag3" in methods:
        lines.append(f"apriltag3 skipped: {missing}")
    lines += [
        "",
        "Raw against filtered (markers preset, reset per clip), all sizes, mm, on the frames "
        "where the marker was measured; beside them the filter's output on the frames it "
        "bridged (in view, not measured):",
        f"{'dist m':>7} {'raw median':>10} {'raw p95':>8} {'filt median':>11} {'filt p95':>8}"
        f"  {'median diff CI':>16} {'p95 diff CI':>16} {'bridged n':>9} {'median':>7} {'p95':>7}",
    ]
    for f in filtered_rows(results, seed):
        lines.append(
            f"{f.distance[0]:.0f}-{f.distance[1]:.0f}{'':>4} {f.raw[0]:10.2f} {f.raw[1]:8.2f} "
            f"{f.filtered[0]:11.2f} {f.filtered[1]:8.2f}  {_fmt_ci(f.median_diff_ci):>16} "
            f"{_fmt_ci(f.p95_diff_ci):>16} {f.bridged:>9} {f.bridged_mm[0]:7.1f} "
            f"{f.bridged_mm[1]:7.1f}"
        )
    response = filter_response((1.5, 2.5, 3.5))
    lines.append(
        "markers preset response in this run (filter-accuracy's reach model): jitter cut at rest "
        f"{min(r.jitter_cut for r in response):.1f}-{max(r.jitter_cut for r in response):.1f}x, "
        f"lag {1e3 * min(r.lag_s for r in response):.0f}-"
        f"{1e3 * max(r.lag_s for r in response):.0f} ms"
    )
    if fast_clips:
        lines += [
            "",
            f"Fast motion: {fast_clips} clips of four 0.10 m markers at 2.5 m moving at 2 m/s "
            "across the view, 10 ms exposure, 1280x720 60 fps, global shutter (depth bias: "
            "median of measured minus true camera z):",
            format_bias(fast_motion_bias(fast_clips, seed, jobs=jobs)),
        ]
    lines.append(f"run time {time.perf_counter() - t0:.0f} s")
    return "\n".join(lines)
