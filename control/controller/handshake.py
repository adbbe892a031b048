"""The handshake (握手会, the VTuber meet-and-greet), a :class:`~.reaching.ReachingInteraction`.

The copy's right hand goes to the participant's right hand, palm to palm, when the performer
reaches forward (a handshake is offered at waist-to-chest height; the grip is wherever the
participant holds their hand). Within :data:`GRIP_RADIUS_M` of it the hand locks on: it follows
the participant's hand directly, with no tracker lag, weighted by closeness (continuous), and
shakes up and down as the performer's hand does (the performer's hand height less its minimum-
jerk-smoothed height, within +- :data:`SHAKE_MAX_M`); the lock lets go as the performer starts
to withdraw (engagement below 1, none below :data:`LOCK_FROM`). The copy looks at the
participant's face. One ``"handshake"`` event per grip: start, end (end - start is the grip
duration), count 1 (regrips within :data:`GRIP_GAP_S` are one handshake, counted).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .episodes import EpisodeDetector
from .interaction import FrameContext, PerformerFrame
from .performer_motion import PerformerSignals
from .reaching import ReachingInteraction
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, row_index, rows_served

GRIP_RADIUS_M = 0.06
"""The copy's hand locks onto the participant's from this close (a palm is about 8 cm wide)."""
GRIP_ON_M = 0.02
"""Gripped: the hands within 2 cm ..."""
GRIP_OFF_M = 0.05
"""... released: more than 5 cm apart (above the shake's reach)."""
GRIP_GAP_S = 0.3
"""A release shorter than this is a regrip of the same handshake."""
LOCK_FROM = 0.5
"""Engagement below which the hand no longer locks on (withdrawing lets go at once)."""
SHAKE_MAX_M = 0.03
"""The shake's amplitude at most (a handshake moves the hands 2-4 cm)."""


class Handshake(ReachingInteraction):
    """Handshakes; events of kind ``"handshake"``."""

    kind = "handshake"
    event_kind = "handshake"
    aim = "right_hand"  # the copy looks at the participant's face
    touch_from = 0.0  # the grip is the hands meeting (it locks only when reaching)

    def __init__(self) -> None:
        super().__init__()
        self._shake = 0.0

    def detector(self) -> EpisodeDetector:
        return EpisodeDetector(self.event_kind, GRIP_ON_M, GRIP_OFF_M, GRIP_GAP_S)

    def reset(self) -> None:
        super().reset()
        self._shake = 0.0

    def observe(self, ctx: FrameContext, signals: PerformerSignals) -> None:
        super().observe(ctx, signals)
        height = signals.height - signals.smooth_height
        self._shake = min(max(height, -SHAKE_MAX_M), SHAKE_MAX_M)

    def action(self, performer: PerformerFrame) -> np.ndarray:
        return np.array([0.0, self._shake, 0.0])

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        lock = min(max((self._engaged - LOCK_FROM) / (1.0 - LOCK_FROM), 0.0), 1.0)
        shake = self.offset(ctx.performer)
        _grip(self._target, np.ascontiguousarray(tracked), lock, shake, row_index(rows), out)


@njit(
    [
        types.void(POINTS, points, types.float64, types.float64[::1], types.intp[::1], POINTS)
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    error_model="numpy",
)
def _grip(
    target: np.ndarray,
    tracked: np.ndarray,
    lock: float,
    shake: np.ndarray,
    index: np.ndarray,
    out: np.ndarray,
) -> None:
    """The gripping hands: rows ``index`` (:func:`~.interaction.row_index`) of ``out`` <-
    their tracked points (``tracked`` (N, 3)) pulled onto their targets (``target`` (N, 3), the
    participants' hands) by closeness within :data:`GRIP_RADIUS_M`, times ``lock``, with the
    ``shake`` (3,) on top, copy frames."""
    for j in range(rows_served(index, tracked.shape[0])):
        r = nth_row(index, j)
        gx, gy, gz = (
            target[r, 0] - tracked[r, 0],
            target[r, 1] - tracked[r, 1],
            target[r, 2] - tracked[r, 2],
        )
        closeness = 1.0 - math.sqrt(gx * gx + gy * gy + gz * gz) / GRIP_RADIUS_M
        grip = min(max(closeness, 0.0), 1.0) * lock
        out[r, 0] = tracked[r, 0] + grip * (gx + shake[0])
        out[r, 1] = tracked[r, 1] + grip * (gy + shake[1])
        out[r, 2] = tracked[r, 2] + grip * (gz + shake[2])
