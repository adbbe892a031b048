"""Which rows of the controller's row-aligned arrays a step serves, and moving points (N, 3)
between rows: the one convention every per-row kernel of the controller keeps.

A step serves every row (``slice(None)``) or some (an increasing intp index array). Python
code indexes with :data:`Rows` directly or through :func:`take_rows` and :func:`copy_rows`; a
compiled kernel takes :func:`row_index` (the index, or the empty :data:`EVERY_ROW` for every
row) and walks it with :func:`rows_served` and :func:`nth_row`.
Points are (N, 3) float64 rows, C-contiguous as the kernels take them (:func:`points3`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

POINTS = types.float64[:, ::1]
"""The numba type of points (N, 3) a compiled kernel takes ..."""
READ_ONLY_POINTS = types.Array(types.float64, 2, "C", readonly=True)
"""... and of read-only ones (a tracker's state view)."""


def points3(a: np.ndarray) -> np.ndarray:
    """``a`` as C-contiguous float64 points (N, 3), a view when it already is one."""
    return np.ascontiguousarray(a, dtype=float).reshape(-1, 3)


Rows = slice | np.ndarray
"""Which rows a :class:`HandInteraction` serves this frame: ``slice(None)`` (every row) or an
index array (intp, increasing); per-row arrays are indexed with it (points (N, 3) with
:func:`take_rows`, or inside a compiled kernel with :func:`row_index`)."""

EVERY_ROW = np.zeros(0, dtype=np.intp)
"""The index a kernel takes for every row (:func:`row_index`, :func:`nth_row`)."""


def row_index(rows: Rows) -> np.ndarray:
    """``rows`` as a compiled kernel takes them: the index array, or :data:`EVERY_ROW`."""
    return EVERY_ROW if isinstance(rows, slice) else rows


@njit(inline="always")
def rows_served(index: np.ndarray, n: int) -> int:
    """How many rows a kernel with ``index`` (:func:`row_index`) serves of ``n``."""
    return n if index.shape[0] == 0 else index.shape[0]


@njit(inline="always")
def nth_row(index: np.ndarray, j: int) -> int:
    """The row of the ``j``-th served row (:func:`row_index`)."""
    return j if index.shape[0] == 0 else index[j]


@njit(
    [
        types.boolean(array)
        for array in (
            POINTS,
            READ_ONLY_POINTS,
            types.float64[:, :],
            types.Array(types.float64, 2, "A", readonly=True),
        )
    ],
    cache=True,
    nogil=True,
    error_model="numpy",
)
def all_finite(points: np.ndarray) -> bool:
    """Whether every value of ``points`` (N, 3) is finite: their sum is (NaN and inf carry
    through it), one pass with no temporary (numpy's ``sum`` costs microseconds on a few
    values, nearly all of it the call)."""
    total = 0.0
    for i in range(points.shape[0]):
        for k in range(points.shape[1]):
            total += points[i, k]
    return math.isfinite(total)


def copy_rows(points: np.ndarray, rows: Rows, out: np.ndarray) -> None:
    """``out[rows] = points[rows]`` for points (N, 3), ``out`` (N, 3) contiguous."""
    if isinstance(rows, slice):
        out[rows] = points[rows]
        return
    _copy_rows(points3(points), rows, out)


def take_rows(points: np.ndarray, rows: Rows) -> np.ndarray:
    """``points[rows]`` of points (N, 3): ``points`` itself for every row, else a new (k, 3)
    array by a compiled gather (numpy's fancy indexing of rows takes about 4x longer)."""
    if isinstance(rows, slice):
        return points[rows]
    out = np.empty((len(rows), 3))
    _take_rows(points3(points), np.ascontiguousarray(rows, dtype=np.intp), out)
    return out


@njit(
    [
        types.void(POINTS, types.intp[::1], POINTS),
        types.void(READ_ONLY_POINTS, types.intp[::1], POINTS),
    ],
    cache=True,
    nogil=True,
)
def _take_rows(points: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    for j in range(rows.shape[0]):
        r = rows[j]
        out[j, 0], out[j, 1], out[j, 2] = points[r, 0], points[r, 1], points[r, 2]


@njit(
    [
        types.void(POINTS, types.intp[::1], POINTS),
        types.void(READ_ONLY_POINTS, types.intp[::1], POINTS),
    ],
    cache=True,
    nogil=True,
)
def _copy_rows(points: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    for j in range(rows.shape[0]):
        r = rows[j]
        out[r, 0], out[r, 1], out[r, 2] = points[r, 0], points[r, 1], points[r, 2]
