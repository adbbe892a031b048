"""Where a participant's shoulders and the top of their head are, from what they send.

A participant sends their head and right hand, and may send their head's orientation and their
shoulders (``/fanfive/participant/head ... qx qy qz qw``, ``/left_shoulder``, ``/right_shoulder``).
A sent shoulder is used as it is. Otherwise it is estimated: :data:`SHOULDER_DROP_M` below the
head and :data:`SHOULDER_HALF_WIDTH_M` to the side, the side taken from the head's facing: its
sent orientation (yaw only: a nod does not move the shoulders), else toward the participant's
own copy (they are facing it to interact with it). World frame (y up, left-handed: facing
(fx, 0, fz), the participant's left is (-fz, 0, fx)), metres; one compiled pass over the rows.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .interaction import ParticipantRows
from .rows import POINTS, Rows, nth_row, row_index, rows_served

SHOULDER_DROP_M = 0.20
"""Head point (the head's centre, as VR headsets report it) to the shoulder line, vertically:
about 0.12 of an adult's height (Drillis & Contini 1966: shoulder at 0.818 H, eyes at 0.936 H)."""
SHOULDER_HALF_WIDTH_M = 0.18
"""Centre line to a shoulder joint: half the biacromial breadth of an adult (about 0.36 m)."""
HEAD_TOP_M = 0.13
"""Head point to where a hand resting on the head has its palm centre, vertically: the crown
(about 0.10 m above the head's centre) plus half a hand's thickness ..."""
HEAD_FRONT_M = 0.04
"""... and this far toward the face: a pat lands on the front of the crown."""


def facing(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) unit horizontal directions the participants of ``rows`` face, world frame."""
    return _estimate(participants, rows, _FACING)


def left_shoulder(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) the left shoulders of ``rows``: sent, else estimated (module docstring)."""
    return _estimate(participants, rows, _LEFT_SHOULDER)


def head_top(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) where a hand patting the head of ``rows`` rests, world frame."""
    return _estimate(participants, rows, _HEAD_TOP)


_FACING, _LEFT_SHOULDER, _HEAD_TOP = 0, 1, 2
_NONE = np.zeros((0, 4))


def _estimate(participants: ParticipantRows, rows: Rows, what: int) -> np.ndarray:
    index = row_index(rows)
    out = np.empty((len(participants.head) if isinstance(rows, slice) else len(rows), 3))
    q, sent = participants.head_rotation, participants.left_shoulder
    _points(
        np.ascontiguousarray(participants.head, dtype=float),
        np.ascontiguousarray(participants.roots, dtype=float),
        _NONE if q is None else np.ascontiguousarray(q, dtype=float),
        _NONE[:, :3] if sent is None or what != _LEFT_SHOULDER else np.ascontiguousarray(sent),
        index,
        what,
        out,
    )
    return out


@njit(
    types.void(POINTS, POINTS, POINTS, POINTS, types.intp[::1], types.intp, POINTS),
    cache=True,
    error_model="numpy",
)
def _points(
    head: np.ndarray,
    roots: np.ndarray,
    rotation: np.ndarray,
    sent: np.ndarray,
    index: np.ndarray,
    what: int,
    out: np.ndarray,
) -> None:
    """For each row of ``index`` (:func:`~.rows.row_index`): its facing, left shoulder or head
    top (``what``) from the heads, the copies' roots, the sent head rotations and shoulders
    (empty: none sent)."""
    rotated, shoulders = rotation.shape[0] > 0, sent.shape[0] > 0
    for j in range(rows_served(index, head.shape[0])):
        r = nth_row(index, j)
        hx, hy, hz = head[r, 0], head[r, 1], head[r, 2]
        fx, fz = roots[r, 0] - hx, roots[r, 2] - hz
        if rotated:
            x, y, z, w = rotation[r, 0], rotation[r, 1], rotation[r, 2], rotation[r, 3]
            qx, qz = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)
            if math.isfinite(qx + qz) and math.sqrt(qx * qx + qz * qz) > 1e-6:
                fx, fz = qx, qz
        norm = max(math.sqrt(fx * fx + fz * fz), 1e-9)
        fx, fz = fx / norm, fz / norm
        if what == 0:
            out[j, 0], out[j, 1], out[j, 2] = fx, 0.0, fz
        elif what == 1:
            if shoulders and math.isfinite(sent[r, 0] + sent[r, 1] + sent[r, 2]):
                out[j, 0], out[j, 1], out[j, 2] = sent[r, 0], sent[r, 1], sent[r, 2]
            else:
                out[j, 0] = hx + SHOULDER_HALF_WIDTH_M * -fz
                out[j, 1] = hy + SHOULDER_HALF_WIDTH_M * (-SHOULDER_DROP_M / SHOULDER_HALF_WIDTH_M)
                out[j, 2] = hz + SHOULDER_HALF_WIDTH_M * fx
        else:
            out[j, 0] = hx + HEAD_FRONT_M * fx
            out[j, 1] = (hy + HEAD_FRONT_M * 0.0) + HEAD_TOP_M
            out[j, 2] = hz + HEAD_FRONT_M * fz
