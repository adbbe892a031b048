"""CameraModel: frame conversion, projection, OpenCV YAML files and their errors."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError


def test_level_camera_maps_opencv_axes_to_unity_axes():
    cam = CameraModel.from_fov(640, 480, math.radians(60))
    origin = cam.world_from_camera[:3, 3]
    # OpenCV x right, y down, z forward -> world x right, y up, z forward.
    np.testing.assert_allclose(cam.camera_to_world([1.0, 0, 0]) - origin, [1, 0, 0])
    np.testing.assert_allclose(cam.camera_to_world([0, 1.0, 0]) - origin, [0, -1, 0])
    np.testing.assert_allclose(cam.camera_to_world([0, 0, 1.0]) - origin, [0, 0, 1])
    assert np.linalg.det(cam.world_from_camera[:3, :3]) == pytest.approx(-1.0)


def test_positive_pitch_looks_down_and_positive_yaw_looks_toward_plus_x():
    down = CameraModel.from_fov(640, 480, 1.0, camera_pose(pitch=0.3))
    forward = down.camera_to_world([0, 0, 1.0]) - down.world_from_camera[:3, 3]
    assert forward[1] == pytest.approx(-math.sin(0.3))
    right = CameraModel.from_fov(640, 480, 1.0, camera_pose(yaw=0.3))
    forward = right.camera_to_world([0, 0, 1.0]) - right.world_from_camera[:3, 3]
    assert forward[0] == pytest.approx(math.sin(0.3))


def test_world_camera_round_trip_and_projection_agree_with_pinhole_formula():
    rng = np.random.default_rng(1)
    cam = CameraModel.from_fov(1280, 720, math.radians(70), camera_pose((0.3, 1.4, -0.2), 0.2, 0.1))
    pw = rng.uniform([-1, 0, 2], [1, 2, 4], size=(50, 3))
    pc = cam.world_to_camera(pw)
    np.testing.assert_allclose(cam.camera_to_world(pc), pw, atol=1e-12)
    px = cam.project(pw)
    expected = np.stack(
        [cam.fx * pc[:, 0] / pc[:, 2] + cam.cx, cam.fy * pc[:, 1] / pc[:, 2] + cam.cy], axis=1
    )
    np.testing.assert_allclose(px, expected, atol=1e-9)


def test_point_behind_camera_projects_to_nan():
    cam = CameraModel.from_fov(640, 480, 1.0)
    assert np.all(np.isnan(cam.project([0.0, 1.2, -1.0])))


def test_rotation_round_trip_and_marker_normal_faces_the_camera():
    cam = CameraModel.from_fov(640, 480, 1.0, camera_pose(yaw=0.4, pitch=0.2))
    # A marker seen face-on: its OpenCV axes equal the camera's but z points back at the camera.
    r_cam = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    r_world = cam.rotation_camera_to_world(r_cam)
    assert np.linalg.det(r_world.as_matrix()) == pytest.approx(1.0)
    # The world z axis of the marker (into the marker) points along the camera's view direction.
    view = cam.camera_to_world([0, 0, 1.0]) - cam.world_from_camera[:3, 3]
    np.testing.assert_allclose(r_world.apply([0, 0, 1.0]), view, atol=1e-12)
    back = cam.rotation_world_to_camera(r_world)
    np.testing.assert_allclose(back.as_matrix(), r_cam.as_matrix(), atol=1e-12)


def test_yaml_round_trip_keeps_opencv_keys(tmp_path):
    cam = CameraModel(
        np.array([[800.0, 0, 640], [0, 805.0, 360], [0, 0, 1]]),
        np.array([0.1, -0.05, 0.001, 0.002, 0.01]),
        (1280, 720),
        camera_pose((0.1, 1.5, 0.0), 0.1, 0.2),
    )
    path = tmp_path / "camera.yaml"
    cam.save(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("image_width").real() == 1280
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), cam.matrix)
    fs.release()
    back = CameraModel.load(path)
    np.testing.assert_allclose(back.matrix, cam.matrix)
    np.testing.assert_allclose(back.distortion, cam.distortion)
    np.testing.assert_allclose(back.world_from_camera, cam.world_from_camera)
    assert back.image_size == (1280, 720)


def test_file_without_pose_gets_level_camera_and_one_warning(tmp_path, caplog):
    import fanfive.capture.camera_model as cm

    path = tmp_path / "intrinsics.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    cm._warned_default_pose = False
    with caplog.at_level("WARNING"):
        a = CameraModel.load(path)
        CameraModel.load(path)
    assert sum("no world_from_camera" in r.message for r in caplog.records) == 1
    assert a.world_from_camera[1, 3] == pytest.approx(cm.DEFAULT_CAMERA_HEIGHT_M)


_HEAD = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
_GOOD_K = "500., 0., 320., 0., 500., 240., 0., 0., 1."
_GOOD_W = "1., 0., 0., 0., 0., -1., 0., 1.2, 0., 0., 1., 0., 0., 0., 0., 1."


def _mat(key: str, data: str, rows: int = 3, cols: int = 3) -> str:
    return f"{key}: !!opencv-matrix\n  rows: {rows}\n  cols: {cols}\n  dt: d\n  data: [{data}]\n"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("%YAML:1.0\nimage_width: 640\nimage_height: 480\n", "camera_matrix: missing"),
        ("%YAML:1.0\nimage_height: 480\n", "image_width: missing"),
        (_HEAD.replace("480", "-480") + _mat("camera_matrix", _GOOD_K), "image_height: must be"),
        (_HEAD.replace("640", "wide") + _mat("camera_matrix", _GOOD_K), "image_width: must be"),
        ("this is : not : yaml : [", "not OpenCV YAML"),
        ("%YAML:1.0\n\timage_width: 640\n", "line 2"),
        ("", "empty"),
        ("%YAML:1.0\n", "not OpenCV YAML"),
        (_HEAD + _mat("camera_matrix", "1, 0, 0, 1", 2, 2), "camera_matrix: must be 3x3, got 2x2"),
        (_HEAD + _mat("camera_matrix", "500., 0., 320., 0., 500., 240."), "camera_matrix: rows 3"),
        (_HEAD + _mat("camera_matrix", _GOOD_K, 3, 4), "needs 12 values, data has 9"),
        (_HEAD + _mat("camera_matrix", _GOOD_K.replace("320.", ".nan")), "cx must be finite"),
        (_HEAD + _mat("camera_matrix", _GOOD_K.replace("320.", "nan")), "data item 3"),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K.replace("500., 0., 320.", "-800., 0., 320.")),
            "camera_matrix: fx must be > 0, got -800.0",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K.replace("0., 500., 240.", "0., 0., 240.")),
            "camera_matrix: fy must be > 0, got 0.0",
        ),
        (_HEAD + "camera_matrix: [500, 0, 320]\n", "camera_matrix: must be an !!opencv-matrix"),
        (_HEAD + _mat("camera_matrix", _GOOD_K.replace("0., 0., 1.", "0., 0., 2.")), "0 0 1"),
        (
            _HEAD.replace("640", "200").replace("480", "150") + _mat("camera_matrix", _GOOD_K),
            "principal point (320, 240) lies outside the 200x150 image",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K) + _mat("distortion_coefficients", "0, 0", 1, 2),
            "distortion_coefficients: must have 4, 5, 8, 12 or 14 values, got 2",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K)
            + _mat("distortion_coefficients", "0, .inf, 0, 0", 1, 4),
            "distortion_coefficients: value 2 must be finite, got inf",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K)
            + _mat("world_from_camera", _GOOD_W.replace("1.2", ".inf"), 4, 4),
            "world_from_camera: row 2, column 4 must be finite, got inf",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K)
            + _mat("world_from_camera", ".nan" + _GOOD_W[2:], 4, 4),
            "world_from_camera: row 1, column 1 must be finite, got nan",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K) + _mat("world_from_camera", _GOOD_K),
            "world_from_camera: must be 4x4, got 3x3",
        ),
        (
            _HEAD + _mat("camera_matrix", _GOOD_K)
            + _mat("world_from_camera", _GOOD_W.replace("-1.", "-2."), 4, 4),
            "world_from_camera: not a rigid transform",
        ),
    ],
)  # fmt: skip
def test_malformed_camera_file_is_one_line_naming_file_and_field(tmp_path, text, expected):
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        CameraModel.load(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert expected in message
    assert "OpenCV(" not in message and "[[" not in message and "cv2" not in message


def test_binary_camera_file_is_named_as_not_text(tmp_path):
    path = tmp_path / "camera.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match="not a text file") as err:
        CameraModel.load(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_a_failing_camera_file_without_pose_does_not_warn_first(tmp_path, caplog):
    import fanfive.capture.camera_model as cm

    path = tmp_path / "camera.yaml"
    path.write_text(
        _HEAD + _mat("camera_matrix", _GOOD_K.replace("500., 0., 320.", "-1., 0., 320."))
    )
    cm._warned_default_pose = False
    with caplog.at_level("WARNING"), pytest.raises(InputError):
        CameraModel.load(path)
    assert not caplog.records  # the error is the one line


def test_camera_model_names_its_file_and_a_pose_keeps_it(tmp_path):
    path = tmp_path / "camera.yaml"
    path.write_text(
        _HEAD + _mat("camera_matrix", _GOOD_K) + _mat("world_from_camera", _GOOD_W, 4, 4)
    )
    cam = CameraModel.load(path)
    assert cam.origin == str(path)
    assert cam.with_pose(camera_pose()).origin == str(path)


def test_missing_camera_file_names_it(tmp_path):
    with pytest.raises(InputError, match="camera file not found"):
        CameraModel.load(tmp_path / "nope.yaml")
