"""The head pat (the seed paper's next interaction), a :class:`~.reaching.ReachingInteraction`.

The copy's right hand goes just above the participant's head
(:func:`~.participant_body.head_top`) when the performer reaches forward (arcing over it,
:data:`ARC_M`), strokes across it (the copy's x) as the performer's hand moves sideways
(:func:`~.performer_motion.stroke`) and lifts off as the performer raises it above their own
shoulder (:func:`~.performer_motion.lift`). The copy looks at the top of the head. One
``"head_pat"`` event per pat (touches less than :data:`PAT_GAP_S` apart): start, end, count =
strokes (sideways movements of at least :data:`STROKE_MIN_M` while touching).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .episodes import EpisodeDetector
from .interaction import FrameContext, PerformerFrame
from .performer_motion import lift, stroke
from .reaching import ReachingInteraction
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, row_index, rows_served

ARC_M = 0.2
"""How high over the head the hand comes in (and goes away) ..."""
ARC_RADIUS_M = 0.15
"""... while it is this far or more from the top of the head."""
HEAD_RADIUS_M = 0.09
"""Half a head's width: the hand is over the head within this of its top's centre line."""
PAT_ON_M = 0.02
"""Touching: the hand within 2 cm of the top of the head ..."""
PAT_OFF_M = 0.04
"""... and no longer, more than 4 cm off it."""
PAT_GAP_S = 0.5
"""Touches closer than this are one pat."""
STROKE_MIN_M = 0.03
"""A stroke: the hand moving at least this far one way across the head while touching it."""


class HeadPat(ReachingInteraction):
    """Pats on the participant's head; events of kind ``"head_pat"``."""

    kind = "head_pat"
    event_kind = "head_pat"
    aim = "head_top"
    looks_at_aim = True

    def detector(self) -> EpisodeDetector:
        # Height above the top of the head while over it (within HEAD_RADIUS_M across); a hand
        # beside the head is not on it.
        return EpisodeDetector(
            self.event_kind, PAT_ON_M, PAT_OFF_M, PAT_GAP_S, STROKE_MIN_M, HEAD_RADIUS_M
        )

    def action(self, performer: PerformerFrame) -> np.ndarray:
        return np.array([stroke(performer), lift(performer), 0.0])

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        # The hand comes down onto the head from above: held up by ARC_M while the tracked
        # point is ARC_RADIUS_M or more from the top of the head, less as it nears.
        offset = self.offset(ctx.performer)
        height = self.engaged * ARC_M
        _arc(self._target, np.ascontiguousarray(tracked), offset, height, row_index(rows), out)


@njit(
    [
        types.void(POINTS, points, types.float64[::1], types.float64, types.intp[::1], POINTS)
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    error_model="numpy",
)
def _arc(
    target: np.ndarray,
    tracked: np.ndarray,
    offset: np.ndarray,
    height: float,
    index: np.ndarray,
    out: np.ndarray,
) -> None:
    """The patting hands: rows ``index`` (:func:`~.interaction.row_index`) of ``out`` <- their
    tracked points (``tracked`` (N, 3)) plus the ``offset`` (3,), held up by ``height`` metres
    while :data:`ARC_RADIUS_M` or more from their ``target`` (N, 3), less as they near, copy
    frames."""
    for j in range(rows_served(index, tracked.shape[0])):
        r = nth_row(index, j)
        gx, gy, gz = (
            tracked[r, 0] - target[r, 0],
            tracked[r, 1] - target[r, 1],
            tracked[r, 2] - target[r, 2],
        )
        far = min(math.sqrt(gx * gx + gy * gy + gz * gz) / ARC_RADIUS_M, 1.0)
        out[r, 0] = tracked[r, 0] + offset[0]
        out[r, 1] = (tracked[r, 1] + offset[1]) + height * far
        out[r, 2] = tracked[r, 2] + offset[2]
