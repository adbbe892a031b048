"""``fanfive track``: a frame source through the marker stage into a points file.

By default the measured points go through :class:`~fanfive.pose.filter.point_filter.PointFilter`
(preset ``markers``); ``raw=True`` writes the per-frame measurements as they are.

:func:`run_tracking` is the loop both methods (markers, model) share:

1. the outputs are checked (their folders made) before the source opens, and written through
   partial files renamed when whole (:mod:`fanfive.capture.output_file`);
2. a progress bar on stderr, with the total when the source knows its frame count, when stderr
   is a terminal and INFO messages are shown (none with ``-q``);
3. a damaged video (:class:`~fanfive.capture.sources.video.DamagedVideo`) keeps the points of
   every frame that decoded and ends in one line saying how many of the file's frames they are;
4. each frame of the annotated video is the method's own drawing (detected markers and their
   axes; BlazePose's landmarks) under :func:`annotate`: the time and frame number, the six
   written points with a stick figure, and a legend.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.output_file import writable_output, written_whole
from fanfive.capture.points import (
    HEAD,
    LEFT_FOOT,
    LEFT_HAND,
    N_POINTS,
    POINT_NAMES,
    RIGHT_FOOT,
    RIGHT_HAND,
    WAIST,
    PointsWriter,
    SixPoints,
)
from fanfive.capture.sources.base import FrameSource, open_source
from fanfive.capture.sources.video import DamagedVideo
from fanfive.pose.filter.point_filter import PointFilter
from fanfive.pose.markers.corner_refinement import encoding_gamma_for
from fanfive.pose.markers.detection import MarkerTracker, draw_tracked
from fanfive.pose.markers.marker_set import MarkerSet

log = logging.getLogger(__name__)

ANNOTATED_FPS = 30.0
"""Frame rate written into the annotated video's header when the source's is unknown."""

ANNOTATED_SUFFIXES = (".mp4", ".avi", ".mkv")

POINT_COLOURS: tuple[tuple[int, int, int], ...] = (
    (255, 255, 255),  # head: white
    (255, 144, 30),  # left_hand: blue
    (40, 40, 255),  # right_hand: red
    (0, 215, 255),  # waist: yellow
    (255, 255, 0),  # left_foot: cyan
    (255, 0, 255),  # right_foot: magenta
)
"""BGR colour of each point in the annotated video (the performer's left blue and cyan, right red
and magenta); the legend names them, so no label is drawn beside a point."""

NECK_FRACTION = 0.25
"""The stick figure's neck, where the arms join, this far from the head toward the waist."""

_NECK = -1
STICK_FIGURE: tuple[tuple[int, int], ...] = (
    (HEAD, WAIST), (WAIST, LEFT_FOOT), (WAIST, RIGHT_FOOT), (_NECK, LEFT_HAND), (_NECK, RIGHT_HAND),
)  # fmt: skip
"""The stick figure's segments between the six points (``_NECK``: the neck, see above)."""


@dataclass(frozen=True)
class TrackSummary:
    """What a tracking run did: frames, each point's detection rate, median ms per frame."""

    frames: int
    seen: np.ndarray
    ms_per_frame: float

    def report(self) -> str:
        rates = ", ".join(
            f"{n} {100 * r:.0f} %" for n, r in zip(POINT_NAMES, self.seen, strict=True)
        )
        return f"{self.frames} frames, {self.ms_per_frame:.2f} ms/frame; seen: {rates}"


def show_progress(progress: bool | None) -> bool:
    """``progress`` if given; by default a bar when stderr is a terminal and INFO messages are
    shown (the command line without ``-q``)."""
    if progress is not None:
        return progress
    return sys.stderr.isatty() and log.isEnabledFor(logging.INFO)


def run_tracking(
    source: str,
    out: str | Path,
    measure: Callable[[Frame], SixPoints],
    draw: Callable[[Frame], np.ndarray],
    camera: CameraModel | None = None,
    preset: str = "markers",
    raw: bool = False,
    annotated: str | Path | None = None,
    progress: bool | None = None,
) -> TrackSummary:
    """Every frame of ``source`` through ``measure`` into the points file ``out``.

    ``measure`` gives the frame's raw six points; unless ``raw``, they go through a
    :class:`PointFilter` with ``preset`` before writing. With ``annotated``, ``draw`` (called
    right after ``measure`` on the same frame) gives the method's drawing of the frame, and
    :func:`annotate` adds the written points to it. ``progress``: see :func:`show_progress`.
    """
    from tqdm import tqdm

    if annotated is not None and Path(annotated).suffix.lower() not in ANNOTATED_SUFFIXES:
        raise InputError(f"--annotated: '{annotated}' must end in .mp4, .avi or .mkv")
    writable_output(out, "--out")
    if annotated is not None:
        writable_output(annotated, "--annotated")
    point_filter = None if raw else PointFilter(preset, camera=camera)
    seen = np.zeros(N_POINTS)
    times: list[float] = []
    damage: DamagedVideo | None = None
    with open_source(source, camera=camera) as src, ExitStack() as outputs:
        points_out = outputs.enter_context(
            PointsWriter(outputs.enter_context(written_whole(out, "--out")))
        )
        video = None if annotated is None else _annotated_writer(outputs, annotated, src)
        frames = tqdm(
            src,
            total=src.frame_count,
            desc="track",
            unit="frame",
            disable=not show_progress(progress),
            leave=False,
        )
        outputs.callback(frames.close)
        try:
            for frame in frames:
                t0 = time.perf_counter()
                sample = measure(frame)
                times.append(time.perf_counter() - t0)
                seen += sample.confidence > 0
                written = sample if point_filter is None else point_filter.update(sample)
                points_out.write(written)
                if video is not None:
                    video.write(annotate(draw(frame), frame, sample, written))
        except DamagedVideo as exc:
            damage = exc  # the frames before it are kept: the outputs close and are renamed
    if damage is not None:
        of = f" of {damage.expected}" if damage.expected else ""
        raise DamagedVideo(
            f"{damage}; {out} holds {len(times)}{of} frames", damage.decoded, damage.expected
        ) from None
    ms = float(np.median(times) * 1e3) if times else float("nan")
    return TrackSummary(len(times), seen / max(len(times), 1), ms)


def _annotated_writer(outputs: ExitStack, path: str | Path, src: FrameSource) -> cv2.VideoWriter:
    """The annotated video's writer, opened before the first frame and released with
    ``outputs``."""
    partial = outputs.enter_context(written_whole(path, "--annotated"))
    fps = float(getattr(src, "fps", 0.0) or ANNOTATED_FPS)
    writer = cv2.VideoWriter(
        str(partial), cv2.VideoWriter.fourcc(*"mp4v"), fps, src.camera.image_size
    )
    if not writer.isOpened():
        raise InputError(f"--annotated {path}: OpenCV cannot write an mp4v video there")
    outputs.callback(writer.release)
    return writer


# ---- the annotated video ------------------------------------------------------------------------


def annotate(
    image: np.ndarray, frame: Frame, measured: SixPoints, written: SixPoints
) -> np.ndarray:
    """``image`` (BGR, the frame's size; drawn on in place and returned) with what was written
    for ``frame``: the six points of ``written`` (world frame, projected through the frame's
    camera) as a filled dot where ``measured`` saw the point this frame, a ring where the point
    was bridged (predicted or held by the filter), nothing where it is unknown (NaN); a stick
    figure joining the known points; the time and frame number at the top left; a legend of
    the points' colours and states at the top right."""
    h = image.shape[0]
    unit = max(1, round(h / 360))  # line widths and sizes: 1 at 360 lines, 2 at 720, 3 at 1080
    px = frame.camera.project(written.positions)
    known = np.all(np.isfinite(px), axis=1)
    fresh = known & (measured.confidence > 0)
    neck_world = written.positions[HEAD] + NECK_FRACTION * (
        written.positions[WAIST] - written.positions[HEAD]
    )
    neck = frame.camera.project(neck_world)
    for a, b in STICK_FIGURE:
        pa = neck if a == _NECK else px[a]
        if not (np.all(np.isfinite(pa)) and known[b]):
            continue
        solid = fresh[b] and (fresh[HEAD] and fresh[WAIST] if a == _NECK else fresh[a])
        colour = (230, 230, 230) if solid else (140, 140, 140)
        cv2.line(image, _pixel(pa), _pixel(px[b]), colour, unit, cv2.LINE_AA)
    for i in np.flatnonzero(known):
        _dot(image, _pixel(px[i]), 4 * unit, POINT_COLOURS[i], bool(fresh[i]), unit)
    _time_label(image, frame, unit)
    _legend(image, known, fresh, unit)
    return image


def _pixel(p: np.ndarray) -> tuple[int, int]:
    """Integer pixel for OpenCV's drawing; far off-image points are clamped (still off it)."""
    x, y = np.clip(p, -1e6, 1e6)
    return round(float(x)), round(float(y))


def _dot(
    image: np.ndarray,
    centre: tuple[int, int],
    radius: int,
    colour: tuple[int, int, int],
    measured: bool,
    unit: int,
) -> None:
    """A measured point: a filled dot; a bridged one: a ring. Both outlined in black."""
    if measured:
        cv2.circle(image, centre, radius + unit, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(image, centre, radius, colour, -1, cv2.LINE_AA)
    else:
        cv2.circle(image, centre, radius, (0, 0, 0), 3 * unit, cv2.LINE_AA)
        cv2.circle(image, centre, radius, colour, unit, cv2.LINE_AA)


def _text_box(image: np.ndarray, lines: list[str], corner: str, unit: int) -> list[tuple[int, int]]:
    """Black box holding ``lines`` at the image's top ``corner`` ("left"/"right"), with room for a
    swatch before each line when right; the baseline origin of each line."""
    h = image.shape[0]
    scale, thick = max(0.35, 0.75 * h / 720), max(1, round(h / 540))
    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0] for t in lines]
    line_h = max(s[1] for s in sizes) + 5 * unit
    pad = 3 * unit
    swatch = 12 * unit if corner == "right" else 0
    width = max(s[0] for s in sizes) + swatch + 2 * pad
    x0 = pad if corner == "left" else image.shape[1] - width - pad
    y0 = pad
    cv2.rectangle(image, (x0, y0), (x0 + width, y0 + len(lines) * line_h + pad), (0, 0, 0), -1)
    origins = []
    for k, text in enumerate(lines):
        org = (x0 + pad + swatch, y0 + (k + 1) * line_h - 2 * unit)
        cv2.putText(
            image,
            text,
            org,
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            (255, 255, 255),
            thick,
            cv2.LINE_AA,
        )
        origins.append(org)
    return origins


def _time_label(image: np.ndarray, frame: Frame, unit: int) -> None:
    _text_box(image, [f"{frame.t:.3f} s  frame {frame.index}"], "left", unit)


def _legend(image: np.ndarray, known: np.ndarray, fresh: np.ndarray, unit: int) -> None:
    states = [
        "measured" if f else "bridged" if k else "lost" for k, f in zip(known, fresh, strict=True)
    ]
    lines = [f"{name} {state}" for name, state in zip(POINT_NAMES, states, strict=True)]
    for i, (x, y) in enumerate(_text_box(image, lines, "right", unit)):
        centre = (x - 7 * unit, y - 3 * unit)
        if known[i]:
            _dot(image, centre, 3 * unit, POINT_COLOURS[i], bool(fresh[i]), unit)
        else:
            cv2.line(image, (centre[0] - 3 * unit, centre[1]), (centre[0] + 3 * unit, centre[1]),
                     POINT_COLOURS[i], unit)  # fmt: skip


def track_markers(
    source: str,
    out: str | Path,
    camera: str | Path | None = None,
    markers: str | Path | None = None,
    annotated: str | Path | None = None,
    raw: bool = False,
    refinement: str = "fanfive",
    preset: str = "markers",
    progress: bool | None = None,
    encoding_gamma: float | None = None,
) -> TrackSummary:
    """Track the markers of every frame of ``source`` and write ``out`` (points CSV).
    ``encoding_gamma``: the camera's encoding curve (default: :func:`encoding_gamma_for`)."""
    cam = CameraModel.load(camera) if camera is not None else None
    marker_set = MarkerSet.load(markers) if markers is not None else MarkerSet.default()
    gamma = encoding_gamma_for(source, encoding_gamma)
    tracker = MarkerTracker(marker_set, refinement, encoding_gamma=gamma)

    def draw(frame: Frame) -> np.ndarray:
        assert tracker.last is not None
        return draw_tracked(frame.image, tracker.last, frame.camera)

    return run_tracking(source, out, tracker, draw, cam, preset, raw, annotated, progress)
