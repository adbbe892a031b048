"""Camera calibration (chessboard, ChArUco) and the world frame from a floor board."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.control.commands.cli import main
from fanfive.pose.calibration.board import Board, BoardDetector, board_from_options
from fanfive.pose.calibration.camera import calibrate_source, calibrate_views
from fanfive.pose.calibration.world import (
    calibrate_world,
    calibrate_world_file,
    world_from_height_pitch,
)

from data_cache import opencv_doc_file

# OpenCV's own result for its left01-14.jpg (examples/data/left_intrinsics.yml).
OPENCV_LEFT_FX_FY_CX_CY = (535.91573396163199, 535.91573396163199, 342.28315473308373,
                           235.57082909788173)  # fmt: skip


def _render_board(board: Board, camera: CameraModel, r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A grey image of the ChArUco board (board axes to camera axes ``r``, origin at ``t``)."""
    square_px = 60
    w, h = board.squares_x * square_px, board.squares_y * square_px
    tex = board.charuco().generateImage((w, h), marginSize=0)
    m_per_px = board.square / square_px
    # Texel (u, v) centre to board coordinates, then to the image by the plane homography.
    board_from_tex = np.array(
        [[m_per_px, 0, 0.5 * m_per_px], [0, m_per_px, 0.5 * m_per_px], [0, 0, 1]]
    )
    img_from_board = camera.matrix @ np.column_stack([r[:, 0], r[:, 1], t])
    out = cv2.warpPerspective(
        tex,
        img_from_board @ board_from_tex,
        camera.image_size,
        flags=cv2.INTER_AREA,
        borderValue=200,
    )
    return cv2.GaussianBlur(out, (0, 0), 0.6)


def test_opencv_chessboards_give_opencvs_intrinsics() -> None:
    images = opencv_doc_file("examples/data/left01.jpg").parent
    result = calibrate_source(
        str(images / "left[0-9]*.jpg"), BoardDetector(Board.chessboard("9x6", 0.025))
    )
    got = (result.camera.fx, result.camera.fy, result.camera.cx, result.camera.cy)
    rel = np.abs(np.array(got) / OPENCV_LEFT_FX_FY_CX_CY - 1.0)
    assert np.all(rel < 0.005), rel
    assert result.rms < 0.5
    assert result.camera.image_size == (640, 480)
    assert len(result.views) + len(result.rejected) == result.found == 13


def test_charuco_views_recover_the_rendering_camera() -> None:
    true = CameraModel.from_fov(960, 540, math.radians(65))
    board = Board(square=0.04, marker=0.03)
    detector = BoardDetector(board)
    rng = np.random.default_rng(3)
    views = []
    centre = np.array([board.squares_x, board.squares_y, 0]) * board.square / 2
    for i in range(10):
        rot = Rotation.from_rotvec(rng.uniform(-0.5, 0.5, 3)).as_matrix()
        t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05), rng.uniform(0.45, 0.7)])
        t = t - rot @ centre
        view = detector.detect(_render_board(board, true, rot, t), f"view {i}")
        assert view is not None
        views.append(view)
    result = calibrate_views(views, true.image_size, flags=0)
    assert result.rms < 0.3
    np.testing.assert_allclose(
        result.camera.matrix[:2, :3], true.matrix[:2, :3], rtol=0.01, atol=3.0
    )


def test_floor_board_places_the_camera() -> None:
    true_pose = camera_pose((0.0, 1.25, 0.0), yaw=0.12, pitch=math.radians(40), roll=0.01)
    camera = CameraModel.from_fov(1280, 720, math.radians(70), world_from_camera=true_pose)
    board = Board(squares_x=7, squares_y=5, square=0.1, marker=0.075)
    # Board lying face up, first row away from the camera: board axes in world axes are
    # x -> +x, y -> -z, z -> -y; its origin at world (-0.35, 0, 2.2).
    world_from_board = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]])
    origin_world = np.array([-0.35, 0.0, 2.2])
    r_cam_board = camera.world_from_camera[:3, :3].T @ world_from_board
    t_cam_board = camera.world_to_camera(origin_world)
    image = _render_board(board, camera, r_cam_board, t_cam_board)
    level = CameraModel.from_fov(1280, 720, math.radians(70))
    placed, err, _ = calibrate_world([("floor", image)], level, BoardDetector(board))
    m = placed.world_from_camera
    assert err < 0.5
    assert np.linalg.det(m[:3, :3]) < 0
    assert m[1, 3] == pytest.approx(1.25, abs=0.01)
    np.testing.assert_allclose(m[[0, 2], 3], 0.0)
    np.testing.assert_allclose(m[:3, :3], true_pose[:3, :3], atol=0.005)


def test_height_and_pitch_give_a_camera_looking_down() -> None:
    m = world_from_height_pitch(1.5, math.radians(20))
    camera = CameraModel.from_fov(640, 480, math.radians(60), world_from_camera=m)
    # The optical axis meets the floor at 1.5 / tan(20 deg) straight ahead.
    d = 1.5 / math.tan(math.radians(20))
    px = camera.project(np.array([0.0, 0.0, d]))
    np.testing.assert_allclose(px, [camera.cx, camera.cy], atol=1e-6)
    with pytest.raises(InputError):
        world_from_height_pitch(-1.0, 0.0)


def test_calibrate_world_writes_the_pose(tmp_path) -> None:
    path = tmp_path / "camera.yaml"
    CameraModel.from_fov(640, 480, math.radians(60)).save(path)
    report = calibrate_world_file(path, height=1.4, pitch=math.radians(10))
    assert "1.400 m" in report and "10.0 deg" in report
    loaded = CameraModel.load(path)
    np.testing.assert_allclose(
        loaded.world_from_camera, world_from_height_pitch(1.4, math.radians(10))
    )


def test_board_file_round_trip_and_board_command(tmp_path) -> None:
    out = tmp_path / "board.png"
    assert main(["board", "--out", str(out), "--square", "0.03", "--dpi", "100"]) == 0
    board = Board.load(tmp_path / "board.toml")
    assert board == board_from_options(square=0.03)
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    square_px = round(0.03 * 100 / 0.0254)
    assert image.shape[1] == board.squares_x * square_px + 2 * round(0.01 * 100 / 0.0254)
    view = BoardDetector(board).detect(image)
    assert view is not None and len(view.image_points) == (board.squares_x - 1) * (
        board.squares_y - 1
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            'kind = "charuco"\nsquares_x = 7\nsquares_y = 5\nsquare = 0.03\nmarker = 0.04\n',
            "marker",
        ),
        ('kind = "hexagon"\n', "kind"),
        ("squares_x = 'seven'\n", "squares_x"),
        ("colour = 1\n", "colour"),
        ("square = [\n", "TOML"),
    ],
)
def test_bad_board_file_is_one_line(tmp_path, text: str, needle: str) -> None:
    path = tmp_path / "board.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        Board.load(path)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_bad_calibrate_options_exit_2(tmp_path, capsys) -> None:
    argv = ["calibrate", str(tmp_path), "--chessboard", "9by6", "--square", "0.025"]
    assert main([*argv, "--out", str(tmp_path / "c.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--chessboard" in err and "\n" not in err
    assert main(["calibrate", str(tmp_path), "--chessboard", "9x6", "--out", "c.yaml"]) == 2
    assert "--square" in capsys.readouterr().err
    assert (
        main(
            [
                "calibrate",
                str(tmp_path),
                "--chessboard",
                "9x6",
                "--square",
                "0.02",
                "--out",
                "c.yaml",
            ]
        )
        == 2
    )
    assert "no images" in capsys.readouterr().err
