"""Camera intrinsics from views of a ChArUco board or a chessboard.

:func:`calibrate_views` picks a varied set of views (farthest-point sampling over where the
board sits in the image, how large and how tilted it appears), calibrates with
``cv2.calibrateCameraExtended``, rejects views whose reprojection error is far above the rest
and calibrates again. :func:`calibrate_source` does this for every frame of a video (or every
image of a folder) and returns the camera model, written as OpenCV-style YAML by
:meth:`~fanfive.capture.camera_model.CameraModel.save`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.file_names import is_utf8
from fanfive.capture.output_file import writable_output, written_whole

from .board import Board, BoardDetector, BoardView

log = logging.getLogger(__name__)

MAX_VIEWS = 40
"""At most this many views enter the calibration (more add time, not accuracy)."""
MIN_VIEWS = 4
REJECT_FACTOR = 4.0
"""A view whose RMS error exceeds this many times the median view's is rejected..."""
REJECT_FLOOR_PX = 1.5
"""...if it is also above this: a view with wrongly matched corners is off by several pixels,
while a sharp but slightly blurred one (OpenCV's own left02.jpg, 1.2 px) still constrains the
camera; dropping that view moves cy by 0.8 %."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class Calibration:
    """A calibration's result.

    Attributes:
        camera: intrinsics and distortion (level default pose; see ``calibrate-world``).
        rms: overall RMS reprojection error, pixels.
        views: names of the views used.
        view_errors: (V,) RMS reprojection error of each used view, pixels.
        rejected: names of views rejected for a high error.
        found: how many images had the board at all.
    """

    camera: CameraModel
    rms: float
    views: tuple[str, ...]
    view_errors: np.ndarray
    rejected: tuple[str, ...]
    found: int

    def report(self) -> str:
        lines = [
            f"board found in {self.found} images; used {len(self.views)}, "
            f"rejected {len(self.rejected)}",
            f"RMS reprojection error {self.rms:.3f} px",
            f"fx {self.camera.fx:.2f}  fy {self.camera.fy:.2f}  "
            f"cx {self.camera.cx:.2f}  cy {self.camera.cy:.2f} px",
        ]
        lines += [f"  {n}: {e:.3f} px" for n, e in zip(self.views, self.view_errors, strict=True)]
        lines += [f"  {n}: rejected" for n in self.rejected]
        return "\n".join(lines)


def _view_features(view: BoardView, image_size: tuple[int, int]) -> np.ndarray:
    """Where the board is, how big and how foreshortened: (5,) roughly unit-scaled."""
    w, h = image_size
    p = view.image_points
    centre = p.mean(axis=0) / [w, h]
    spread = np.sqrt(np.prod(p.std(axis=0))) / np.sqrt(w * h)
    hom, _ = cv2.findHomography(view.object_points[:, :2], p)
    # Perspective part of the homography: how much the board is tilted away from the camera.
    tilt = hom[2, :2] / hom[2, 2] if hom is not None else np.zeros(2)
    scale = np.linalg.norm(hom[:2, :2]) if hom is not None else 1.0
    return np.concatenate([centre, [3 * spread], np.clip(tilt / max(scale, 1e-9), -1, 1)])


def select_views(views: list[BoardView], image_size: tuple[int, int], n: int) -> list[BoardView]:
    """``n`` views spread over position, size and tilt (greedy farthest-point sampling)."""
    if len(views) <= n:
        return list(views)
    feats = np.stack([_view_features(v, image_size) for v in views])
    chosen = [int(np.argmax(np.array([len(v.image_points) for v in views])))]
    dist = np.linalg.norm(feats - feats[chosen[0]], axis=1)
    while len(chosen) < n:
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(feats - feats[i], axis=1))
    return [views[i] for i in sorted(chosen)]


def _run(
    views: list[BoardView], image_size: tuple[int, int], flags: int
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    obj = [v.object_points.astype(np.float32) for v in views]
    img = [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in views]
    k0, d0 = np.eye(3), np.zeros(5)
    rms, k, d, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        obj, img, image_size, k0, d0, flags=flags
    )
    return float(rms), k, d.ravel(), np.asarray(per_view, float).ravel()


def calibrate_views(
    views: list[BoardView],
    image_size: tuple[int, int],
    max_views: int = MAX_VIEWS,
    flags: int = 0,
    found: int | None = None,
) -> Calibration:
    """Calibrate from board views (see the module docstring). ``flags``: ``cv2.CALIB_*``."""
    if len(views) < MIN_VIEWS:
        raise InputError(
            f"calibration: the board was found in only {len(views)} images; need {MIN_VIEWS}"
        )
    chosen = select_views(views, image_size, max_views)
    rms, k, d, per_view = _run(chosen, image_size, flags)
    limit = max(REJECT_FACTOR * float(np.median(per_view)), REJECT_FLOOR_PX)
    bad = per_view > limit
    rejected: tuple[str, ...] = ()
    if bad.any() and (~bad).sum() >= MIN_VIEWS:
        rejected = tuple(v.name for v, b in zip(chosen, bad, strict=True) if b)
        chosen = [v for v, b in zip(chosen, bad, strict=True) if not b]
        rms, k, d, per_view = _run(chosen, image_size, flags)
    camera = CameraModel(k, d, image_size)
    return Calibration(
        camera,
        rms,
        tuple(v.name for v in chosen),
        per_view,
        rejected,
        len(views) if found is None else found,
    )


def source_images(source: str) -> Iterator[tuple[str, np.ndarray]]:
    """Images of a folder, of a glob pattern (``shots/left*.jpg``), one image file, or the
    frames of a source (a video, ``webcam:N``)."""
    path = Path(source)
    pattern = any(ch in source for ch in "*?[")
    files: list[Path] | None = None
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif pattern:
        anchor = Path(path.anchor or ".")
        files = sorted(anchor.glob(str(path.relative_to(anchor))))
    elif path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES:
        files = [path]
    if files is not None:
        if not files:
            raise InputError(f"{source}: no images ({', '.join(IMAGE_SUFFIXES)}) found")
        for f in files:
            if not is_utf8(str(f)):
                raise InputError(f"{os.fsdecode(f)!r}: the file name is not UTF-8 (rename it)")
            image = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if image is None:
                raise InputError(f"{f}: cannot read this image")
            yield f.name, image
        return
    from fanfive.capture.sources.base import open_source

    with open_source(source) as frames:
        for frame in frames:
            yield f"frame {frame.index}", frame.image


def find_views(
    images: Iterable[tuple[str, np.ndarray]], detector: BoardDetector, step: int = 1
) -> tuple[list[BoardView], tuple[int, int]]:
    """Board views in every ``step``-th image, and the image size (width, height)."""
    views = []
    size: tuple[int, int] | None = None
    for i, (name, image) in enumerate(images):
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise InputError(f"{name}: image is {w}x{h}, the others {size[0]}x{size[1]}")
        if i % step:
            continue
        view = detector.detect(image, name)
        if view is not None:
            views.append(view)
    if size is None:
        raise InputError("calibration: the source delivered no images")
    return views, size


def calibrate_source(
    source: str, detector: BoardDetector, step: int = 1, max_views: int = MAX_VIEWS
) -> Calibration:
    """Calibrate from a video, a live source, a folder of images or a glob pattern."""
    views, size = find_views(source_images(source), detector, step)
    log.info("board found in %d images of %s", len(views), source)
    return calibrate_views(views, size, max_views)


def calibrate_file(
    source: str, out: str | Path, board: Board, step: int = 1, max_views: int = MAX_VIEWS
) -> Calibration:
    """Calibrate from ``source`` with ``board`` and write the camera file ``out`` (YAML)."""
    if step < 1 or max_views < MIN_VIEWS:
        raise InputError(f"--step must be >= 1 and --max-views >= {MIN_VIEWS}")
    writable_output(out, "--out")  # before the work, so a bad --out costs none of it
    result = calibrate_source(source, BoardDetector(board), step, max_views)
    with written_whole(out, "--out") as partial:
        result.camera.save(partial)
    return result
