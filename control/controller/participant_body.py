"""Where a participant's shoulders and the top of their head are, from what they send.

A participant sends their head and right hand, and may send their head's orientation and their
shoulders (``/fanfive/participant/head ... qx qy qz qw``, ``/left_shoulder``, ``/right_shoulder``).
A sent shoulder is used as it is. Otherwise it is estimated: :data:`SHOULDER_DROP_M` below the
head and :data:`SHOULDER_HALF_WIDTH_M` to the side, the side taken from the head's facing: its
sent orientation (yaw only: a nod does not move the shoulders), else toward the participant's
own copy (they are facing it to interact with it). World frame (y up, left-handed: facing
(fx, 0, fz), the participant's left is (-fz, 0, fx)), metres; vectorised over rows.
"""

from __future__ import annotations

import numpy as np

from .interaction import ParticipantRows, Rows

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
    head = participants.head[rows]
    toward = participants.roots[rows] - head
    fx, fz = toward[:, 0], toward[:, 2]
    if participants.head_rotation is not None:
        x, y, z, w = participants.head_rotation[rows].T
        qx, qz = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)
        sent = np.isfinite(qx + qz) & (np.hypot(qx, qz) > 1e-6)
        fx, fz = np.where(sent, qx, fx), np.where(sent, qz, fz)
    norm = np.maximum(np.hypot(fx, fz), 1e-9)
    return np.stack([fx / norm, np.zeros_like(fx), fz / norm], axis=1)


def left_shoulder(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) the left shoulders of ``rows``: sent, else estimated (module docstring)."""
    f = facing(participants, rows)
    est = participants.head[rows] + SHOULDER_HALF_WIDTH_M * np.stack(
        [-f[:, 2], np.full(len(f), -SHOULDER_DROP_M / SHOULDER_HALF_WIDTH_M), f[:, 0]], axis=1
    )
    if participants.left_shoulder is None:
        return est
    sent = participants.left_shoulder[rows]
    return np.where(np.isfinite(sent).all(axis=1, keepdims=True), sent, est)


def head_top(participants: ParticipantRows, rows: Rows) -> np.ndarray:
    """(k, 3) where a hand patting the head of ``rows`` rests, world frame."""
    top = participants.head[rows] + HEAD_FRONT_M * facing(participants, rows)
    top[:, 1] += HEAD_TOP_M
    return top
