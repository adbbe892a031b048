"""How accurate the marker path is: rendered markers with known poses, measured by every method.

:func:`render_markers` draws flat markers at exact camera-frame poses (4× supersampled, then
Gaussian blur and noise, as a webcam would see them), so each marker's true centre is known to
the micrometre. :func:`marker_accuracy` measures, on the same frames and in the same run,
fanfive's marker stage (:class:`~fanfive.pose.markers.detection.MarkerTracker`, raw per-frame
output) and bare OpenCV (``detectMarkers`` with each ``CORNER_REFINE_*`` then
``SOLVEPNP_IPPE_SQUARE``, the lower-error solution), by distance and marker size: median and
95th-percentile 3D error of the marker centre, detection rate and time per frame.
:func:`fusion_accuracy` shows what fusing several markers on one body point gains over each marker
alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import N_POINTS
from fanfive.pose.markers.detection import (
    REFINEMENTS,
    MarkerDetector,
    MarkerTracker,
    best_solution,
    marker_poses,
)
from fanfive.pose.markers.marker_set import MarkerSet

SUPERSAMPLE = 4
_TEXELS_PER_CELL = 40
_WHITE, _BLACK, _BACKGROUND = 235.0, 25.0, 120.0


def render_markers(
    camera: CameraModel,
    marker_set: MarkerSet,
    rows: np.ndarray,
    rotations: np.ndarray,
    centres: np.ndarray,
    blur_px: float = 1.0,
    noise: float = 2.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A (H, W, 3) uint8 BGR image of markers of ``marker_set`` at exact poses.

    Args:
        rows: (K,) row in the marker set of each marker drawn (its id and size).
        rotations: (K, 3, 3) marker axes (x right, y up, z out of the face) to OpenCV camera
            axes.
        centres: (K, 3) marker centres, OpenCV camera frame, metres.
        blur_px: Gaussian blur sigma in pixels (lens and motion softness).
        noise: Gaussian pixel noise sigma in grey levels.

    Each marker is printed with a white quiet zone one cell wide. Lens distortion is ignored
    (the camera model's distortion should be zero).
    """
    w, h = camera.image_size
    img = np.full((h, w), _BACKGROUND, np.float32)
    ss = SUPERSAMPLE
    far_first = np.argsort(-np.asarray(centres)[:, 2])
    for i in far_first:
        _draw_marker(img, camera, marker_set, int(rows[i]), rotations[i], centres[i], ss)
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if noise > 0:
        rng = np.random.default_rng() if rng is None else rng
        img = np.asarray(img) + np.asarray(rng.normal(0.0, noise, img.shape), np.float32)
    gray = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def _draw_marker(
    img: np.ndarray,
    camera: CameraModel,
    marker_set: MarkerSet,
    row: int,
    r: np.ndarray,
    c: np.ndarray,
    ss: int,
) -> None:
    dictionary = marker_set.cv_dictionary
    cells = int(dictionary.markerSize) + 2
    side_tex = cells * _TEXELS_PER_CELL
    marker = cv2.aruco.generateImageMarker(
        dictionary, int(marker_set.ids[row]), side_tex, borderBits=1
    )
    margin = _TEXELS_PER_CELL
    tex = np.full((side_tex + 2 * margin, side_tex + 2 * margin), 255, np.uint8)
    tex[margin : margin + side_tex, margin : margin + side_tex] = marker
    tex_f = (_BLACK + (tex.astype(np.float32) / 255.0) * (_WHITE - _BLACK)).astype(np.float32)
    size = float(marker_set.sizes[row])
    # Marker plane (X, Y in metres, centre 0, y up) to continuous texel coordinates.
    s = side_tex / size
    tex_from_plane = np.array(
        [[s, 0, margin - 0.5 + side_tex / 2], [0, -s, margin - 0.5 + side_tex / 2], [0, 0, 1]]
    )
    img_from_plane = camera.matrix @ np.column_stack([r[:, 0], r[:, 1], c])
    # Region of the image the marker and its quiet zone cover.
    full = size * (cells + 2) / cells / 2
    quad = np.array([[-full, full, 1], [full, full, 1], [full, -full, 1], [-full, -full, 1]])
    px = (img_from_plane @ quad.T).T
    px = px[:, :2] / px[:, 2:3]
    h, w = img.shape
    x0, y0 = (max(0, math.floor(v) - 2) for v in px.min(axis=0))
    x1 = min(w, math.ceil(px[:, 0].max()) + 3)
    y1 = min(h, math.ceil(px[:, 1].max()) + 3)
    if x1 <= x0 or y1 <= y0:
        return
    # Supersampled ROI pixel (i, j) has its centre at image x = x0 + (i + 0.5) / ss - 0.5.
    roi_from_img = np.array(
        [[ss, 0, ss * (0.5 - x0) - 0.5], [0, ss, ss * (0.5 - y0) - 0.5], [0, 0, 1]]
    )
    roi_from_tex = roi_from_img @ img_from_plane @ np.linalg.inv(tex_from_plane)
    size_ss = ((x1 - x0) * ss, (y1 - y0) * ss)
    big = cv2.resize(img[y0:y1, x0:x1], size_ss, interpolation=cv2.INTER_NEAREST)
    cv2.warpPerspective(
        tex_f,
        roi_from_tex,
        size_ss,
        dst=big,
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_TRANSPARENT,
    )
    img[y0:y1, x0:x1] = cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)


def random_marker_poses(
    rng: np.random.Generator, camera: CameraModel, distance: float, n: int, max_tilt: float = 0.6
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` marker poses spread over the view on a grid, at ``distance`` ± 5 % metres.

    Each faces the camera, tilted by up to ``max_tilt`` radians about a random in-plane axis
    and turned about its normal at random. Returns rotations (n, 3, 3) and centres (n, 3).
    """
    cols = math.ceil(math.sqrt(n * 1.8))
    rows_ = math.ceil(n / cols)
    w, h = camera.image_size
    u = (np.arange(n) % cols + 0.5) / cols
    v = (np.arange(n) // cols + 0.5) / rows_
    z = distance * (1.0 + rng.uniform(-0.05, 0.05, n))
    px = np.column_stack([(0.1 + 0.8 * u) * w, (0.15 + 0.7 * v) * h])
    px += rng.uniform(-0.03, 0.03, (n, 2)) * [w, h]
    x = (px[:, 0] - camera.cx) / camera.fx * z
    y = (px[:, 1] - camera.cy) / camera.fy * z
    centres = np.column_stack([x, y, z])
    # A marker facing the camera has its z axis toward the camera: flip about x.
    facing = Rotation.from_euler("x", np.pi)
    axis_angle = rng.uniform(0, 2 * np.pi, n)
    tilt = rng.uniform(0, max_tilt, n)
    tilt_rot = Rotation.from_rotvec(
        np.column_stack([np.cos(axis_angle), np.sin(axis_angle), np.zeros(n)]) * tilt[:, None]
    )
    spin = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi, (n, 1)))
    rots = (tilt_rot * facing * spin).as_matrix()
    return rots, centres


@dataclass(frozen=True)
class AccuracyRow:
    """One method on one (distance, marker size) cell; errors in millimetres.

    ``bias_mm`` is the median signed range error (measured minus true distance from the
    camera): positive when markers look smaller, hence farther, than they are.
    """

    distance: float
    size: float
    method: str
    median_mm: float
    p95_mm: float
    bias_mm: float
    detection_rate: float
    ms: float
    subpix_time_ratio: float


METHODS = ("fanfive", *(f"opencv-{name}" for name in REFINEMENTS if name != "fanfive"))
"""fanfive's marker stage and bare OpenCV with each of its corner refinements."""


Runner = Callable[[Frame], tuple[np.ndarray, np.ndarray]]
"""A frame to (point indices, (n, 3) world positions of those points' marker centres)."""


def _bare_opencv(refinement: str, marker_set: MarkerSet, camera: CameraModel) -> Runner:
    detector = MarkerDetector(marker_set, refinement)

    def run(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        poses = marker_poses(detector.detect(frame.image), marker_set, camera)
        choice = best_solution(poses)
        centres = poses.translations[np.arange(len(choice)), choice]
        return marker_set.points[poses.detections.rows], camera.camera_to_world(centres)

    return run


def _fanfive(marker_set: MarkerSet, camera: CameraModel) -> Runner:
    tracker = MarkerTracker(marker_set)

    def run(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        points = tracker.measure(frame.image, camera, frame.t).points
        seen = np.flatnonzero(points.confidence > 0)
        return seen, points.positions[seen]

    return run


FULLY_VISIBLE = 0.999
"""A marker counts for the detection rate when this fraction of its black square is in view."""


def marker_accuracy(
    distances: tuple[float, ...] = (1.5, 2.5, 3.5),
    sizes: tuple[float, ...] = (0.08, 0.10, 0.12),
    frames: int = 20,
    resolution: tuple[int, int] = (1280, 720),
    horizontal_fov_deg: float = 70.0,
    blur_px: float = 1.0,
    noise: float = 2.0,
    seed: int = 0,
    methods: tuple[str, ...] = METHODS,
) -> list[AccuracyRow]:
    """Every method on the same synthetic recordings (fanfive's scripted performer wearing the
    default six markers, ``synthetic`` source), one recording per (distance, marker size).

    ``frames`` frames spread over the 10 s ``show`` script. Errors are 3D distances between
    the measured and the true marker centre (world frame) of every detected marker; the
    detection rate counts detections of fully visible markers. fanfive runs its whole stage
    (one marker per point, so the point is the marker centre); bare OpenCV runs
    ``detectMarkers`` with one ``CORNER_REFINE_*`` then ``SOLVEPNP_IPPE_SQUARE`` (lower-error
    solution). The time is the median per frame; ``subpix_time_ratio`` the median over frames
    of the method's time over ``opencv-subpix``'s on the same frame (NaN without it).
    """
    from fanfive.capture.sources.base import open_source

    out = []
    w, h = resolution
    for distance in distances:
        for size in sizes:
            spec = (
                f"synthetic:seconds=10,fps={frames / 10.0!r},size={w}x{h},"
                f"fov={horizontal_fov_deg!r},distance={distance!r},marker={size!r},"
                f"blur={blur_px!r},noise={noise!r},seed={seed}"
            )
            errors: dict[str, list[float]] = {m: [] for m in methods}
            ranges: dict[str, list[float]] = {m: [] for m in methods}
            times: dict[str, list[float]] = {m: [] for m in methods}
            found = dict.fromkeys(methods, 0)
            visible_total = 0
            with open_source(spec) as src:
                ms = MarkerSet.uniform("DICT_4X4_50", list(range(N_POINTS)), size)
                runners = {
                    m: _fanfive(ms, src.camera)
                    if m == "fanfive"
                    else _bare_opencv(m.removeprefix("opencv-"), ms, src.camera)
                    for m in methods
                }
                for i, frame in enumerate(src):
                    truth = src.truth_at(frame.t).positions
                    visible = src.last.visible >= FULLY_VISIBLE
                    visible_total += int(visible.sum())
                    # Each method goes first in turn: the first to touch a new image pays for
                    # bringing it into the cache.
                    for m in methods[i % len(methods) :] + methods[: i % len(methods)]:
                        t0 = time.perf_counter()
                        pts, est = runners[m](frame)
                        times[m].append(time.perf_counter() - t0)
                        found[m] += int(visible[pts].sum())
                        e = np.linalg.norm(est - truth[pts], axis=1)
                        errors[m].extend(e.tolist())
                        origin = src.camera.world_from_camera[:3, 3]
                        signed = np.linalg.norm(est - origin, axis=1) - np.linalg.norm(
                            truth[pts] - origin, axis=1
                        )
                        ranges[m].extend(signed.tolist())
            for m in methods:
                e = np.array(errors[m]) * 1e3
                out.append(
                    AccuracyRow(
                        distance,
                        size,
                        m,
                        float(np.median(e)) if e.size else math.nan,
                        float(np.percentile(e, 95)) if e.size else math.nan,
                        float(np.median(ranges[m]) * 1e3) if e.size else math.nan,
                        found[m] / max(visible_total, 1),
                        float(np.median(times[m]) * 1e3),
                        float(np.median(np.array(times[m]) / np.array(times["opencv-subpix"])))
                        if "opencv-subpix" in times
                        else math.nan,
                    )
                )
    return out


def format_accuracy(rows: list[AccuracyRow]) -> str:
    lines = [
        f"{'dist m':>6} {'size m':>6} {'method':<18} {'median mm':>9} {'p95 mm':>8} "
        f"{'bias mm':>8} {'det %':>6} {'ms':>7}"
    ]
    for r in rows:
        lines.append(
            f"{r.distance:6.2f} {r.size:6.3f} {r.method:<18} {r.median_mm:9.2f} {r.p95_mm:8.2f} "
            f"{r.bias_mm:8.2f} {100 * r.detection_rate:6.1f} {r.ms:7.2f}"
        )
    return "\n".join(lines)


BELT_RADIUS_M = 0.15
BELT_YAWS = (-np.pi / 3, 0.0, np.pi / 3)
"""Three 0.10 m markers on a belt around the waist, facing front and 60° to either side (at
45° their white quiet zones would overlap the neighbours' black borders as seen from the
camera, and corrupt those edges)."""
FACING_MIN = 0.2
"""Markers seen more obliquely than arccos(this) (78°) are not drawn (the belt hides them)."""


def belt_marker_set(bodies: int = 3, size: float = 0.10) -> MarkerSet:
    """``bodies`` points (head, left hand, right hand, ...) each wearing a three-marker belt."""
    n = len(BELT_YAWS)
    yaw = np.tile(BELT_YAWS, bodies)
    offsets = BELT_RADIUS_M * np.column_stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)])
    rots = Rotation.from_euler("y", yaw[:, None]).as_matrix()
    return MarkerSet(
        "DICT_4X4_50",
        np.arange(bodies * n),
        np.repeat(np.arange(bodies), n),
        np.full(bodies * n, size),
        offsets,
        rots,
    )


@dataclass(frozen=True)
class FusionRow:
    """3D error of a belt point (mm): one marker alone against all markers fused, on the same
    samples (those where that one marker is detected); ``method`` "fused" uses every sample."""

    distance: float
    method: str
    median_mm: float
    p95_mm: float
    fused_median_mm: float
    fused_p95_mm: float
    detection_rate: float


def fusion_accuracy(
    distances: tuple[float, ...] = (1.5, 2.5, 3.5),
    frames: int = 20,
    resolution: tuple[int, int] = (1280, 720),
    horizontal_fov_deg: float = 70.0,
    blur_px: float = 1.0,
    noise: float = 2.0,
    seed: int = 1,
) -> list[FusionRow]:
    """Three belts per frame, turned up to ±35° about y and tilted up to 15°: the fused point
    (all visible markers of a belt) against each marker alone (through its own offset)."""
    camera = CameraModel.from_fov(*resolution, math.radians(horizontal_fov_deg))
    rng = np.random.default_rng(seed)
    bodies = 3
    full = belt_marker_set(bodies)
    names = ("fused", "single left", "single front", "single right")
    trackers = [MarkerTracker(full)]
    for j in range(len(BELT_YAWS)):
        keep = np.arange(bodies) * len(BELT_YAWS) + j
        trackers.append(
            MarkerTracker(
                MarkerSet(
                    full.dictionary,
                    full.ids[keep],
                    full.points[keep],
                    full.sizes[keep],
                    full.offsets[keep],
                    full.rotations[keep],
                )
            )
        )
    out = []
    for distance in distances:
        errors = np.full((frames, bodies, len(names)), np.nan)  # metres, NaN: not seen
        for f in range(frames):
            body_r, body_c = random_marker_poses(rng, camera, distance, bodies, max_tilt=0.25)
            turn = Rotation.from_euler("y", rng.uniform(-0.6, 0.6, (bodies, 1))).as_matrix()
            body_r = body_r @ turn
            rows = full.points  # marker m belongs to body full.points[m]
            r_cm = body_r[rows] @ full.rotations
            c_cm = body_c[rows] + np.einsum("kij,kj->ki", body_r[rows], full.offsets)
            facing = -np.einsum("ki,ki->k", r_cm[:, :, 2], c_cm) / np.linalg.norm(c_cm, axis=1)
            visible = np.flatnonzero(facing > FACING_MIN)
            image = render_markers(
                camera, full, visible, r_cm[visible], c_cm[visible], blur_px, noise, rng
            )
            truth = camera.camera_to_world(body_c)
            for k, tracker in enumerate(trackers):
                tracker.reset()  # the frames are unrelated: no history between them
                points = tracker.measure(image, camera, 0.0).points
                errors[f, :, k] = np.linalg.norm(points.positions[:bodies] - truth, axis=1)
        e = errors.reshape(-1, len(names)) * 1e3
        for k, name in enumerate(names):
            both = np.isfinite(e[:, k]) & np.isfinite(e[:, 0])
            out.append(
                FusionRow(
                    distance,
                    name,
                    *_median_p95(e[both, k]),
                    *_median_p95(e[both, 0]),
                    float(np.isfinite(e[:, k]).mean()),
                )
            )
    return out


def _median_p95(a: np.ndarray) -> tuple[float, float]:
    if a.size == 0:
        return math.nan, math.nan
    return float(np.median(a)), float(np.percentile(a, 95))


def accuracy_report(frames: int = 20, seed: int = 0, quick: bool = False) -> str:
    """The accuracy grid and the fusion table as text, with fanfive's standing in each cell."""
    if frames <= 0:
        raise InputError("--frames must be positive")
    sizes = (0.10,) if quick else (0.08, 0.10, 0.12)
    n = 5 if quick else frames
    rows = marker_accuracy(sizes=sizes, frames=n, seed=seed)
    lines = [
        "Synthetic recordings (scripted performer, 'show' script, the default six DICT_4X4_50 "
        f"markers), 1280x720, 70 deg HFOV, blur 1.0 px, noise 2 grey levels, {n} frames per "
        "cell; 3D error of each detected marker centre; det % of fully visible markers:",
        format_accuracy(rows),
        "",
        "fanfive against the most accurate bare OpenCV refinement of each cell "
        "(median error ratio; median over frames of the time ratio to opencv-subpix):",
    ]
    for d in sorted({r.distance for r in rows}):
        for sz in sorted({r.size for r in rows}):
            cell = {r.method: r for r in rows if r.distance == d and r.size == sz}
            best = min((r for m, r in cell.items() if m != "fanfive"), key=lambda r: r.median_mm)
            f = cell["fanfive"]
            lines.append(
                f"  {d:.1f} m {sz:.2f} m: fanfive {f.median_mm:.2f} mm vs {best.method} "
                f"{best.median_mm:.2f} mm (x{f.median_mm / best.median_mm:.2f}); time "
                f"x{f.subpix_time_ratio:.2f} of subpix"
            )
    fusion = fusion_accuracy(frames=n, seed=seed + 1)
    lines += [
        "",
        "Three-marker belt (0.10 m markers at the front and ±60°, point 0.15 m behind them):",
        "one marker alone vs all fused, on the samples where that marker is detected",
        f"{'dist m':>6} {'method':<14} {'median mm':>9} {'p95 mm':>8} {'fused med':>9} "
        f"{'fused p95':>9} {'det %':>6}",
    ]
    for r in fusion:
        lines.append(
            f"{r.distance:6.2f} {r.method:<14} {r.median_mm:9.2f} {r.p95_mm:8.2f} "
            f"{r.fused_median_mm:9.2f} {r.fused_p95_mm:9.2f} {100 * r.detection_rate:6.1f}"
        )
    return "\n".join(lines)
