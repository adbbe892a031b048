"""A synthetic recording on disk, laid out like a real one plus its truth.

``<dir>/video.mp4``            the frames (OpenCV ``mp4v``; ``video.avi`` MJPG if mp4 cannot be
                               written), at the nominal frame rate;
``<dir>/video.timestamps.csv`` header ``frame,t``: the true time of every frame in the video
                               (drops and jitter make it irregular), seconds;
``<dir>/camera.yaml``          the camera (:meth:`CameraModel.save`);
``<dir>/truth.csv``            the six true points per frame (points file, confidence 1);
``<dir>/visibility.csv``       header ``frame,t,<point>...``: fraction of each marker's black
                               square seen in that frame (0 facing away, hidden, outside).
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from fanfive.capture.errors import InputError
from fanfive.capture.points import POINT_NAMES, write_points_csv

from ..sources.base import quiet_native_logging
from .source import SyntheticSource, SynthOptions

VISIBLE = 0.5
"""A marker counts as visible when at least this fraction of its black square is in the image,
unhidden (the frames where a point is scored against its truth)."""


def _open_writer(out_dir: Path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path]:
    quiet_native_logging()  # a writer that fails says so in fanfive's one line, not FFmpeg's
    for name, fourcc in (("video.mp4", "mp4v"), ("video.avi", "MJPG")):
        path = out_dir / name
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, size)
        if writer.isOpened():
            return writer, path
        writer.release()
        path.unlink(missing_ok=True)
    raise InputError(f"{out_dir}: OpenCV can write neither mp4v .mp4 nor MJPG .avi here")


def write_recording(
    out_dir: str | Path, options: SynthOptions | None = None, progress: bool = True
) -> Path:
    """Render ``options`` (defaults: :class:`SynthOptions`) into ``out_dir``; returns the video
    path. The directory is created; existing files of the same names are replaced."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: output exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    source = SyntheticSource(options)
    opts = source.options
    source.camera.save(out / "camera.yaml")
    writer, video = _open_writer(out, opts.fps, source.camera.image_size)
    try:
        with (
            (out / "video.timestamps.csv").open("w", newline="") as stamps,
            (out / "visibility.csv").open("w", newline="") as vis,
        ):
            stamps_csv, vis_csv = csv.writer(stamps), csv.writer(vis)
            stamps_csv.writerow(("frame", "t"))
            vis_csv.writerow(("frame", "t", *POINT_NAMES))
            frames = tqdm(source, total=len(source.times), unit="frame", disable=not progress)
            for frame in frames:
                writer.write(frame.image)
                assert source.last is not None
                stamps_csv.writerow((frame.index, repr(frame.t)))
                vis_csv.writerow(
                    (frame.index, repr(frame.t), *(f"{v:.4f}" for v in source.last.visible))
                )
    finally:
        writer.release()
    write_points_csv(out / "truth.csv", source.truth())
    return video


def read_visibility(path: Path) -> np.ndarray:
    """(T, 6) visible fractions from a synthetic recording's ``visibility.csv``."""
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        rows = [[float(r[n]) for n in POINT_NAMES] for r in reader]
    return np.array(rows).reshape(-1, len(POINT_NAMES))
