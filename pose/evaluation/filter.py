"""What the point filter gains over the raw marker measurements, on rendered recordings.

:func:`filter_accuracy` renders the performer's session script (a 2 s A-pose, then the show)
at each camera distance, 1280x720 at 60 fps with sensor noise, defocus and motion blur, runs
fanfive's marker stage on every frame (the raw per-frame points, as ``fanfive track --raw``)
and :class:`~fanfive.pose.filter.point_filter.PointFilter` over those, and scores both against the
renderer's exact truth: per point, the 3D error over the frames where the point's marker is
visible (at least half of its black square) and measured, median and 95th percentile.

By default the frames go from the renderer straight into the marker stage. ``through_video``
writes the recording first (``fanfive synth``: mp4v) and tracks the decoded frames instead; an
inter-frame codec freezes the sensor noise for a group of pictures (about 0.2 s), so the raw
error at rest is no longer independent from frame to frame.

Units: millimetres in the report, metres and seconds inside.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.points import POINT_NAMES, PointsTrack, SixPoints
from fanfive.capture.sources.base import open_source
from fanfive.capture.synthetic.recording import VISIBLE, read_visibility, write_recording
from fanfive.capture.synthetic.source import SyntheticSource, SynthOptions
from fanfive.pose.filter.point_filter import PointFilter
from fanfive.pose.markers.detection import MarkerTracker
from fanfive.pose.markers.marker_set import MarkerSet

SESSION = SynthOptions(
    seconds=10.0,
    fps=60.0,
    size="1280x720",
    pitch=6.0,
    seed=1,
    script="session",
    noise=1.5,
    blur=0.6,
    exposure=0.01,
)
"""The rendered session: 70 deg lens, camera 1.2 m high tilted 6 deg down, 10 ms exposure."""

ALL_POINTS = "all points"
"""The point name of the row pooling every scored point's frames at one distance."""

RenderedFrame = tuple[float, np.ndarray, CameraModel, np.ndarray]
"""Time (s), BGR image, camera, and the (6,) visible fraction of each marker."""


@dataclass(frozen=True)
class FilterAccuracyRow:
    """One point at one distance: raw and filtered error, metres, over ``frames`` frames."""

    distance_m: float
    point: str
    frames: int
    raw_median: float
    raw_p95: float
    filtered_median: float
    filtered_p95: float

    @property
    def filter_wins(self) -> bool:
        """Filtered below raw in both the median and the 95th percentile."""
        return self.filtered_median < self.raw_median and self.filtered_p95 < self.raw_p95


def _rendered(source: SyntheticSource) -> Iterator[RenderedFrame]:
    for frame in source:
        assert source.last is not None
        yield frame.t, frame.image, frame.camera, source.last.visible


def _decoded(options: SynthOptions, folder: Path) -> Iterator[RenderedFrame]:
    video = write_recording(folder, options, progress=False)
    visible = read_visibility(folder / "visibility.csv")
    for k, frame in enumerate(open_source(str(video))):
        yield frame.t, frame.image, frame.camera, visible[k]


def _measure(
    options: SynthOptions, through_video: bool
) -> tuple[list[SixPoints], np.ndarray, PointsTrack, CameraModel]:
    """Raw points and visible fractions of every frame, and the recording's truth and camera."""
    source = SyntheticSource(options)
    tracker = MarkerTracker(MarkerSet.default())
    raw: list[SixPoints] = []
    visible: list[np.ndarray] = []
    with tempfile.TemporaryDirectory(prefix="fanfive-filter-") as tmp:
        frames = _decoded(options, Path(tmp)) if through_video else _rendered(source)
        for t, image, camera, seen in frames:
            raw.append(tracker.measure(image, camera, t).points)
            visible.append(seen)
    return raw, np.array(visible), source.truth(), source.camera


def parse_distances(text: str) -> tuple[float, ...]:
    """``"1.5,2.5,3.5"`` to camera distances in metres (each 0.5 to 10 m); errors name
    ``--distances``."""
    try:
        distances = tuple(float(d) for d in text.split(","))
    except ValueError:
        raise InputError(f"--distances: '{text}' is not a list of metres") from None
    if not all(0.5 <= d <= 10 for d in distances):
        raise InputError("--distances: each distance must be 0.5 to 10 m")
    return distances


def session_options(seconds: float) -> SynthOptions:
    """:data:`SESSION` lasting ``seconds`` (at least 3: it opens with the 2 s A-pose)."""
    if not seconds >= 3:
        raise InputError("--seconds must be at least 3 (the session starts with a 2 s A-pose)")
    return replace(SESSION, seconds=seconds)


def filter_accuracy(
    distances: tuple[float, ...] = (1.5, 2.5, 3.5),
    options: SynthOptions = SESSION,
    preset: str = "markers",
    through_video: bool = False,
) -> list[FilterAccuracyRow]:
    """Raw vs filtered error per point at each camera distance (see the module docstring).

    Points with fewer than 20 visible, measured frames (the feet at 1.5 m, out of the image)
    are left out. After each distance's points, a row ``ALL_POINTS`` pools their frames.
    """
    rows = []
    for distance in distances:
        opts = replace(options, distance=distance)
        raw, visible, truth, camera = _measure(opts, through_video)
        point_filter = PointFilter(preset, camera=camera)
        filtered = np.array([point_filter.update(sample).positions for sample in raw])
        measured = np.array([sample.positions for sample in raw])
        raw_error = np.linalg.norm(measured - truth.positions, axis=-1)
        filtered_error = np.linalg.norm(filtered - truth.positions, axis=-1)
        scored = (visible >= VISIBLE) & np.isfinite(raw_error) & np.isfinite(filtered_error)
        scored &= scored.sum(axis=0) >= 20
        for j in np.flatnonzero(scored.any(axis=0)):
            point = (raw_error[:, j], filtered_error[:, j], scored[:, j])
            rows.append(_row(distance, POINT_NAMES[j], *point))
        rows.append(_row(distance, ALL_POINTS, raw_error, filtered_error, scored))
    return rows


def _row(
    distance: float,
    point: str,
    raw_error: np.ndarray,
    filtered_error: np.ndarray,
    scored: np.ndarray,
) -> FilterAccuracyRow:
    r, f = raw_error[scored], filtered_error[scored]
    return FilterAccuracyRow(
        distance,
        point,
        int(scored.sum()),
        float(np.median(r)),
        float(np.percentile(r, 95)),
        float(np.median(f)),
        float(np.percentile(f, 95)),
    )


def format_filter_accuracy(rows: list[FilterAccuracyRow]) -> str:
    """The rows as a table (millimetres) with counts of the cells where the filter does not win,
    per point and pooled per distance."""
    lines = [
        "3D error against the renderer's truth, millimetres (median and 95th percentile per "
        "point and camera distance)",
        f"{'dist m':>6}  {'point':<10} {'frames':>6}  {'raw med':>8} {'raw p95':>8}  "
        f"{'filt med':>8} {'filt p95':>8}  filter",
    ]
    losing = {True: 0, False: 0}
    cells = {True: 0, False: 0}
    for r in rows:
        lose = int(r.filtered_median >= r.raw_median) + int(r.filtered_p95 >= r.raw_p95)
        losing[r.point == ALL_POINTS] += lose
        cells[r.point == ALL_POINTS] += 2
        lines.append(
            f"{r.distance_m:6.1f}  {r.point:<10} {r.frames:6d}  {1e3 * r.raw_median:8.2f} "
            f"{1e3 * r.raw_p95:8.2f}  {1e3 * r.filtered_median:8.2f} {1e3 * r.filtered_p95:8.2f}  "
            f"{'better' if r.filter_wins else 'worse in ' + str(lose)}"
        )
    lines.append(
        f"filtered at or above raw (median, p95): per point in {losing[False]} of {cells[False]}"
        f" cells, all points pooled per distance in {losing[True]} of {cells[True]}"
    )
    return "\n".join(lines)
