"""The pinhole camera model and the one place where OpenCV's camera frame meets the world frame.

Frames:

* OpenCV camera frame: x right, y down, z forward (right-handed), metres.
* fanfive world frame: Unity's, y up, left-handed (x right, z forward), floor at y = 0, metres.

``world_from_camera`` is a 4×4 matrix mapping homogeneous OpenCV camera-frame points to world
points. Because one frame is right-handed and the other left-handed, its 3×3 part has
determinant −1 (a rotation composed with the y flip). Every conversion between the two frames in
fanfive goes through the functions of this module.

Files are OpenCV FileStorage YAML with the keys OpenCV's own calibration sample writes
(``image_width``, ``image_height``, ``camera_matrix``, ``distortion_coefficients``) plus
``world_from_camera``. A file without ``world_from_camera`` gets a level camera at
:data:`DEFAULT_CAMERA_HEIGHT_M`, and a warning says so once.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from .errors import InputError

log = logging.getLogger(__name__)

DEFAULT_CAMERA_HEIGHT_M = 1.2
"""Height of the assumed level camera when a camera file has no ``world_from_camera``."""

# OpenCV camera axes (x right, y down, z forward) expressed in a level, unrotated camera's world
# axes (x right, y up, z forward): only y flips.
_FLIP_Y = np.diag([1.0, -1.0, 1.0])
# A body frame seen by OpenCV (x right, y down, z toward the viewer... any right-handed frame) is
# made left-handed for the world by flipping its z axis: see rotation_camera_to_world.
_FLIP_Z = np.diag([1.0, 1.0, -1.0])
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)
_warned_default_pose = False


def camera_pose(
    position: np.ndarray | tuple[float, float, float] = (0.0, DEFAULT_CAMERA_HEIGHT_M, 0.0),
    yaw: float = 0.0,
    pitch: float = 0.0,
    roll: float = 0.0,
) -> np.ndarray:
    """``world_from_camera`` (4×4) of a camera at ``position`` (world, metres).

    With all angles zero the camera looks along world +z, level, image x along world +x.
    ``yaw`` (radians) turns it about world y (positive turns the view toward +x, Unity's
    convention), ``pitch`` tilts it down for positive values, ``roll`` turns the image clockwise
    as seen by the camera for positive values.
    """
    # Unity applies roll (z), then pitch (x), then yaw (y); positive pitch about x looks down.
    rot = Rotation.from_euler("YXZ", [yaw, pitch, -roll]).as_matrix()
    m = np.eye(4)
    m[:3, :3] = rot @ _FLIP_Y
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def _check_world_from_camera(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, dtype=float)
    if m.shape != (4, 4):
        raise InputError(f"world_from_camera: must be 4x4, got {_shape(m)}")
    _check_finite(m, "world_from_camera")
    lin = m[:3, :3]
    if not np.allclose(m[3], [0, 0, 0, 1]):
        raise InputError(f"world_from_camera: the last row must be 0 0 0 1, got {_numbers(m[3])}")
    if not np.allclose(lin @ lin.T, np.eye(3), atol=1e-6):
        raise InputError(
            "world_from_camera: not a rigid transform (its 3x3 part is not a rotation, "
            "possibly with the y flip)"
        )
    if np.linalg.det(lin) > 0:
        raise InputError(
            "world_from_camera: determinant +1; it must map OpenCV's right-handed camera frame "
            "to the left-handed world frame (determinant -1)"
        )
    return m


def _shape(a: np.ndarray) -> str:
    return "x".join(str(n) for n in a.shape) if a.ndim else "a scalar"


def _numbers(a: np.ndarray) -> str:
    return " ".join(f"{float(v):g}" for v in np.ravel(a))


_MATRIX_NAMES: dict[tuple[int, ...], str] = {
    (0, 0): "fx", (0, 1): "skew", (0, 2): "cx", (1, 1): "fy", (1, 2): "cy"
}  # fmt: skip


def _check_finite(a: np.ndarray, key: str) -> None:
    """An InputError naming the first non-finite element of ``a`` (rows and columns from 1)."""
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        name = _MATRIX_NAMES.get(where) if key == "camera_matrix" else None
        if name is None:
            name = (
                f"row {where[0] + 1}, column {where[1] + 1}"
                if len(where) == 2
                else f"value {where[0] + 1}"
            )
        raise InputError(f"{key}: {name} must be finite, got {a[tuple(bad[0])]}")


def _check_matrix(k: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    k = np.asarray(k, dtype=float)
    if k.shape != (3, 3):
        raise InputError(f"camera_matrix: must be 3x3, got {_shape(k)}")
    _check_finite(k, "camera_matrix")
    for name, value in (("fx", k[0, 0]), ("fy", k[1, 1])):
        if value <= 0:
            raise InputError(f"camera_matrix: {name} must be > 0, got {value}")
    if not np.allclose(k[1:, 0], 0) or not np.allclose(k[2], [0, 0, 1]):
        raise InputError(
            "camera_matrix: must be [fx skew cx; 0 fy cy; 0 0 1], got the rows "
            + "; ".join(_numbers(row) for row in k)
        )
    w, h = image_size
    if not (0 <= k[0, 2] <= w and 0 <= k[1, 2] <= h):
        raise InputError(
            f"camera_matrix: principal point ({k[0, 2]:g}, {k[1, 2]:g}) lies outside the "
            f"{w}x{h} image (image_width, image_height wrong?)"
        )
    return k


@dataclass(frozen=True)
class CameraModel:
    """A calibrated pinhole camera and where it stands.

    Attributes:
        matrix: (3, 3) intrinsic matrix in pixels (fx, fy, cx, cy).
        distortion: OpenCV distortion coefficients, length 0, 4, 5, 8, 12 or 14.
        image_size: (width, height) in pixels.
        world_from_camera: (4, 4) maps OpenCV camera-frame points (metres) to world points.
        origin: where it came from (the camera file's path) to name in messages, or "".

    Every check names the camera file's key: ``camera_matrix: fx must be > 0, got -800.0``.
    """

    matrix: np.ndarray
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    image_size: tuple[int, int] = (1280, 720)
    world_from_camera: np.ndarray = field(default_factory=camera_pose)
    origin: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        size = tuple(self.image_size)
        if len(size) != 2 or not all(float(v) == int(v) and int(v) > 0 for v in size):
            raise InputError(
                f"image_width, image_height: must be positive whole numbers, got {self.image_size}"
            )
        w, h = (int(v) for v in size)
        d = np.asarray(self.distortion, dtype=float).ravel()
        if d.size not in _DISTORTION_LENGTHS:
            raise InputError(
                f"distortion_coefficients: must have 4, 5, 8, 12 or 14 values, got {d.size}"
            )
        _check_finite(d, "distortion_coefficients")
        object.__setattr__(self, "matrix", _check_matrix(self.matrix, (w, h)))
        object.__setattr__(self, "distortion", d if d.size else np.zeros(5))
        object.__setattr__(self, "image_size", (w, h))
        object.__setattr__(
            self, "world_from_camera", _check_world_from_camera(self.world_from_camera)
        )

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        horizontal_fov: float,
        world_from_camera: np.ndarray | None = None,
        distortion: np.ndarray | None = None,
    ) -> CameraModel:
        """A camera with square pixels and the principal point at the image centre.

        ``horizontal_fov`` in radians.
        """
        f = (width / 2.0) / math.tan(horizontal_fov / 2.0)
        k = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(
            matrix=k,
            distortion=np.zeros(5) if distortion is None else distortion,
            image_size=(width, height),
            world_from_camera=camera_pose() if world_from_camera is None else world_from_camera,
        )

    @property
    def fx(self) -> float:
        return float(self.matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.matrix[1, 2])

    @property
    def camera_from_world(self) -> np.ndarray:
        """(4, 4) inverse of ``world_from_camera``."""
        return np.linalg.inv(self.world_from_camera)

    def with_pose(self, world_from_camera: np.ndarray) -> CameraModel:
        """The same intrinsics at another pose."""
        return CameraModel(
            self.matrix, self.distortion, self.image_size, world_from_camera, self.origin
        )

    # ---- frame conversion -----------------------------------------------------------------
    def camera_to_world(self, points_camera: np.ndarray) -> np.ndarray:
        """(..., 3) OpenCV camera-frame points to world points, metres."""
        p = np.asarray(points_camera, dtype=float)
        m = self.world_from_camera
        return p @ m[:3, :3].T + m[:3, 3]

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """(..., 3) world points to OpenCV camera-frame points, metres."""
        p = np.asarray(points_world, dtype=float)
        m = self.world_from_camera
        return (p - m[:3, 3]) @ m[:3, :3]

    def rotation_camera_to_world(self, rotation_camera: Rotation) -> Rotation:
        """Orientation of a body seen in the OpenCV camera frame, as a world-frame rotation.

        ``rotation_camera`` maps the body's right-handed axes (as OpenCV reports them, e.g. a
        marker's x right, y up, z out of the marker) to camera axes. The returned rotation maps
        the body's left-handed axes (the same x and y, z flipped: into the marker) to world axes.
        """
        a = self.world_from_camera[:3, :3]
        return Rotation.from_matrix(a @ rotation_camera.as_matrix() @ _FLIP_Z)

    def rotation_world_to_camera(self, rotation_world: Rotation) -> Rotation:
        """Inverse of :meth:`rotation_camera_to_world`."""
        a = self.world_from_camera[:3, :3]
        return Rotation.from_matrix(a.T @ rotation_world.as_matrix() @ _FLIP_Z)

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """(..., 3) world points to (..., 2) pixel coordinates (with lens distortion).

        Points behind the camera project to NaN.
        """
        p = np.asarray(points_world, dtype=float)
        shape = p.shape[:-1]
        pc = self.world_to_camera(p.reshape(-1, 3))
        px, _ = cv2.projectPoints(
            pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.matrix, self.distortion
        )
        px = px.reshape(-1, 2)
        px[~(pc[:, 2] > 1e-9)] = np.nan
        return px.reshape((*shape, 2))

    # ---- files --------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write OpenCV FileStorage YAML (``cv2.FileStorage`` and OpenCV's samples read it)."""
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        try:
            fs.write("image_width", int(self.image_size[0]))
            fs.write("image_height", int(self.image_size[1]))
            fs.write("camera_matrix", self.matrix)
            fs.write("distortion_coefficients", self.distortion.reshape(1, -1))
            fs.write("world_from_camera", self.world_from_camera)
        finally:
            fs.release()

    @classmethod
    def load(cls, path: str | Path, placing: bool = False) -> CameraModel:
        """Read a camera file; every problem is one line of :class:`InputError` naming the file
        and the key (``camera.yaml: camera_matrix: fx must be > 0, got -800.0``). ``placing``:
        the caller is about to give the camera its ``world_from_camera`` (``calibrate-world``),
        so a file without one is expected and not warned about."""
        path = Path(path)
        root, fs = _open_file_storage(path)
        try:
            width = _read_size(root, "image_width")
            height = _read_size(root, "image_height")
            k = _read_matrix(root, "camera_matrix")
            if k is None:
                raise InputError("camera_matrix: missing")
            d = _read_matrix(root, "distortion_coefficients")
            m = _read_matrix(root, "world_from_camera")
            camera = cls(
                k,
                np.zeros(5) if d is None else d.ravel(),
                (width, height),
                camera_pose() if m is None else m,
                origin=str(path),
            )
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None
        finally:
            fs.release()
        if m is None and not placing:
            global _warned_default_pose
            if not _warned_default_pose:
                log.warning(
                    "%s has no world_from_camera: assuming a level camera %.2f m above the "
                    "floor at the world origin, looking along +z",
                    path,
                    DEFAULT_CAMERA_HEIGHT_M,
                )
                _warned_default_pose = True
        return camera


def _open_file_storage(path: Path) -> tuple[cv2.FileNode, cv2.FileStorage]:
    """The root map of an OpenCV YAML/XML/JSON file; a file OpenCV cannot parse is named with
    the line and reason OpenCV gives, never OpenCV's own traceback text."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: camera file not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the camera file ({exc.strerror})") from None
    if not data.strip():
        raise InputError(f"{path}: the camera file is empty")
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (an OpenCV YAML camera file is text)") from None
    if b"\0" in data:
        raise InputError(f"{path}: not a text file (an OpenCV YAML camera file is text)")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV raises SystemError on some syntax
        raise InputError(f"{path}: not OpenCV YAML ({_parse_error(exc)})") from None
    root = fs.root() if fs.isOpened() else None
    if root is None or not root.isMap():
        fs.release()
        raise InputError(f"{path}: not OpenCV YAML (expected 'key: value' lines)")
    return root, fs


def _parse_error(exc: BaseException) -> str:
    """'line 2: Tabs are prohibited in YAML!' from OpenCV's parser message, if it has one."""
    text = " ".join(str(e) for e in (exc, exc.__cause__, exc.__context__) if e is not None)
    found = re.search(r"\((\d+)\): ([^'\n]+)'", text)
    return f"line {found[1]}: {found[2].strip()}" if found else "OpenCV cannot parse it"


def _number(node: cv2.FileNode, what: str) -> float:
    if node.isInt() or node.isReal():
        return float(node.real())
    shown = repr(node.string()) if node.isString() else "not a number"
    raise InputError(f"{what}: must be a number, got {shown}")


def _read_size(root: cv2.FileNode, key: str) -> int:
    node = root.getNode(key)
    if node.empty():
        raise InputError(f"{key}: missing")
    value = _number(node, key)
    if not math.isfinite(value) or value <= 0 or value != int(value):
        raise InputError(f"{key}: must be a positive whole number of pixels, got {value:g}")
    return int(value)


def _read_matrix(root: cv2.FileNode, key: str) -> np.ndarray | None:
    """An ``!!opencv-matrix`` (rows, cols, data) read value by value; None if absent."""
    node = root.getNode(key)
    if node.empty():
        return None
    if not node.isMap():
        raise InputError(f"{key}: must be an !!opencv-matrix with rows, cols, dt and data")
    shape = []
    for part in ("rows", "cols"):
        item = node.getNode(part)
        if item.empty():
            raise InputError(f"{key}: {part} missing")
        n = _number(item, f"{key}: {part}")
        if not (math.isfinite(n) and n == int(n) and n > 0):
            raise InputError(f"{key}: {part} must be a positive whole number, got {n:g}")
        shape.append(int(n))
    data = node.getNode("data")
    if data.empty() or not data.isSeq():
        raise InputError(f"{key}: data must be a list of numbers, [a, b, ...]")
    values = [_number(data.at(i), f"{key}: data item {i + 1}") for i in range(data.size())]
    rows, cols = shape
    if len(values) != rows * cols:
        raise InputError(
            f"{key}: rows {rows} x cols {cols} needs {rows * cols} values, data has {len(values)}"
        )
    return np.array(values, dtype=float).reshape(rows, cols)
