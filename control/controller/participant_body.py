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
from .rows import POINTS, Rows, nth_row, points3, row_index, rows_served, take_rows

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


def left_shoulder(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) the left shoulders of ``rows``: sent, else estimated (module docstring)."""
    return _taken(participants, rows, "left_shoulder")


def head_top(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) where a hand patting the head of ``rows`` rests, world frame."""
    return _taken(participants, rows, "head_top")


AIMS: tuple[str, ...] = ("right_hand", "left_shoulder", "head_top")
"""What on a participant a copy's hand may go to (:func:`aim_rows`): their right hand, their
left shoulder (:func:`left_shoulder`), the top of their head (:func:`head_top`)."""

_NONE = np.zeros((0, 4))
_NO_POINTS = np.zeros((0, 3))


def aim_code(aim: str) -> int:
    """The code of ``aim`` (one of :data:`AIMS`) in :func:`aim_rows`."""
    return AIMS.index(aim)


def aim_rows(
    participants: ParticipantRows, rows: Rows, aims: str | np.ndarray, out: np.ndarray
) -> None:
    """Rows ``rows`` (:data:`~.rows.Rows`) of ``out`` (N, 3) <- the point ``aims`` (one of
    :data:`AIMS`, or each row's: (N,) int8 :func:`aim_code` s) of their participants, world
    frame, metres (other rows as they are). One compiled pass."""
    q, sent = participants.head_rotation, participants.left_shoulder
    _aim_rows(
        points3(participants.head),
        points3(participants.right_hand),
        points3(participants.roots),
        _NONE if q is None else np.ascontiguousarray(q, dtype=float),
        _NO_POINTS if sent is None else points3(sent),
        row_index(rows),
        _EACH_ONE if isinstance(aims, str) else aims,
        aim_code(aims) if isinstance(aims, str) else 0,
        out,
    )


_EACH_ONE = np.zeros(0, dtype=np.int8)


def _taken(participants: ParticipantRows, rows: Rows, aim: str) -> np.ndarray:
    out = np.empty((len(participants.head), 3))
    aim_rows(participants, rows, aim, out)
    return take_rows(out, rows)


@njit(
    types.void(
        POINTS, POINTS, POINTS, POINTS, POINTS, types.intp[::1], types.int8[::1], types.intp, POINTS
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _aim_rows(
    head: np.ndarray,
    hand: np.ndarray,
    roots: np.ndarray,
    rotation: np.ndarray,
    sent: np.ndarray,
    index: np.ndarray,
    whats: np.ndarray,
    what: int,
    out: np.ndarray,
) -> None:
    """For each row of ``index`` (:func:`~.rows.row_index`): its right hand (aim code 0), left
    shoulder (1) or head top (2), by ``whats`` (N,) or, empty, ``what``, from the heads,
    hands, the copies' roots, the sent head rotations and left shoulders (empty: none sent)."""
    rotated, shoulders = rotation.shape[0] > 0, sent.shape[0] > 0
    for j in range(rows_served(index, head.shape[0])):
        r = nth_row(index, j)
        aim = what if whats.shape[0] == 0 else whats[r]
        if aim == 0:
            out[r, 0], out[r, 1], out[r, 2] = hand[r, 0], hand[r, 1], hand[r, 2]
            continue
        if aim == 1 and shoulders and math.isfinite(sent[r, 0] + sent[r, 1] + sent[r, 2]):
            out[r, 0], out[r, 1], out[r, 2] = sent[r, 0], sent[r, 1], sent[r, 2]
            continue
        hx, hy, hz = head[r, 0], head[r, 1], head[r, 2]
        # Facing: the sent head rotation's yaw, else toward the participant's copy.
        fx, fz = roots[r, 0] - hx, roots[r, 2] - hz
        if rotated:
            x, y, z, w = rotation[r, 0], rotation[r, 1], rotation[r, 2], rotation[r, 3]
            qx, qz = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)
            if math.isfinite(qx + qz) and math.sqrt(qx * qx + qz * qz) > 1e-6:
                fx, fz = qx, qz
        norm = max(math.sqrt(fx * fx + fz * fz), 1e-9)
        fx, fz = fx / norm, fz / norm
        if aim == 1:
            out[r, 0] = hx + SHOULDER_HALF_WIDTH_M * -fz
            out[r, 1] = hy + SHOULDER_HALF_WIDTH_M * (-SHOULDER_DROP_M / SHOULDER_HALF_WIDTH_M)
            out[r, 2] = hz + SHOULDER_HALF_WIDTH_M * fx
        else:
            out[r, 0] = hx + HEAD_FRONT_M * fx
            out[r, 1] = (hy + HEAD_FRONT_M * 0.0) + HEAD_TOP_M
            out[r, 2] = hz + HEAD_FRONT_M * fz
