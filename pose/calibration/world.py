"""Where the camera stands: ``world_from_camera`` from a board on the floor, or height and pitch.

Floor board: lay the ChArUco board from ``fanfive board`` flat on the floor, printed side up,
with the printed label nearest the camera (its first row of squares farthest away). The world
frame is then (Unity's, y up, left-handed):

* floor plane y = 0 is the board's plane;
* world +x runs along the board's rows (left to right as the camera sees it), world +z along
  its columns away from the camera (from the label toward the first row);
* the origin is the floor point straight below the camera, so the camera stands at (0, h, 0)
  as in fanfive's default, with its measured height h, pitch, yaw relative to the board and roll.

The board's OpenCV frame has x along rows, y down the printed page (toward the label), z into
the page (down into the floor); so world (x, y, z) = (x_b, -z_b, -y_b) up to the origin shift,
a map of determinant -1 as the camera model requires.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.capture.output_file import writable_output, written_whole

from .board import Board, BoardDetector, BoardView

WORLD_FROM_BOARD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
"""Board axes (OpenCV's, z into the page) to world axes, for a board lying face up."""


def world_from_height_pitch(height: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """``world_from_camera`` of a camera ``height`` metres above the floor at the origin, looking
    along +z, tilted down by ``pitch`` radians (and rolled by ``roll``)."""
    if not 0.0 < height < 20.0:
        raise InputError(f"--height: camera height must be between 0 and 20 m, got {height}")
    if not -np.pi / 2 < pitch < np.pi / 2:
        raise InputError(f"--pitch: must be between -90 and 90 degrees, got {np.degrees(pitch)}")
    return camera_pose((0.0, height, 0.0), 0.0, pitch, roll)


def world_from_board_view(view: BoardView, camera: CameraModel) -> tuple[np.ndarray, float]:
    """``world_from_camera`` from one view of the floor board and its RMS reprojection error, px."""
    ok, rvec, tvec = cv2.solvePnP(
        view.object_points,
        view.image_points,
        camera.matrix,
        camera.distortion,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )
    if not ok:
        raise InputError(f"{view.name}: cannot solve the floor board's pose")
    rvec, tvec = cv2.solvePnPRefineLM(
        view.object_points, view.image_points, camera.matrix, camera.distortion, rvec, tvec
    )
    proj, _ = cv2.projectPoints(view.object_points, rvec, tvec, camera.matrix, camera.distortion)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - view.image_points) ** 2, axis=1))))
    r_cb = cv2.Rodrigues(rvec)[0]  # board axes to camera axes
    board_from_camera = np.eye(4)
    board_from_camera[:3, :3] = r_cb.T
    board_from_camera[:3, 3] = -r_cb.T @ tvec.ravel()
    m = np.eye(4)
    m[:3, :3] = WORLD_FROM_BOARD @ board_from_camera[:3, :3]
    position = WORLD_FROM_BOARD @ board_from_camera[:3, 3]
    if position[1] <= 0:
        raise InputError(
            f"{view.name}: the board seems to face away (camera below the floor); lay it "
            "printed side up"
        )
    m[:3, 3] = [0.0, position[1], 0.0]
    return m, err


def calibrate_world(
    images: Iterable[tuple[str, np.ndarray]], camera: CameraModel, detector: BoardDetector
) -> tuple[CameraModel, float, str]:
    """The camera placed by the floor board: from the image where most board points are seen.

    Returns the camera with its new ``world_from_camera``, the view's RMS reprojection error in
    pixels and the view's name.
    """
    best: BoardView | None = None
    for name, image in images:
        h, w = image.shape[:2]
        if (w, h) != camera.image_size:
            raise InputError(
                f"{name}: image is {w}x{h} but the camera file is for "
                f"{camera.image_size[0]}x{camera.image_size[1]}"
            )
        view = detector.detect(image, name)
        if view is not None and (best is None or len(view.image_points) > len(best.image_points)):
            best = view
    if best is None:
        raise InputError("calibrate-world: the floor board was not found in any frame")
    m, err = world_from_board_view(best, camera)
    return camera.with_pose(m), err, best.name


def calibrate_world_file(
    camera_file: str | Path,
    out: str | Path | None = None,
    source: str | None = None,
    board: Board | None = None,
    height: float | None = None,
    pitch: float | None = None,
) -> str:
    """Give ``camera_file`` its ``world_from_camera`` (written to ``out``, default in place).

    Either from the floor board seen in ``source``, or from a stated ``height`` (metres) and
    ``pitch`` (radians, positive looks down). Returns a one-paragraph report.
    """
    camera = CameraModel.load(camera_file, placing=True)
    target = out or camera_file
    writable_output(target, "--out" if out else "--camera")
    if height is not None:
        if source is not None:
            raise InputError("calibrate-world: give SOURCE (floor board) or --height, not both")
        placed = camera.with_pose(world_from_height_pitch(height, pitch or 0.0))
        note = "from the stated height and pitch"
    else:
        if source is None:
            raise InputError("calibrate-world: needs SOURCE with the floor board, or --height")
        from .camera import source_images

        placed, err, name = calibrate_world(
            source_images(source), camera, BoardDetector(board or Board())
        )
        note = f"from the floor board in {name} (RMS reprojection error {err:.2f} px)"
    with written_whole(target, "--out" if out else "--camera") as partial:
        placed.save(partial)
    m = placed.world_from_camera
    forward = m[:3, :3] @ np.array([0.0, 0.0, 1.0])
    # Rounded, then + 0.0: a level camera reads "0.0", never "-0.0".
    pitch_deg = round(float(np.degrees(np.arcsin(-forward[1]))), 1) + 0.0
    yaw_deg = round(float(np.degrees(np.arctan2(forward[0], forward[2]))), 1) + 0.0
    return (
        f"camera at height {m[1, 3]:.3f} m, pitch {pitch_deg:.1f} deg down, "
        f"yaw {yaw_deg:.1f} deg, {note}; written to {out or camera_file}"
    )
