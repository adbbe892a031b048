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
from .interaction import FrameContext, ParticipantRows, PerformerFrame, Rows
from .participant_body import head_top
from .performer_motion import lift, stroke
from .reaching import ReachingInteraction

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

    def detector(self) -> EpisodeDetector:
        return EpisodeDetector(self.event_kind, PAT_ON_M, PAT_OFF_M, PAT_GAP_S, STROKE_MIN_M)

    def target_world(self, participants: ParticipantRows, rows: Rows) -> np.ndarray:
        return head_top(participants, rows)

    def action(self, performer: PerformerFrame) -> np.ndarray:
        return np.array([stroke(performer), lift(performer), 0.0])

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray) -> np.ndarray:
        # The hand comes down onto the head from above: held up by ARC_M while the tracked
        # point is ARC_RADIUS_M or more from the top of the head, less as it nears.
        out = np.empty((len(tracked), 3))
        offset = self.offset(ctx.performer)
        _arc(self._target, np.ascontiguousarray(tracked), offset, self.engaged * ARC_M, out)
        return out

    def distance(self, reached: np.ndarray, target: np.ndarray) -> np.ndarray:
        # Height above the top of the head while over it (within HEAD_RADIUS_M across); a hand
        # beside the head is not on it (infinitely far).
        out = np.empty(len(reached))
        _over_head(np.ascontiguousarray(reached), target, out)
        return out

    def sweep(self, reached: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        return reached[:, 0] - target[:, 0]


_POINTS = types.float64[:, ::1]
_READ_ONLY_POINTS = types.Array(types.float64, 2, "C", readonly=True)


@njit(
    [
        types.void(_POINTS, points, types.float64[::1], types.float64, _POINTS)
        for points in (_POINTS, _READ_ONLY_POINTS)
    ],
    cache=True,
    error_model="numpy",
)
def _arc(
    target: np.ndarray, tracked: np.ndarray, offset: np.ndarray, height: float, out: np.ndarray
) -> None:
    """The patting hands (k, 3): each tracked point plus the ``offset`` (3,), held up by
    ``height`` metres while :data:`ARC_RADIUS_M` or more from its ``target``, less as it
    nears, copy frames."""
    for i in range(tracked.shape[0]):
        gx, gy, gz = (
            tracked[i, 0] - target[i, 0],
            tracked[i, 1] - target[i, 1],
            tracked[i, 2] - target[i, 2],
        )
        far = min(math.sqrt(gx * gx + gy * gy + gz * gz) / ARC_RADIUS_M, 1.0)
        out[i, 0] = tracked[i, 0] + offset[0]
        out[i, 1] = (tracked[i, 1] + offset[1]) + height * far
        out[i, 2] = tracked[i, 2] + offset[2]


@njit(
    [types.void(points, _POINTS, types.float64[::1]) for points in (_POINTS, _READ_ONLY_POINTS)],
    cache=True,
    error_model="numpy",
)
def _over_head(hands: np.ndarray, top: np.ndarray, out: np.ndarray) -> None:
    """``out`` <- each hand's height (k,) above the top of the head while within
    :data:`HEAD_RADIUS_M` of its centre line across, else infinity."""
    for i in range(hands.shape[0]):
        dx, dz = hands[i, 0] - top[i, 0], hands[i, 2] - top[i, 2]
        over = math.sqrt(dx * dx + dz * dz) <= HEAD_RADIUS_M
        out[i] = abs(hands[i, 1] - top[i, 1]) if over else math.inf
