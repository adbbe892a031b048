"""``fanfive bench``: the cost of every pipeline stage, measured in one run.

Speed goals are ratios between stages timed in the same run (these machines are noisy), never
absolute times in tests. Each stage is a function returning :class:`BenchRow` s; a row may name
a ``reference`` row of the same run and states the goal for its ratio.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.sources.base import FrameSource, WallClockPacing

if TYPE_CHECKING:
    from fanfive.capture.points import SixPoints
    from fanfive.control.controller.copies_controller import CopiesController
    from fanfive.control.crowd.simulated import SimulatedCrowd
    from fanfive.pose.body.skeleton import SkeletonPose


@dataclass(frozen=True)
class BenchRow:
    """One measured case: ``ms`` is the median time per call, ``p95_ms`` the 95th percentile."""

    stage: str
    case: str
    ms: float
    p95_ms: float
    calls: int
    reference: str = ""
    ratio: float = float("nan")
    goal: str = ""


def time_calls(fn: Callable[[], object], repeat: int, warmup: int = 2) -> tuple[float, float]:
    """Median and 95th-percentile wall time of ``fn()`` in milliseconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return statistics.median(times), times[min(len(times) - 1, int(0.95 * len(times)))]


def row(
    stage: str, case: str, fn: Callable[[], object], repeat: int, **extra: str | float
) -> BenchRow:
    med, p95 = time_calls(fn, repeat)
    return BenchRow(stage, case, med, p95, repeat, **extra)  # type: ignore[arg-type]


def with_ratio(r: BenchRow, reference: BenchRow, goal: str = "") -> BenchRow:
    """``r`` with its median as a ratio to ``reference``'s median."""
    return BenchRow(
        r.stage,
        r.case,
        r.ms,
        r.p95_ms,
        r.calls,
        f"{reference.stage}/{reference.case}",
        r.ms / reference.ms,
        goal,
    )


Stage = Callable[[bool], list[BenchRow]]
"""A stage benchmark: called with ``quick`` (fewer repeats), returns its rows."""

STAGES: dict[str, Stage] = {}


def run(stages: list[str] | None = None, quick: bool = False) -> list[BenchRow]:
    """Run the named stages (all by default), then the ratios between stages of this run."""
    unknown = sorted(set(stages or ()) - set(STAGES))
    if unknown:
        raise InputError(f"bench: unknown stage {unknown[0]!r}; stages: {', '.join(STAGES)}")
    rows: list[BenchRow] = []
    for name, stage in STAGES.items():
        if stages and name not in stages:
            continue
        rows.extend(stage(quick))
    return rows + cross_stage_ratios(rows)


def _find(rows: list[BenchRow], stage: str, case_prefix: str) -> BenchRow | None:
    return next((r for r in rows if r.stage == stage and r.case.startswith(case_prefix)), None)


CROSS_STAGE_GOALS: tuple[tuple[str, tuple[tuple[str, str], ...], str, str], ...] = (
    (
        "filter+IK per frame / marker stage",
        (("filter", "PointFilter markers"), ("ik", "solve one frame, six points")),
        "<= 0.02",
        "issue 4",
    ),
    ("controller N=1 / marker stage", (("controller", "update N=1"),), "", "issue 5"),
    ("controller N=10000 / marker stage", (("controller", "update N=10000"),), "", "issue 5"),
    ("controller N=100000 / marker stage", (("controller", "update N=100000"),), "", "issue 5"),
)
"""Ratios of stages to one 1280x720 marker-stage frame: (case, summed rows, goal, source)."""


def cross_stage_ratios(rows: list[BenchRow]) -> list[BenchRow]:
    """Rows relating stages measured in this run to the marker stage's time per frame."""
    reference = _find(rows, "markers", "fanfive stage")
    if reference is None:
        return []
    out = []
    for case, parts, goal, _source in CROSS_STAGE_GOALS:
        found = [_find(rows, stage, prefix) for stage, prefix in parts]
        if any(r is None for r in found):
            continue
        ms = sum(r.ms for r in found if r is not None)
        p95 = sum(r.p95_ms for r in found if r is not None)
        calls = min(r.calls for r in found if r is not None)
        out.append(with_ratio(BenchRow("ratio", case, ms, p95, calls), reference, goal))
    return out


def format_table(rows: list[BenchRow]) -> str:
    width = max([44, *(len(r.case) for r in rows)])
    lines = [f"{'stage':<12} {'case':<{width}} {'ms':>9} {'p95 ms':>9} {'ratio':>8}  goal"]
    for r in rows:
        ratio = "" if r.ratio != r.ratio else f"{r.ratio:8.3f}"
        lines.append(
            f"{r.stage:<12} {r.case:<{width}} {r.ms:9.3f} {r.p95_ms:9.3f} {ratio:>8}  {r.goal}"
        )
    return "\n".join(lines)


def to_json(rows: list[BenchRow]) -> str:
    return json.dumps([asdict(r) for r in rows], indent=2)


def bench_osc(quick: bool) -> list[BenchRow]:
    """Encoding and sending one frame of each OSC output to a local UDP socket (nobody reads
    it; the kernel drops what overflows), and the participant table's per-frame snapshot."""
    import socket

    import numpy as np

    from fanfive.capture.points import POINT_NAMES
    from fanfive.control.outputs.avatar_copies import AvatarCopies, AvatarCopiesSender
    from fanfive.control.outputs.vmc import HUMAN_BODY_BONES, VmcSender
    from fanfive.control.outputs.vmt import VmtSender
    from fanfive.control.outputs.vrchat_osc import VRCHAT_TRACKERS, VrchatTrackerSender
    from fanfive.control.participants.inputs import HEAD, RIGHT_HAND
    from fanfive.control.participants.live_table import LiveParticipants

    repeat = 100 if quick else 1000
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    pose = (np.array([0.1, 1.0, 2.0]), np.array([0.0, 0.0, 0.0, 1.0]))
    clock = iter(range(10**9))
    vmc = VmcSender("127.0.0.1", port, rate_hz=None)
    bones = dict.fromkeys(HUMAN_BODY_BONES, pose)
    vrchat = VrchatTrackerSender("127.0.0.1", port, rate_hz=None)
    trackers = dict.fromkeys(VRCHAT_TRACKERS, pose)
    vmt = VmtSender("127.0.0.1", port, rate_hz=None)
    points = dict.fromkeys(vmt.devices, pose)
    copies_out = AvatarCopiesSender("127.0.0.1", port, rate_hz=None)
    n = 64
    arm = ("RightUpperArm", "RightLowerArm", "RightHand")
    copies = AvatarCopies(
        tuple(f"p{k}" for k in range(n)),
        np.tile(pose[0], (n, 1)),
        np.tile(pose[1], (n, 1)),
        arm,
        np.tile(pose[0], (n, len(arm), 1)),
        np.tile(pose[1], (n, len(arm), 1)),
        POINT_NAMES,
        np.tile(pose[0], (n, 6, 1)),
        np.tile(pose[1], (n, 6, 1)),
    )
    table = LiveParticipants(max_participants=n)
    for k in range(n):
        table.update(HEAD, f"p{k}", [0.0, 1.6, 2.0], 0.0)
        table.update(RIGHT_HAND, f"p{k}", [0.2, 1.2, 1.8], 0.0)
    ref = row("osc", "VMC frame, 55 bones", lambda: vmc.send(next(clock), *pose, bones), repeat)
    rows = [
        ref,
        row(
            "osc",
            "VRChat frame, 8 trackers + head",
            lambda: vrchat.send(next(clock), trackers, pose),
            repeat,
        ),
        row("osc", "VMT frame, 5 devices", lambda: vmt.send(next(clock), points), repeat),
        with_ratio(
            row(
                "osc",
                f"avatar copies frame, N={n} x 10 poses",
                lambda: copies_out.send(next(clock), copies),
                repeat,
            ),
            ref,
            f"<= {n * 10 / 56:.1f} (per pose no dearer than a VMC bone)",
        ),
        row("osc", f"participants snapshot, N={n}", lambda: table.snapshot(0.5), repeat),
    ]
    for out in (vmc, vrchat, vmt, copies_out):
        out.close()
    sink.close()
    return rows


STAGES["osc"] = bench_osc


def bench_synthetic(quick: bool) -> list[BenchRow]:
    """Synthetic renderer: one 1280x720 frame of the show script, clean, with every image
    degradation on, and through a distorted lens (remap)."""
    from fanfive.capture.synthetic.source import SynthOptions

    repeat = 10 if quick else 60
    clean = SynthOptions()
    variants = {
        "clean": clean,
        "degraded": SynthOptions(noise=2, blur=0.7, exposure=1 / 60, light=0.2, occlude=True),
        "distorted": SynthOptions(k1=-0.2, k2=0.05),
    }

    def frames(opts: SynthOptions) -> Callable[[], object]:
        renderer = opts.renderer()
        clock = iter(range(10**7))
        return lambda: renderer.render(next(clock) / 30.0 % renderer.performer.duration)

    rows = [
        row("synthetic", f"render 1280x720 {name}", frames(o), repeat, goal="< 30 ms")
        for name, o in variants.items()
    ]
    return [rows[0]] + [with_ratio(r, rows[0], "< 30 ms") for r in rows[1:]]


STAGES["synthetic"] = bench_synthetic


def bench_controller_mj(quick: bool) -> list[BenchRow]:
    """Per-frame minimum-jerk tracker update at 90 fps for 1 to 100,000 participants (the
    median is an ordinary frame; one frame in 18 also starts the next Yeo et al. plan). The
    jittered case draws each frame interval from 1/90 s +- 2 ms, as camera timestamps do: in
    "constant_horizon" every new interval costs one matrix exponential."""
    import numpy as np

    from fanfive.control.controller.minimum_jerk import MinimumJerkTracker

    rng = np.random.default_rng(0)
    repeat = 40 if quick else 300
    goals = {10_000: "<= 2 ms", 100_000: "<= 20 ms"}

    def frames(mode: str, n: int, jitter_s: float) -> Callable[[], object]:
        tracker = MinimumJerkTracker(rng.normal(size=(n, 3)), mode=mode)
        target = rng.normal(size=(n, 3))
        steps = 1 / 90.0 + rng.uniform(-jitter_s, jitter_s, 10**5)
        clock = iter(np.cumsum(steps))
        return lambda: tracker.update(next(clock), target)

    cases = [("feedback", n, 0.0) for n in (1, 100, 10_000, 100_000)]
    cases += [(mode, 100_000, 0.0) for mode in ("superposition", "constant_horizon")]
    cases += [(mode, 100_000, 0.002) for mode in ("feedback", "constant_horizon")]
    rows = [
        row(
            "controller_mj",
            f"update N={n} {mode}{' jittered dt' if jitter else ''}",
            frames(mode, n, jitter),
            repeat,
            goal=goals.get(n, ""),
        )
        for mode, n, jitter in cases
    ]
    # N=100,000 also as a ratio to N=10,000: ~10 when the cost is linear in N.
    rows[3] = with_ratio(rows[3], rows[2], "<= 20 ms; ratio ~10 (linear)")
    return rows


STAGES["controller_mj"] = bench_controller_mj


def bench_filter(quick: bool) -> list[BenchRow]:
    """The six-point filter for one performer, per frame (``PointFilter.update``).

    Inputs: six points 2.5 m from the camera with 1 cm noise and slowly turning rotations at
    60 fps, prepared beforehand; each call filters the next sample in time order. Cases: the
    markers preset with rotations, the model preset (positions only), and the markers preset
    while the right hand is lost one frame in three (gates, prediction and blend-in at work);
    then the first case again on the numpy path (``compiled=False``) the default numba-compiled
    path is tested equal to (compiled or loaded from numba's cache when it is imported); and the
    pose model's joint hints' filter (:class:`~fanfive.pose.filter.hints_filter.HintsFilter`).
    """
    import numpy as np
    from scipy.spatial.transform import Rotation

    from fanfive.capture.points import RIGHT_HAND, SixPoints
    from fanfive.pose.filter.hints_filter import HintsFilter
    from fanfive.pose.filter.point_filter import PointFilter

    repeat = 300 if quick else 3000
    n = repeat + 10  # row() warms up with two calls
    rng = np.random.default_rng(0)
    t = np.arange(n) / 60.0
    spots = [
        [0, 1.6, 2.5],
        [0.3, 1, 2.5],
        [-0.3, 1, 2.5],
        [0, 1, 2.5],
        [0.1, 0, 2.5],
        [-0.1, 0, 2.5],
    ]
    positions = np.array(spots) + rng.normal(0.0, 0.01, (n, 6, 3))
    turning = Rotation.from_rotvec(np.outer(t, [0.0, 0.5, 0.1]))
    quats = np.stack(
        [(turning * Rotation.from_rotvec([0, i / 3, 0])).as_quat() for i in range(6)], 1
    )
    no_quats = np.full((n, 6, 4), np.nan)

    def case(
        label: str, preset: str, rotations: np.ndarray, lost_every: int, compiled: bool = True
    ) -> BenchRow:
        samples = []
        for k in range(n):
            p, c = positions[k].copy(), np.ones(6)
            if lost_every and k % lost_every == 0:
                p[RIGHT_HAND], c[RIGHT_HAND] = np.nan, 0.0
            samples.append(SixPoints(t[k], p, rotations[k], c))
        f = PointFilter(preset, compiled=compiled)
        feed = iter(samples)
        return row("filter", label, lambda: f.update(next(feed)), repeat)

    def hints_case() -> BenchRow:
        # The pose model's eight joint hints beside its six points, 1 cm noise, all seen.
        hints = np.concatenate((positions, positions[:, :2]), axis=1) + rng.normal(
            0.0, 0.01, (n, 8, 3)
        )
        f = HintsFilter()
        clock = iter(range(n))
        seen = np.ones(8)

        def step() -> object:
            k = next(clock)
            return f.update(t[k], hints[k], seen)

        return row("filter", "HintsFilter, the pose model's eight joint hints", step, repeat)

    return [
        case("PointFilter markers, six points + rotations", "markers", quats, 0),
        case("PointFilter model, six points, no rotations", "model", no_quats, 0),
        case("PointFilter markers, right hand lost 1 in 3", "markers", quats, 3),
        case(
            "numpy path (compiled=False), markers + rotations", "markers", quats, 0, compiled=False
        ),
        hints_case(),
    ]


STAGES["filter"] = bench_filter


def bench_markers(quick: bool) -> list[BenchRow]:
    """The whole marker stage beside bare ``detectMarkers`` with each corner refinement.

    Same frames for every row: four 1280x720 BGR renders of six 0.10 m markers at 2.5 m (blur
    1 px, noise 2 grey levels), cycled; ``detectMarkers`` converts them to grey itself, as the
    stage does. The stage is grey conversion, detection, fanfive's
    corner refinement, IPPE poses, the blur-aware refinement on the edges, ambiguity choice and
    fusion to six world points; the webcam row also undoes the webcam encoding curve first. The
    cases are timed round-robin (one call of each per round, on the same frame) and each ratio is
    the median over rounds of the case's time over SUBPIX's in that round, so that load from other
    processes falls on all of them alike; APRILTAG, 100 times slower, is timed after them.
    """
    import math

    import cv2
    import numpy as np

    from fanfive.capture.camera_model import CameraModel
    from fanfive.pose.evaluation.markers import random_marker_poses, render_markers
    from fanfive.pose.markers.corner_refinement import WEBCAM_GAMMA
    from fanfive.pose.markers.detection import REFINEMENTS, MarkerTracker
    from fanfive.pose.markers.marker_set import MarkerSet

    rounds = 30 if quick else 150
    camera = CameraModel.from_fov(1280, 720, math.radians(70))
    marker_set = MarkerSet.default()
    rng = np.random.default_rng(0)
    images = []
    for _ in range(4):
        rots, centres = random_marker_poses(rng, camera, 2.5, 6)
        images.append(render_markers(camera, marker_set, np.arange(6), rots, centres, rng=rng))
    detectors = {}
    for name, method in REFINEMENTS.items():
        if name != "fanfive":
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = method
            detectors[name] = cv2.aruco.ArucoDetector(marker_set.cv_dictionary, params)
    tracker = MarkerTracker(marker_set)
    webcam = MarkerTracker(marker_set, encoding_gamma=WEBCAM_GAMMA)
    stage = "fanfive stage: detect+refine+PnP+fusion"
    webcam_stage = f"fanfive stage, webcam gamma {WEBCAM_GAMMA}, blur-aware"
    calls: dict[str, Callable[[np.ndarray], object]] = {
        n: d.detectMarkers for n, d in detectors.items() if n != "apriltag"
    }
    calls[stage] = lambda image: tracker.measure(image, camera, 0.0)
    calls[webcam_stage] = lambda image: webcam.measure(image, camera, 0.0)
    times: dict[str, list[float]] = {name: [] for name in [*detectors, stage, webcam_stage]}
    for i in range(rounds + 1):
        # Each round calls every case once on the same frame, in turn first.
        names = list(calls)
        for name in names[i % len(names) :] + names[: i % len(names)]:
            t0 = time.perf_counter()
            calls[name](images[i % len(images)])
            times[name].append((time.perf_counter() - t0) * 1e3)
    for i in range(max(6, rounds // 10)):
        t0 = time.perf_counter()
        detectors["apriltag"].detectMarkers(images[i % len(images)])
        times["apriltag"].append((time.perf_counter() - t0) * 1e3)
    ref_times = np.array(times["subpix"][1:])

    def measured(case: str, name: str, goal: str = "") -> BenchRow:
        t = np.array(times[name][1:])  # the first call of each warms up
        if name in calls and name != "subpix":
            # Ratio: median over rounds of this case's time over SUBPIX's in the same round.
            ratio, reference = float(np.median(t / ref_times)), "markers/bare detectMarkers SUBPIX"
        else:
            ratio, reference = float("nan"), ""
        return BenchRow(
            "markers",
            case,
            float(np.median(t)),
            float(np.percentile(t, 95)),
            t.size,
            reference,
            ratio,
            goal,
        )

    rows = [measured(f"bare detectMarkers {n.upper()}", n) for n in detectors]
    rows[-1] = with_ratio(rows[-1], rows[1])  # APRILTAG, timed apart: ratio of medians
    return [*rows, measured(stage, stage, "<= 2"), measured(webcam_stage, webcam_stage, "<= 2")]


STAGES["markers"] = bench_markers


def bench_ik(quick: bool) -> list[BenchRow]:
    """Six-point IK for one performer: one live frame (``PoseSolver.solve``, SixPoints ->
    SkeletonPose, the numba kernel, compiled or loaded by the warm-up calls) and, for
    comparison, the same frames through the numpy batch path as tracks of one sample
    (``solve_track``) and a recorded track solved in one batch (per frame); and the body
    calibration a live show runs (``calibrate_body``: once after 2 s, and from ordinary motion
    once more after 10 s, then frozen; between those a frame only keeps its sample).

    Inputs: a 1.7 m skeleton's own walk-like motion (every limb swinging), six points with
    rotations and, for the second live case, without (the pose model's output), prepared
    beforehand; each call solves the next sample. The solver is the user's: markers worn at
    their nominal places (each point moved to its joint; without rotations a second solve),
    and with joint hints for the elbows and knees in the last live case.
    """
    import numpy as np
    from scipy.spatial.transform import Rotation

    from fanfive.capture.points import PointsTrack
    from fanfive.pose.body.body_calibration import calibrate_body
    from fanfive.pose.body.ik import PoseSolver
    from fanfive.pose.body.joint_hints import HINT_BONE_INDEX
    from fanfive.pose.body.marker_placement import marker_offsets
    from fanfive.pose.body.skeleton import BONE, N_BONES, Skeleton

    repeat = 200 if quick else 2000
    n = max(repeat + 10, 601)
    skeleton = Skeleton.from_height(1.7)
    t = np.arange(n) / 60.0
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, size=(N_BONES, 3))
    local = Rotation.from_rotvec(
        (0.4 * np.sin(3 * t[:, None, None] + phase)).reshape(-1, 3)
    ).as_quat()
    world = skeleton.world_rotations(local.reshape(n, N_BONES, 4))
    root = np.stack((0.2 * t, 0.93 + 0.0 * t, 2.5 + 0.0 * t), axis=1)
    joints = skeleton.forward_kinematics(root, world)
    idx = [BONE[b] for b in ("Head", "LeftHand", "RightHand", "Hips", "LeftFoot", "RightFoot")]
    with_rot = PointsTrack(t, joints[:, idx], world[:, idx], np.ones((n, 6)))
    no_rot = PointsTrack(t, joints[:, idx], np.full((n, 6, 4), np.nan), np.ones((n, 6)))
    hints = np.concatenate((joints[:, HINT_BONE_INDEX], np.ones((n, len(HINT_BONE_INDEX), 1))), 2)
    solver = PoseSolver(skeleton, None, marker_offsets(1.7))

    def live(track: PointsTrack, hinted: bool = False) -> Callable[[], object]:
        samples = iter([(track[k], hints[k] if hinted else None) for k in range(n)])

        def solve() -> object:
            points, hint = next(samples)
            return solver.solve(points, hint)

        return solve

    def batch_of_one(track: PointsTrack) -> Callable[[], object]:
        tracks = iter([PointsTrack.from_samples([track[k]]) for k in range(n)])
        return lambda: solver.solve_track(next(tracks))

    def first_seconds(seconds: float) -> PointsTrack:
        keep = t <= seconds
        return PointsTrack(
            t[keep], with_rot.positions[keep], with_rot.rotations[keep], np.ones((keep.sum(), 6))
        )

    batch_rows = row(
        "ik", f"solve_track {n} frames, batch", lambda: solver.solve_track(with_rot), 5
    )
    per_frame = BenchRow(
        "ik",
        "solve_track batch, per frame",
        batch_rows.ms / n,
        batch_rows.p95_ms / n,
        batch_rows.calls,
    )
    calibrations = 3 if quick else 10
    short = row(
        "ik",
        "calibrate_body, 2 s at 60 fps (once)",
        lambda: calibrate_body(first_seconds(2.0)),
        calibrations,
    )
    long = row(
        "ik",
        "calibrate_body, 10 s at 60 fps (once)",
        lambda: calibrate_body(first_seconds(10.0)),
        calibrations,
    )
    amortised = BenchRow(
        "ik",
        "online calibration per frame, amortised over its 10 s at 60 fps",
        (short.ms + long.ms) / 600,
        (short.p95_ms + long.p95_ms) / 600,
        calibrations,
    )
    return [
        row("ik", "solve one frame, six points + rotations", live(with_rot), repeat),
        row("ik", "solve one frame, positions only", live(no_rot), repeat),
        row(
            "ik",
            "solve one frame, six points + rotations + joint hints",
            live(with_rot, True),
            repeat,
        ),
        row("ik", "solve_track of one frame (numpy path)", batch_of_one(with_rot), repeat),
        per_frame,
        short,
        long,
        amortised,
    ]


STAGES["ik"] = bench_ik


def _summary_row(stage: str, case: str, times_ms: list[float], calls: int) -> BenchRow:
    ordered = sorted(times_ms)
    p95 = ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))]
    return BenchRow(stage, case, statistics.median(ordered), p95, calls)


class _TimedSession:
    """An onnxruntime session whose ``run`` calls are timed (milliseconds in ``times``)."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self.times: list[float] = []

    def run(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = self.session.run(*args, **kwargs)
        self.times.append((time.perf_counter() - t0) * 1e3)
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.session, name)


MODEL_SIZES = ((640, 480), (1280, 720), (1920, 1080))
"""Image sizes ``bench model`` tracks at: VGA, 720p and 1080p."""


def _photo_at(image: Any, width: int, height: int) -> Any:
    """``image`` scaled to ``height`` (its pixels upsampled: a real camera's would be sharper;
    the model's cost does not depend on it) and centred on grey, ``width`` wide."""
    import cv2
    import numpy as np

    h, w = image.shape[:2]
    scaled_w = min(width, round(w * height / h))
    scaled = cv2.resize(image, (scaled_w, height), interpolation=cv2.INTER_LINEAR)
    canvas = np.full((height, width, 3), 110, np.uint8)
    x0 = (width - scaled_w) // 2
    canvas[:, x0 : x0 + scaled_w] = scaled
    return canvas


def bench_model(quick: bool) -> list[BenchRow]:
    """BlazePose in tracking mode (the detector does not run) at 640x480, 1280x720 and
    1920x1080: one frame to the six points and joint hints in the room, against the
    ``session.run`` calls of the landmark model made inside those very frames (timed where
    they are made), for the full (two onnxruntime threads, its default) and the lite landmark
    model (one), and at 1080p the full model on one thread too. The seven trackers take turns
    frame by frame, so all see the same machine load. The frames are the 640x480 photo of a
    real person, scaled to each height; and the detector's ``session.run`` on its own."""
    import math

    import cv2

    from fanfive.capture.camera_model import CameraModel
    from fanfive.capture.errors import InputError
    from fanfive.capture.frame import Frame
    from fanfive.fixtures import POSE_PHOTO
    from fanfive.pose.model.blazepose import BlazePoseModel, default_threads
    from fanfive.pose.model.six_points import ModelPointsTracker

    path = POSE_PHOTO
    photo = cv2.imread(str(path))
    if photo is None:
        raise InputError(f"bench model: {path} is missing")
    repeat = 30 if quick else 200
    cases: list[tuple[tuple[int, int], str, int | None]] = [
        (size, name, None) for size in MODEL_SIZES for name in ("full", "lite")
    ]
    cases.append((MODEL_SIZES[-1], "full", 1))  # the full model's default two threads vs one
    images = {size: _photo_at(photo, *size) for size in MODEL_SIZES}
    cameras = {size: CameraModel.from_fov(*size, math.radians(60)) for size in MODEL_SIZES}
    sessions: dict[tuple[tuple[int, int], str, int | None], _TimedSession] = {}
    trackers = {}
    for case in cases:

        def timed(
            name: str, session: Any, case: tuple[tuple[int, int], str, int | None] = case
        ) -> Any:
            if name == "detection":
                return session
            sessions[case] = _TimedSession(session)
            return sessions[case]

        model = BlazePoseModel(case[1], case[2], wrap_session=timed)
        trackers[case] = ModelPointsTracker(model=model)
    frame_ms: dict[tuple[tuple[int, int], str, int | None], list[float]] = {c: [] for c in cases}
    for i in range(repeat + 2):  # the first two frames (detection, warm-up) are not timed
        for case in cases:
            frame = Frame(images[case[0]], i / 30, i, cameras[case[0]])
            t0 = time.perf_counter()
            points = trackers[case].measure(frame)
            frame_ms[case].append((time.perf_counter() - t0) * 1e3)
            if i == 0 and points.confidence.sum() == 0:
                raise InputError(f"bench model: no person found in {path} at {case[0]}")
    rows = []
    for case in cases:
        (w, h), name, threads = case
        if trackers[case].pose.detector_runs != 1:
            raise InputError(f"bench model: tracking lost in {path} at {w}x{h}")
        runs = sessions[case].times[-repeat:]
        frames = frame_ms[case][-repeat:]
        label = f"{w}x{h} {name} x{threads or default_threads(name)}"
        bare = _summary_row("model", f"{label}: session.run in those frames", runs, repeat)
        full = _summary_row("model", f"{label}: tracking to six points", frames, repeat)
        outside = [f - r for f, r in zip(frames, runs, strict=True)]
        rows += [
            bare,
            with_ratio(full, bare, f"<= 1.15; >= 50 fps (here {1e3 / full.ms:.0f})"),
            _summary_row("model", f"{label}: outside session.run", outside, repeat),
        ]
    model = trackers[cases[0]].pose.model
    det_x, _ = model.detector_input(images[MODEL_SIZES[0]])
    det_feed = {model.detector.get_inputs()[0].name: det_x}
    rows.append(
        row("model", "detector session.run", lambda: model.detector.run(None, det_feed), repeat)
    )
    return rows


STAGES["model"] = bench_model


MIXED_CROWD = "high_five=0.4,handshake=0.3,shoulder_tap=0.15,head_pat=0.15"
"""The mixed crowd of the controller bench (``--mix``)."""


def time_pair(
    a: Callable[[], object], b: Callable[[], object], repeat: int, warmup: int = 2
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Median and 95th-percentile wall times (ms) of ``a()`` and ``b()``, called alternately so
    that both see the same load (on a shared machine the load drifts within seconds)."""
    for _ in range(warmup):
        a()
        b()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeat):
        for fn, out in ((a, times[0]), (b, times[1])):
            t0 = time.perf_counter()
            fn()
            out.append((time.perf_counter() - t0) * 1e3)
    stats = []
    for ts in times:
        ts.sort()
        stats.append((statistics.median(ts), ts[min(len(ts) - 1, int(0.95 * len(ts)))]))
    return stats[0], stats[1]


def paired_rows(
    stage: str,
    cases: tuple[str, str],
    fns: tuple[Callable[[], object], Callable[[], object]],
    repeat: int,
    goal: str,
) -> tuple[BenchRow, BenchRow]:
    """Two rows timed alternately (:func:`time_pair`), the second as a ratio to the first."""
    (ma, pa), (mb, pb) = time_pair(fns[0], fns[1], repeat)
    first = BenchRow(stage, cases[0], ma, pa, repeat)
    return first, with_ratio(BenchRow(stage, cases[1], mb, pb, repeat), first, goal)


SETTLE_S = 2.0
"""Show time the controller bench runs before timing: the crowd joins at t = 0 with every
copy's hand where the performer's is, and the speed-limited reaches out of that take up to
about 1.5 s (rows with longer plans); the "first second" row times that start."""


CONTROLLER_FPS = 60.0
"""The controller bench's frame rate."""


def bench_performer(t: float) -> SixPoints:
    """The controller benches' performer at ``t``: standing 2.5 m from the camera facing it,
    right hand 0.3 m forward, every point seen, no rotations."""
    import numpy as np

    from fanfive.capture.points import SixPoints

    positions = np.array(
        [
            [0.0, 1.5, 2.5],
            [0.3, 0.9, 2.5],
            [-0.25, 1.35, 2.2],
            [0.0, 0.95, 2.5],
            [0.1, 0.08, 2.5],
            [-0.1, 0.08, 2.5],
        ]
    )
    return SixPoints(t, positions, np.full((6, 4), np.nan), np.ones(6))


def bench_copies_controller() -> CopiesController:
    """The controller benches' controller: copies in front of their participants, the avatar
    1.7 m tall."""
    from fanfive.control.controller.copies_controller import CopiesController
    from fanfive.control.controller.placement import InFrontPlacement
    from fanfive.pose.body.skeleton import Skeleton

    return CopiesController(InFrontPlacement(), Skeleton.from_height(1.7))


def paced_controller_ms(
    controller: CopiesController,
    crowd: SimulatedCrowd,
    performer_at: Callable[[float], tuple[SixPoints, SkeletonPose | None]],
    calls: int,
    rate_hz: float = CONTROLLER_FPS,
) -> list[float]:
    """Wall times (ms) of ``calls`` updates of ``controller`` run as a live show runs them (an
    edge's frame loop): one every ``1 / rate_hz`` s of the wall clock, ``crowd`` sampled and
    the performer's points and pose taken (``performer_at(t)``) before each, not timed; after
    :data:`SETTLE_S` of show run back to back."""
    settle = round(SETTLE_S * rate_hz)
    times: list[float] = []
    for k in range(settle + calls):
        if k == settle:
            start = time.monotonic()
        t = k / rate_hz
        sample = crowd.sample(t)
        points, pose = performer_at(t)
        t0 = time.perf_counter()
        controller.update(t, points, sample, pose)
        if k >= settle:
            times.append(1e3 * (time.perf_counter() - t0))
            delay = start + (k - settle + 1) / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    return times


def controller_frames(
    n: int,
    calls: int,
    *,
    outputs: bool = False,
    mix: str | None = None,
    settle_s: float = SETTLE_S,
) -> Callable[[], object]:
    """One controller update a call for ``calls`` calls (+ 2 warm-ups) of a crowd of ``n``
    (:func:`bench_controller`'s frames): the crowd's samples and the performer's made
    beforehand, the show run ``settle_s`` first; ``outputs``: every output materialised."""
    from fanfive.control.crowd.simulated import SimulatedCrowd, parse_mix

    fps = CONTROLLER_FPS
    crowd = SimulatedCrowd(n, mix=parse_mix(mix) if mix else None)
    poses = [crowd.sample(k / fps) for k in range(8)]  # the crowd's motion, cycled
    start = round(settle_s * fps)
    count = start + calls + 2  # + the warm-up calls
    samples = [poses[k % len(poses)].at(k / fps) for k in range(count + 1)]
    # The performer's sample of each frame, stamped with the frame's time as a live show's.
    performer = [bench_performer(s.t) for s in samples]
    controller = bench_copies_controller()
    for k in range(start + 1):
        controller.update(samples[k].t, performer[k], samples[k])
    clock = iter(range(start + 1, count + 1))

    def step() -> object:
        k = next(clock)
        out = controller.update(samples[k].t, performer[k], samples[k]).copies
        if outputs:
            arm = out.limbs["right_arm"]
            return out.head_rotation, arm.hand, arm.target, arm.positions, arm.rotations
        return out

    return step


def bench_controller(quick: bool) -> list[BenchRow]:
    """The whole per-frame controller update (placement, orientation, each participant's chosen
    interaction with the speed-limited minimum-jerk hands, arm reach, events) at 60 fps for 1 to
    100,000 participants of a simulated crowd, everyone present (they join at t = 0; timing
    starts :data:`SETTLE_S` later): high-five only, and a mixed crowd (:data:`MIXED_CROWD`) at
    10,000 and 100,000; N=100,000 with every output materialised (world hands and targets, head
    quaternions, elbows, arm bone rotations); N=100,000 in the first second after they all
    joined. Beside them, in the same run, the bare minimum-jerk tracker (as ``controller_mj``:
    default settings, no speed limit, targets held) at 1 and 100,000 rows, so the update's cost
    over that core is a ratio of this run. The rows whose ratio has a goal are timed in pairs,
    frames alternating (:func:`time_pair`). Only ``update`` is timed: each frame's participants
    sample is made beforehand."""
    import numpy as np

    from fanfive.control.controller.minimum_jerk import MinimumJerkTracker

    repeat = 20 if quick else 100
    fps = CONTROLLER_FPS

    def tracker(n: int) -> Callable[[], object]:
        rng = np.random.default_rng(0)
        core = MinimumJerkTracker(rng.normal(size=(n, 3)))
        target = rng.normal(size=(n, 3))
        clock = iter(range(1, 10**9))
        return lambda: core.update(next(clock) / fps, target)

    name = "controller"
    core_1, one = paired_rows(
        name,
        ("tracker alone N=1", "update N=1"),
        (tracker(1), controller_frames(1, 10 * repeat)),
        10 * repeat,
        "",
    )
    one = replace(one, goal="<= 0.25 ms (ratio: to the tracker alone)")
    hundred = row(name, "update N=100", controller_frames(100, repeat), repeat)
    ten_k, mixed_10k = paired_rows(
        name,
        ("update N=10000", "update N=10000 mixed"),
        (controller_frames(10_000, repeat), controller_frames(10_000, repeat, mix=MIXED_CROWD)),
        repeat,
        "<= 1.3 (high-five only)",
    )
    ten_k = replace(ten_k, goal="<= 2 ms")
    core, hundred_k = paired_rows(
        name,
        ("tracker alone N=100000", "update N=100000"),
        (tracker(100_000), controller_frames(100_000, repeat)),
        repeat,
        "<= 3 (the tracker alone); <= 20 ms",
    )
    mixed_100k = row(
        name, "update N=100000 mixed", controller_frames(100_000, repeat, mix=MIXED_CROWD), repeat
    )
    joining = row(
        name,
        "update N=100000, the first second after all joined",
        controller_frames(100_000, round(fps) - 2, settle_s=0.0),
        round(fps) - 2,
    )
    return [
        core_1,
        one,
        hundred,
        ten_k,
        mixed_10k,
        core,
        hundred_k,
        with_ratio(
            BenchRow(name, "update N=100000 / N=10000", hundred_k.ms, hundred_k.p95_ms, repeat),
            ten_k,
            "~10 (linear)",
        ),
        with_ratio(mixed_100k, mixed_10k, "~10 (linear)"),
        joining,
        row(
            name,
            "update+outputs N=100000",
            controller_frames(100_000, repeat, outputs=True),
            repeat,
        ),
    ]


STAGES["controller"] = bench_controller


class _PacedFrames(FrameSource):
    """Frames rendered beforehand, handed out at their own timestamps on the wall clock: a
    camera costs the host no rendering, so the live loop is measured on its own work. Played
    ``loops`` times (later loops' times shifted on); :attr:`captured` maps each frame's time
    to when it was handed out (``time.monotonic``)."""

    def __init__(self, frames: list[Frame], camera: CameraModel, loops: int = 1) -> None:
        self.frames, self.camera, self.name, self.dropped = frames, camera, "paced", 0
        self.loops, self.captured = loops, dict[float, float]()

    def __iter__(self) -> Iterator[Frame]:
        from dataclasses import replace as shifted

        period = self.frames[-1].t - self.frames[0].t + (self.frames[1].t - self.frames[0].t)
        pacing = WallClockPacing()
        for k in range(self.loops):
            for frame in self.frames:
                frame = shifted(frame, t=frame.t + k * period) if k else frame
                pacing.wait_until_due(frame.t)
                self.captured[frame.t] = time.monotonic()
                yield frame

    def close(self) -> None:
        self.frames, self.loops = self.frames[:2], 1


def _live_rows(case: str, loop: Any, fps: float, own_ms: float, own: str) -> list[BenchRow]:
    """A live run's rows: the tracking time per frame with the rates in and out, and the
    capture-to-send latency as a ratio of its p95 to one frame interval plus ``own_ms`` (the
    tracking's own time, named ``own``)."""
    summary = loop.summary()
    s, n = loop.stats, summary.frames_out
    bound = 1e3 / fps + own_ms
    return [
        BenchRow(
            "live",
            f"{case}: track per frame, {s.fps_in():.1f} fps in, {s.fps_out():.1f} out",
            summary.stage_p50_ms.get("track", float("nan")),
            1e3 * s.percentile("track", 95),
            n,
        ),
        BenchRow(
            "live",
            f"{case}: capture->send, {summary.dropped} stale skipped of {summary.frames_in}",
            summary.latency_p50_ms,
            summary.latency_p95_ms,
            n,
            f"frame interval + {own}",
            summary.latency_p95_ms / bound,
            f"p95 / (1/{fps:g} s + {own}) <= 1",
        ),
    ]


def bench_live(quick: bool) -> list[BenchRow]:
    """The live loop with a crowd of 20, capture-to-send latency against one frame interval
    plus the tracking's own time:

    * markers on a real-time synthetic 60 fps 1280x720 source (frames rendered beforehand);
    * the pose model on a 1920x1080 30 fps video file played in real time, decoded as
      ``fanfive live VIDEO`` decodes it: a rendered clip of the synthetic performer (4 s,
      looped; 2 s with ``quick``), the model's own time being the median of the landmark
      model's ``session.run`` calls in that run; with :data:`LIVE_MODEL_CASES` in turn (the
      full landmark model on its default two threads, on one thread as before, and lite).
    """
    rows = _live_markers(quick)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="fanfive-bench-live-") as folder:
        for landmarks, threads in LIVE_MODEL_CASES:
            rows += _live_model(quick, landmarks, threads, Path(folder))
    return rows


def _live_markers(quick: bool) -> list[BenchRow]:
    import itertools

    from fanfive.capture.sources.base import open_source
    from fanfive.control.crowd.simulated import SimulatedCrowd
    from fanfive.control.live.loop import LiveLoop
    from fanfive.control.live.outputs import VmcOutput
    from fanfive.control.live.session import SessionSettings
    from fanfive.control.live.show import build_pipeline
    from fanfive.control.outputs.vmc import VmcSender
    from fanfive.control.serving.transport import SimulatedTransport

    fps, seconds = 60.0, 4.0 if quick else 8.0
    spec = f"synthetic:seconds={seconds},fps={fps:g},size=1280x720,pitch=6,script=session"
    with open_source(spec) as rendered:
        frames = list(itertools.islice(rendered, int(seconds * fps)))
        camera = rendered.camera
    source = _PacedFrames(frames, camera)
    crowd = SimulatedCrowd(20)
    pipeline = build_pipeline(SessionSettings(source=spec, crowd=20), camera, crowd)
    # A VMC receiver nobody runs: the datagrams still leave through the loopback.
    vmc = VmcOutput(VmcSender("127.0.0.1", 39539))
    loop = LiveLoop(source, pipeline, [vmc], SimulatedTransport(crowd))
    loop.run()
    track = loop.summary().stage_p50_ms.get("track", float("nan"))
    return _live_rows("markers 1280x720 60 fps", loop, fps, track, "track")


LIVE_MODEL_SIZE, LIVE_MODEL_FPS, LIVE_MODEL_CLIP_S = (1920, 1080), 30.0, 4.0
"""``bench live``'s pose-model case: 1080p at 30 fps from a clip of this many seconds."""
LIVE_MODEL_CASES: tuple[tuple[str, int | None], ...] = (("full", None), ("full", 1), ("lite", None))
"""(landmark model, onnxruntime threads; None: the model's default) of each pose-model run."""


def _live_model(quick: bool, landmarks: str, threads: int | None, folder: Path) -> list[BenchRow]:
    from fanfive.capture.sources.base import open_source
    from fanfive.capture.synthetic.recording import write_recording
    from fanfive.capture.synthetic.source import SynthOptions
    from fanfive.control.crowd.simulated import SimulatedCrowd
    from fanfive.control.live.loop import LiveLoop
    from fanfive.control.live.outputs import VmcOutput
    from fanfive.control.live.pipeline import LivePipeline
    from fanfive.control.live.session import SessionSettings
    from fanfive.control.live.show import placement_for_show
    from fanfive.control.outputs.vmc import VmcSender
    from fanfive.control.serving.transport import SimulatedTransport
    from fanfive.pose.filter.point_filter import PointFilter
    from fanfive.pose.model.blazepose import BlazePoseModel, default_threads
    from fanfive.pose.model.six_points import ModelPointsTracker

    (w, h), fps = LIVE_MODEL_SIZE, LIVE_MODEL_FPS
    seconds = 2.5 if quick else 8.0
    video = folder / "video.mp4"
    if not video.is_file():
        clip = LIVE_MODEL_CLIP_S / 2 if quick else LIVE_MODEL_CLIP_S
        opts = SynthOptions(seconds=clip, fps=fps, size=f"{w}x{h}", script="show")
        write_recording(folder, opts, progress=False)
    sessions: list[_TimedSession] = []

    def timed(name: str, session: Any) -> Any:
        if name == "detection":
            return session
        sessions.append(_TimedSession(session))
        return sessions[-1]

    model = BlazePoseModel(landmarks, threads, wrap_session=timed)
    tracker = ModelPointsTracker(model=model)
    source = open_source(str(video), realtime=True, loop=True)
    crowd = SimulatedCrowd(20)
    settings = SessionSettings(source=str(video), method="model", crowd=20)
    pipeline = LivePipeline(
        tracker.measure,
        PointFilter("model", camera=source.camera),
        placement_for_show(settings, crowd),
        reset_measure=tracker.reset,
    )
    vmc = VmcOutput(VmcSender("127.0.0.1", 39539))
    loop = LiveLoop(source, pipeline, [vmc], SimulatedTransport(crowd), seconds=seconds)
    wall0, cpu0 = time.monotonic(), time.process_time()
    try:
        loop.run()
    finally:
        source.close()
    cores = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    own = statistics.median(sessions[0].times) if sessions[0].times else float("nan")
    used = threads or default_threads(landmarks)
    case = f"model {landmarks} x{used} {w}x{h}@{fps:g} video"
    times = sessions[0].times
    return [
        *_live_rows(case, loop, fps, own, "session.run"),
        # How much CPU the show got (every thread: decoding, the model's pool, the rest): well
        # under 2 cores with frames skipped means other processes held the machine.
        _summary_row(
            "live", f"{case}: landmark session.run; {cores:.2f} cores busy", times, len(times)
        ),
    ]


STAGES["live"] = bench_live


class _PacedMjpegCamera:
    """A stand-in for an MJPEG webcam (the ``cv2.VideoCapture`` API as OpenCV's V4L2 backend
    gives it): frame ``i`` is ready at ``i / fps`` seconds after opening, and a read waits for
    the next frame; read late, it gets the newest frame ready, those before it gone as a
    camera's are (never a backlog in a burst). Read raw (convert RGB off) a frame is the JPEG as
    a flat uint8 buffer, otherwise OpenCV's decoding of it. The frames repeat for as long as it
    is read."""

    def __init__(self, jpegs: list[bytes], fps: float) -> None:
        self.jpegs, self.fps, self.raw = jpegs, fps, False
        self.start, self.count = time.monotonic(), 0

    def isOpened(self) -> bool:
        return True

    def set(self, prop: int, value: float) -> bool:
        import cv2

        if prop == cv2.CAP_PROP_CONVERT_RGB:
            self.raw = not value
        return True

    def read(self) -> tuple[bool, Any]:
        import cv2
        import numpy as np

        elapsed = time.monotonic() - self.start
        if (delay := self.count / self.fps - elapsed) > 0:
            time.sleep(delay)
        else:
            self.count = max(self.count, math.floor(elapsed * self.fps))
        data = np.frombuffer(self.jpegs[self.count % len(self.jpegs)], np.uint8)[None, :]
        self.count += 1
        return True, data if self.raw else cv2.imdecode(data, cv2.IMREAD_COLOR)

    def release(self) -> None:
        pass


JPEG_QUALITY = 85
"""The MJPEG quality of the stand-in webcam (webcams send about 80-90)."""


def bench_record(quick: bool) -> list[BenchRow]:
    """The live show at 1280x720, 60 fps from an MJPEG webcam (a paced stand-in fed rendered
    frames) with tracking and a crowd of 6: without recording, recording the camera's own JPEGs
    (the default), and recording HuffYUV (what a camera without MJPEG gets)."""
    import itertools
    import tempfile
    from pathlib import Path

    import cv2

    from fanfive.capture.sources.base import open_source
    from fanfive.capture.sources.webcam import WebcamSource
    from fanfive.control.crowd.simulated import SimulatedCrowd
    from fanfive.control.live.loop import LiveLoop
    from fanfive.control.live.recording import SessionRecorder
    from fanfive.control.live.recording_video import VIDEO_NAME
    from fanfive.control.live.session import SessionSettings
    from fanfive.control.live.show import build_pipeline
    from fanfive.control.serving.transport import SimulatedTransport

    fps, seconds = 60.0, 3.0 if quick else 10.0
    spec = f"synthetic:seconds=4,fps={fps:g},size=1280x720,pitch=6,script=session"
    with open_source(spec) as rendered:
        images = [f.image for f in itertools.islice(rendered, int(4 * fps))]
        camera = rendered.camera
    quality = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
    jpegs = [cv2.imencode(".jpg", im, quality)[1].tobytes() for im in images]
    settings = SessionSettings(source="webcam:0", crowd=6)

    def show(record: str) -> tuple[BenchRow, float]:
        crowd = SimulatedCrowd(6)
        cam = _PacedMjpegCamera(jpegs, fps)
        source = WebcamSource(camera=camera, opener=lambda *a: cam, keep_jpeg=record != "ffvhuff")
        pipeline = build_pipeline(settings, camera, crowd)
        with tempfile.TemporaryDirectory() as tmp:
            recorder = None
            if record:
                recorder = SessionRecorder(Path(tmp) / "rec", camera, settings.to_toml())
            loop = LiveLoop(
                source, pipeline, [], SimulatedTransport(crowd), recorder, seconds=seconds
            )
            summary = loop.run()
            captured = source.delivered + source.dropped  # the camera's frames until the end
            if recorder is None:
                case = f"no recording: {summary.frames_out} of {captured} frames processed"
                return row_of(case, summary), float("nan")
            size = (recorder.dir / VIDEO_NAME).stat().st_size
            per_minute = size / recorder.written * fps * 60 / 1e9 if recorder.written else 0.0
            case = (
                f"recording {record}: {recorder.written} of {captured} frames recorded "
                f"({source.dropped} dropped in the source, {recorder.unrecorded} by the "
                "recorder), "
                f"{summary.frames_out} processed, {per_minute:.2f} GB a minute"
            )
            return row_of(case, summary), recorder.written / captured

    def row_of(case: str, summary: Any) -> BenchRow:
        return BenchRow(
            "record", case, summary.latency_p50_ms, summary.latency_p95_ms, summary.frames_out
        )

    bare, _ = show("")
    rows = [bare, *(_killed_recording(coding, 2.0 if quick else 6.0) for coding in ("", "85"))]
    for record in ("MJPEG", "ffvhuff"):
        measured, share = show(record)
        rows.append(
            replace(
                measured,
                reference="recorded / captured",
                ratio=share,
                goal="recorded / captured = 1",
            )
        )
    return rows


LATENESS_KNOWN_S = 1.0
"""How recent the pipeline's last take must be for its lateness to be told beside a kill's
loss (:func:`_killed_recording`)."""


def _killed_recording(mjpeg: str, seconds: float) -> BenchRow:
    """``fanfive live synthetic:... --record`` at 720p30 with a crowd of 6, killed (SIGKILL)
    ``seconds`` after its first recorded frame: at most how much video before the kill is lost,
    the kill's time on the frames' time base less the last recorded frame's. A bound: the paced
    source never delivers a frame before its time, and the newest frame it delivered may be
    older than the kill by how late it ran, which it does not record. The row also tells that
    lateness at the pipeline's last take when the take came within :data:`LATENESS_KNOWN_S` of
    the kill (an estimate only: a source behind catches up, by 4.7 s within a second on a
    loaded CI host, where subtracting it read -4.7 s lost)."""
    import os
    import signal
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from fanfive.capture.camera_model import CameraModel as Camera
    from fanfive.control.live.recorded import RecordedVideo, read_recording

    source = "synthetic:seconds=60,fps=30,size=1280x720,pitch=6,script=session"
    source += f",mjpeg={mjpeg}" if mjpeg else ""
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "rec"
        command = [sys.executable, "-m", "fanfive.control", "-q", "live", source, "--crowd", "6"]
        proc = subprocess.Popen(
            [*command, "--record", str(rec)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        stamps = rec / "video.timestamps.csv"
        try:
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline:
                if stamps.is_file() and stamps.stat().st_size > 20:
                    break
                time.sleep(0.02)
            time.sleep(seconds)
            killed = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        clock, t0 = map(float, (rec / "clock.csv").read_text().splitlines()[1].split(","))
        recording = read_recording(rec)
        video = RecordedVideo(recording, Camera.load(rec / "camera.yaml"))
        last = [f.t for f in video.frames()][-1]
        kill = killed - (clock - t0)  # on the frames' time base
        lost_s = kill - last
        lateness = "no frame processed in the last second"
        if len(recording.processed_t):
            taken = recording.processed_taken[-1]
            if kill - taken <= LATENESS_KNOWN_S:
                late = taken - recording.processed_t[-1]
                lateness = f"the source {late:.3f} s late at the pipeline's last take"
    coding = f"camera JPEGs, quality {mjpeg}" if mjpeg else "HuffYUV"
    return BenchRow(
        "record",
        f"SIGKILL of live --record 720p30 ({coding}): seconds of video lost before the kill, "
        f"at most ({lateness})",
        1e3 * lost_s,
        1e3 * lost_s,
        1,
        "1 s",
        lost_s,
        "lost <= 1 s",
    )


STAGES["record"] = bench_record


WEB_CLIENTS = (8, 16, 32, 64, 96, 128)
"""``bench web``'s numbers of clients (``quick``: up to 64)."""
WEB_FPS, WEB_WINDOW_S = 30.0, 4.0
"""The show's rate; how long each step is measured (from a second after all clients joined)."""


def bench_web(quick: bool) -> list[BenchRow]:
    """Browser participants, measured where the clients receive: a live show (markers on a
    paced synthetic 30 fps 640x360 source, frames rendered beforehand) with its web page, and
    in turn 8 ... 128 clients speaking viser's websocket protocol from processes of their own
    (:mod:`fanfive.control.web.load`). Per step: the clients' copy-update rates (kept: the
    slowest client at >= 90 % of the show's 30 Hz), the web process's CPU per client and per
    update delivered, the latency from the performer's frame being captured to its copy
    reaching a client (matched by the bone positions' digest; goal p95 <= 2 frame intervals)
    and the web's part of it (from the show handing the frame to the page), and how soon a closed
    client leaves the participant table (goal <= 2 s). Last, participant input: the show's
    frame rate with 64 OSC participants (head and hand at 60 Hz each, from a process of their
    own, into the show's listener) and 64 clients reporting their cameras at 60 Hz, against
    the same show with neither, measured in turn in the same run (goal >= 80 %)."""
    import itertools
    import threading

    import numpy as np

    from fanfive.capture.sources.base import open_source
    from fanfive.control.live.loop import LiveLoop
    from fanfive.control.live.session import SessionSettings
    from fanfive.control.live.show import build_pipeline
    from fanfive.control.participants.live_table import LiveParticipants
    from fanfive.control.participants.osc import ParticipantsListener
    from fanfive.control.serving.transport import TableFeed
    from fanfive.control.web.body import copy_joints
    from fanfive.control.web.bridge import WEB_PREFIX, WebParticipants
    from fanfive.control.web.load import (
        ClientsPlan,
        copy_digests,
        run_clients,
        run_osc_senders,
    )

    steps = [n for n in WEB_CLIENTS if n <= 64] if quick else list(WEB_CLIENTS)
    spec = f"synthetic:seconds=4,fps={WEB_FPS:g},size=640x360,pitch=6,script=session"
    with open_source(spec) as rendered:
        frames = list(itertools.islice(rendered, int(4 * WEB_FPS)))
        camera = rendered.camera
    source = _PacedFrames(frames, camera, loops=1000)
    table = LiveParticipants(max_participants=max(steps) + 64)
    web = WebParticipants(table, "127.0.0.1", 0, max_participants=max(steps))
    listener = ParticipantsListener("127.0.0.1", 0, table=table).start()
    sent: dict[float, tuple[tuple[str, ...], np.ndarray]] = {}
    handed: dict[float, float] = {}

    class Probe:
        """Keeps every frame's browser copies and when the show handed them to the page."""

        def send(self, result: Any) -> None:
            copies = result.copies
            if copies is not None and len(copies):
                ids = np.array(copies.ids, dtype=str)
                rows = np.flatnonzero(np.char.startswith(ids, WEB_PREFIX))
                sent[result.t] = tuple(ids[rows]), copy_joints(copies, rows).astype(np.float32)
                handed[result.t] = time.monotonic()

        def close(self) -> None:
            pass

    # copies in front of their participants: booths would cap the show at 64 copies
    pipeline = build_pipeline(SessionSettings(source=spec, placement="in_front"), camera)
    loop = LiveLoop(source, pipeline, [Probe(), web], TableFeed(table))
    show = threading.Thread(target=loop.run, name="show", daemon=True)
    show.start()
    rows: list[BenchRow] = []
    interval = 1.0 / WEB_FPS
    try:
        for n in steps:
            sent.clear()
            handed.clear()
            plan = ClientsPlan(web.port, n, WEB_WINDOW_S)
            process, report = run_clients(plan)
            polls = [_table_poll(table, web._process.pid)]
            clients_cpu = [(polls[0][0], process.cpu_seconds())]
            while not report.poll(0.05):
                polls.append(_table_poll(table, web._process.pid))
                clients_cpu.append((polls[-1][0], process.cpu_seconds()))
            (a, b), records = report.recv()
            process.join(timeout=10)
            inside = [p for p in polls if a <= p[0] <= b]
            rates = np.array([sum(a <= t <= b for t in r.arrived) for r in records]) / (b - a)
            out = sum(a <= source.captured.get(t, 0.0) <= b for t in sent) / (b - a)
            span = inside[-1][0] - inside[0][0]
            web_cpu = (inside[-1][1] - inside[0][1]) / span
            show_cpu = (inside[-1][2] - inside[0][2]) / span
            theirs = [c for t, c in clients_cpu if inside[0][0] <= t <= inside[-1][0]]
            per_update_ms = 1e3 * web_cpu / max(float(rates.sum()), 1e-9)
            kept = rates.min() >= 0.9 * WEB_FPS
            rows.append(
                BenchRow(
                    "web",
                    f"{n} clients: copy updates/s per client min {rates.min():.1f} median "
                    f"{np.median(rates):.1f} (show out {out:.1f} fps; kept at 30 Hz: "
                    f"{'yes' if kept else 'no'}); web process {100 * web_cpu:.0f} % of a core, "
                    f"{100 * web_cpu / n:.2f} % per client, {per_update_ms:.2f} ms per update "
                    f"delivered (at 30 Hz: {3 * per_update_ms:.1f} % of a core per client); "
                    f"show process {100 * show_cpu:.0f} %; the clients' "
                    f"{len(process.processes)} processes "
                    f"{100 * (theirs[-1] - theirs[0]) / span:.0f} %",
                    float(np.median(rates)),
                    float(rates.min()),
                    n,
                    goal="min >= 27 updates/s with 64 clients",
                )
            )
            for case, start, goal in (
                ("performer frame captured -> copy at a client", source.captured, True),
                ("of which the web's part: show hands it to the page -> client", handed, False),
            ):
                latency = _web_latency(records, sent, start, handed, copy_digests)
                if latency.size:
                    p95 = float(np.percentile(latency, 95))
                    ratio = ("2 frame intervals", p95 / (2e3 * interval), "p95 / (2 / 30 s) <= 1")
                    rows.append(
                        BenchRow(
                            "web",
                            f"{n} clients: {case} ({latency.size} updates matched)",
                            float(np.median(latency)),
                            p95,
                            int(latency.size),
                            *(ratio if goal else ()),
                        )
                    )
            # The client that closed early (the first given its id).
            first = next((r for r in records if math.isfinite(r.closed_at)), records[0])
            # The table once more now that every client has finished: the last look may have
            # come before the closing client stamped its close. A loaded machine may drop the
            # client after the others have finished: keep looking.
            polls.append(_table_poll(table, web._process.pid))
            deadline = time.monotonic() + 10
            while first.pid in polls[-1][3] and time.monotonic() < deadline:
                time.sleep(0.05)
                polls.append(_table_poll(table, web._process.pid))
            gone = [t for t, _, _, ids in polls if t >= first.closed_at and first.pid not in ids]
            left = (gone[0] - first.closed_at) * 1e3 if gone and first.pid else float("nan")
            rows.append(
                BenchRow(
                    "web",
                    f"{n} clients: a closed client leaves the table",
                    left,
                    left,
                    1,
                    goal="<= 2000 ms",
                )
            )
            end = time.monotonic() + 10
            while table.present() and time.monotonic() < end:
                time.sleep(0.1)
        rows.append(_input_load_row(loop, listener, web.port, run_clients, run_osc_senders))
    finally:
        loop.stop()
        show.join(timeout=30)
        listener.close()
    return rows


def _table_poll(table: Any, web_pid: int) -> tuple[float, float, float, frozenset[str]]:
    """One look at the run: (monotonic s, the web process's CPU s, this process's CPU s, the
    participant ids the table holds now)."""
    from fanfive.control.web.load import cpu_seconds

    now = time.monotonic()
    return now, cpu_seconds(web_pid), time.process_time(), frozenset(table.snapshot(now).ids)


def _input_load_row(
    loop: Any, listener: Any, web_port: int, run_clients: Any, run_osc_senders: Any
) -> BenchRow:
    """The show's frames out per second with 64 OSC and 64 browser participants at 60 Hz
    against the same show without them, one window after the other; and the CPU the OSC
    listener's own process took meanwhile."""
    from fanfive.control.web.load import ClientsPlan, cpu_seconds

    def counted(until: Callable[[], bool]) -> list[tuple[float, float, float]]:
        def now() -> tuple[float, float, float]:
            return time.monotonic(), loop.stats.frames_out, cpu_seconds(listener.pid)

        samples = [now()]
        while not until():
            time.sleep(0.05)
            samples.append(now())
        return samples

    def rate(samples: list[tuple[float, float, float]], a: float, b: float, k: int = 1) -> float:
        inside = [s for s in samples if a <= s[0] <= b]
        return (inside[-1][k] - inside[0][k]) / (inside[-1][0] - inside[0][0])

    t0 = time.monotonic()
    idle = counted(lambda: time.monotonic() > t0 + WEB_WINDOW_S)
    unloaded = rate(idle, t0, t0 + WEB_WINDOW_S)
    senders = run_osc_senders(listener.address[1], 64, 60.0, 120.0)
    process, report = run_clients(ClientsPlan(web_port, 64, WEB_WINDOW_S, camera_hz=60.0))
    busy = counted(lambda: bool(report.poll(0)))
    (a, b), _ = report.recv()
    process.join(timeout=10)
    accepted = listener.stats.accepted
    senders.terminate()
    senders.join(timeout=10)
    loaded = rate(busy, a, b)
    return BenchRow(
        "web",
        f"show fps out with 64 OSC + 64 browser participants at 60 Hz ({accepted} OSC "
        f"messages accepted; the listener's process {100 * rate(busy, a, b, 2):.0f} % of a "
        f"core) vs none: {loaded:.1f} vs {unloaded:.1f}",
        loaded,
        loaded,
        1,
        "the same show without participant input",
        loaded / unloaded,
        ">= 0.8",
    )


def _web_latency(
    records: list[Any],
    sent: dict[float, tuple[tuple[str, ...], Any]],
    start: dict[float, float],
    handed: dict[float, float],
    digests: Callable[[Any], list[bytes]],
) -> Any:
    """Milliseconds from each frame's ``start`` (its capture, or when the show handed it to
    the page; keyed by frame time) to its copy's arrival at each client, for every update whose
    digest matches a frame the show sent that client. A pose that comes again (the source
    loops) has one digest for several frames: an update is the latest of them handed to the
    page before it arrived."""
    import bisect

    import numpy as np

    frames: dict[tuple[str, bytes], list[tuple[float, float]]] = {}
    handed_ones = [(t, frame) for t, frame in list(sent.items()) if t in handed]
    for t, (ids, joints) in sorted(handed_ones, key=lambda item: handed[item[0]]):
        for pid, digest in zip(ids, digests(joints), strict=True):
            frames.setdefault((pid, digest), []).append((handed[t], start[t]))
    out = []
    for r in records:
        for arrived, d in zip(r.arrived, r.digests, strict=True):
            candidates = frames.get((r.pid, d), [])
            k = bisect.bisect_right(candidates, (arrived, float("inf"))) - 1
            if k >= 0:
                out.append(1e3 * (arrived - candidates[k][1]))
    return np.array(out)


STAGES["web"] = bench_web


def bench_scale(quick: bool) -> list[BenchRow]:
    """Past one machine: edges through NATS on this one (:mod:`.bench_scale`)."""
    from .bench_scale import scale_rows

    return scale_rows(quick)


STAGES["scale"] = bench_scale
