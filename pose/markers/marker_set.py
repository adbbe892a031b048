"""Which printed markers belong to which of the six body points.

A :class:`MarkerSet` names one marker dictionary and, for every marker id it uses, the body
point it sits on, its printed side length (black square edge, metres) and where it sits on that
point: the marker centre in the point's own frame (metres) and the marker's rotation in that
frame. A point may carry several markers (a head cube, a belt); each is measured alone and then
fused (see :mod:`fanfive.pose.markers.detection`).

The point's own frame is right-handed like a marker's (x right, y up, z out of the front face
toward the camera when the performer faces it); a marker with no offset and no rotation *is*
the point's frame. The default set: ``DICT_4X4_50``, ids 0-5 in the six-point order (head,
left_hand, right_hand, waist, left_foot, right_foot), 0.10 m, no offset.

TOML file (``--markers FILE``)::

    dictionary = "DICT_4X4_50"      # optional, this is the default
    size = 0.10                     # optional default side length, metres

    [[marker]]
    id = 0
    point = "head"
    size = 0.08                     # optional, overrides the default
    offset = [0.0, 0.0, -0.09]      # optional: marker centre in the point's frame, metres
    rotation_deg = [0.0, 90.0, 0.0] # optional: marker axes in the point's frame, xyz Euler, degrees
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, POINT_NAMES
from fanfive.capture.toml_file import read_toml

DICTIONARIES: dict[str, int] = {
    name: getattr(cv2.aruco, name)
    for name in (
        "DICT_4X4_50",
        "DICT_4X4_100",
        "DICT_4X4_250",
        "DICT_4X4_1000",
        "DICT_5X5_50",
        "DICT_5X5_100",
        "DICT_5X5_250",
        "DICT_5X5_1000",
        "DICT_6X6_50",
        "DICT_6X6_100",
        "DICT_6X6_250",
        "DICT_6X6_1000",
        "DICT_APRILTAG_36h11",
    )
}
"""Marker dictionaries fanfive accepts, by OpenCV name."""

DEFAULT_DICTIONARY = "DICT_4X4_50"
DEFAULT_MARKER_SIZE_M = 0.10


@dataclass(frozen=True)
class MarkerSet:
    """Marker ids mapped to body points.

    Attributes:
        dictionary: OpenCV dictionary name, a key of :data:`DICTIONARIES`.
        ids: (M,) int marker ids, unique.
        points: (M,) int index of the body point each marker belongs to (0..5).
        sizes: (M,) printed side length of each marker's black square, metres.
        offsets: (M, 3) marker centre in its point's frame, metres.
        rotations: (M, 3, 3) marker axes expressed in its point's frame.
    """

    dictionary: str
    ids: np.ndarray
    points: np.ndarray
    sizes: np.ndarray
    offsets: np.ndarray
    rotations: np.ndarray

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise InputError(
                f"marker set: unknown dictionary '{self.dictionary}' "
                f"(choose from {', '.join(DICTIONARIES)})"
            )
        ids = np.asarray(self.ids, dtype=int).ravel()
        m = ids.size
        pts = np.asarray(self.points, dtype=int).ravel()
        sizes = np.asarray(self.sizes, dtype=float).ravel()
        offsets = np.asarray(self.offsets, dtype=float).reshape(-1, 3)
        rots = np.asarray(self.rotations, dtype=float).reshape(-1, 3, 3)
        if m == 0:
            raise InputError("marker set: no markers")
        if pts.size != m or sizes.size != m or len(offsets) != m or len(rots) != m:
            raise InputError("marker set: ids, points, sizes, offsets, rotations differ in length")
        if len(np.unique(ids)) != m:
            raise InputError("marker set: a marker id is used twice")
        if np.any((pts < 0) | (pts >= N_POINTS)):
            raise InputError("marker set: point index outside 0..5")
        if np.any(~np.isfinite(sizes) | (sizes <= 0)):
            raise InputError("marker set: marker sizes must be positive metres")
        size_limit = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary]).bytesList
        if np.any((ids < 0) | (ids >= size_limit.shape[0])):
            raise InputError(
                f"marker set: ids must be 0..{size_limit.shape[0] - 1} for {self.dictionary}"
            )
        for name, v in (("ids", ids), ("points", pts), ("sizes", sizes)):
            object.__setattr__(self, name, v)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "rotations", rots)

    @classmethod
    def default(cls) -> MarkerSet:
        """``DICT_4X4_50``, ids 0-5 in the six-point order, 0.10 m, no offset."""
        return cls.uniform(DEFAULT_DICTIONARY, list(range(N_POINTS)), DEFAULT_MARKER_SIZE_M)

    @classmethod
    def uniform(cls, dictionary: str, ids: list[int], size: float) -> MarkerSet:
        """One marker per point, ``ids[i]`` on point ``i``, all of side ``size`` metres."""
        n = len(ids)
        return cls(
            dictionary,
            np.array(ids),
            np.arange(n),
            np.full(n, size),
            np.zeros((n, 3)),
            np.tile(np.eye(3), (n, 1, 1)),
        )

    @property
    def cv_dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])

    def lookup(self, marker_ids: np.ndarray) -> np.ndarray:
        """Row in this set of each detected id, -1 for ids not in the set."""
        order = np.argsort(self.ids)
        sorted_ids = self.ids[order]
        q = np.asarray(marker_ids, dtype=int).ravel()
        pos = np.clip(np.searchsorted(sorted_ids, q), 0, len(sorted_ids) - 1)
        return np.where(sorted_ids[pos] == q, order[pos], -1)

    def to_toml(self, comment: str = "") -> str:
        """This set as a marker set file (the format above), which :meth:`load` reads back;
        ``comment`` becomes its first lines, each after ``#``."""
        lines = [f"# {line}".rstrip() for line in comment.splitlines()]
        lines.append(f'dictionary = "{self.dictionary}"')
        for i in range(len(self.ids)):
            lines += ["", "[[marker]]", f"id = {int(self.ids[i])}"]
            lines.append(f'point = "{POINT_NAMES[int(self.points[i])]}"')
            lines.append(f"size = {float(self.sizes[i])!r}")
            if np.any(self.offsets[i] != 0):
                lines.append(f"offset = [{', '.join(repr(float(v)) for v in self.offsets[i])}]")
            if not np.allclose(self.rotations[i], np.eye(3), atol=1e-12):
                with warnings.catch_warnings():  # at gimbal lock any of the equal angles do
                    warnings.simplefilter("ignore", UserWarning)
                    euler = Rotation.from_matrix(self.rotations[i]).as_euler("xyz", degrees=True)
                shown = (repr(round(float(v), 9) + 0.0) for v in euler)
                lines.append(f"rotation_deg = [{', '.join(shown)}]")
        return "\n".join(lines) + "\n"

    def same_markers(self, other: MarkerSet) -> bool:
        """Whether ``other`` has the same dictionary, ids, points, sizes and placements (to
        a nanometre and a microradian)."""
        return (
            self.dictionary == other.dictionary
            and np.array_equal(self.ids, other.ids)
            and np.array_equal(self.points, other.points)
            and np.allclose(self.sizes, other.sizes, rtol=0, atol=1e-9)
            and np.allclose(self.offsets, other.offsets, rtol=0, atol=1e-9)
            and np.allclose(self.rotations, other.rotations, rtol=0, atol=1e-6)
        )

    @classmethod
    def load(cls, path: str | Path) -> MarkerSet:
        """Read a TOML marker set (see the module docstring); every problem is one line."""
        data = read_toml(path, "marker set file")
        try:
            return _from_toml(data)
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where} must be a number, got {value!r}")
    return float(value)


def _size(value: Any, where: str) -> float:
    """A marker side in metres: a finite number above zero."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise InputError(
            f"{where} must be positive metres (the black square's side), got {value!r}"
        )
    if not math.isfinite(value):
        raise InputError(f"{where} must be a finite number of metres, got {value!r}")
    return float(value)


def _vector(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise InputError(f"{where} must be a list of 3 numbers, got {value!r}")
    return np.array([_number(v, where) for v in value])


def _from_toml(data: dict[str, Any]) -> MarkerSet:
    known = {"dictionary", "size", "marker"}
    for key in data:
        if key not in known:
            raise InputError(f"unknown key '{key}' (expected {', '.join(sorted(known))})")
    dictionary = data.get("dictionary", DEFAULT_DICTIONARY)
    if not isinstance(dictionary, str):
        raise InputError("'dictionary' must be a string")
    if dictionary not in DICTIONARIES:
        raise InputError(
            f"'dictionary': unknown '{dictionary}' (choose from {', '.join(DICTIONARIES)})"
        )
    n_ids = cv2.aruco.getPredefinedDictionary(DICTIONARIES[dictionary]).bytesList.shape[0]
    default_size = _size(data.get("size", DEFAULT_MARKER_SIZE_M), "'size'")
    markers = data.get("marker")
    if not isinstance(markers, list) or not markers:
        raise InputError("needs at least one [[marker]] table")
    ids: list[int] = []
    pts, sizes, offsets, rots = [], [], [], []
    marker_keys = {"id", "point", "size", "offset", "rotation_deg"}
    for i, m in enumerate(markers):
        where = f"marker {i + 1}"
        if not isinstance(m, dict):
            raise InputError(f"{where}: must be a [[marker]] table")
        for key in m:
            if key not in marker_keys:
                raise InputError(f"{where}: unknown key '{key}'")
        marker_id = m.get("id")
        if isinstance(marker_id, bool) or not isinstance(marker_id, int):
            raise InputError(f"{where}: 'id' must be an integer")
        if not 0 <= marker_id < n_ids:
            raise InputError(f"{where}: 'id' {marker_id} must be 0..{n_ids - 1} for {dictionary}")
        if marker_id in ids:
            raise InputError(
                f"{where}: 'id' {marker_id} is used twice (also marker {ids.index(marker_id) + 1})"
            )
        point = m.get("point")
        if point not in POINT_NAMES:
            raise InputError(f"{where}: 'point' must be one of {', '.join(POINT_NAMES)}")
        ids.append(marker_id)
        pts.append(POINT_NAMES.index(point))
        sizes.append(_size(m.get("size", default_size), f"{where}: 'size'"))
        offsets.append(_vector(m.get("offset", [0.0, 0.0, 0.0]), f"{where}: 'offset'"))
        euler = _vector(m.get("rotation_deg", [0.0, 0.0, 0.0]), f"{where}: 'rotation_deg'")
        rots.append(Rotation.from_euler("xyz", euler, degrees=True).as_matrix())
    return MarkerSet(
        dictionary, np.array(ids), np.array(pts), np.array(sizes), np.array(offsets), np.array(rots)
    )


def marker_set_from_options(
    markers_file: str | None = None,
    dictionary: str | None = None,
    size: float | None = None,
    ids: str | None = None,
) -> MarkerSet:
    """The marker set named by command-line options: ``--markers FILE``, or one marker per
    point from ``--dictionary``, ``--size`` (metres) and ``--ids`` (six ids in the six-point
    order); unset ones take the default set's."""
    if markers_file is not None:
        if dictionary is not None or size is not None or ids is not None:
            raise InputError("--markers: give a marker set file or --dictionary/--size/--ids")
        return MarkerSet.load(markers_file)
    chosen = list(range(N_POINTS))
    if ids is not None:
        try:
            chosen = [int(v) for v in ids.split(",")]
        except ValueError:
            chosen = []
        if len(chosen) != N_POINTS:
            raise InputError(f"--ids '{ids}': expected {N_POINTS} integers like 0,1,2,3,4,5")
    name = DEFAULT_DICTIONARY if dictionary is None else dictionary
    if name not in DICTIONARIES:
        raise InputError(f"--dictionary '{name}': unknown (choose from {', '.join(DICTIONARIES)})")
    side = _size(DEFAULT_MARKER_SIZE_M if size is None else size, "--size")
    try:
        return MarkerSet.uniform(name, chosen, side)
    except InputError as exc:
        raise InputError(f"--ids {ids}: {exc}") from None
