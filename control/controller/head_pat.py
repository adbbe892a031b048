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

from .episodes import EpisodeDetector
from .interaction import PerformerFrame
from .performer_motion import lift, stroke
from .reaching import ARC, ReachingInteraction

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
    compose_mode = ARC

    def detector(self) -> EpisodeDetector:
        # Height above the top of the head while over it (within HEAD_RADIUS_M across); a hand
        # beside the head is not on it.
        return EpisodeDetector(
            self.event_kind, PAT_ON_M, PAT_OFF_M, PAT_GAP_S, STROKE_MIN_M, HEAD_RADIUS_M
        )

    def action(self, performer: PerformerFrame) -> tuple[float, float, float]:
        return stroke(performer), lift(performer), 0.0

    def compose_params(self, performer: PerformerFrame) -> tuple[float, ...]:
        # The hand comes down onto the head from above: held up by ARC_M while the tracked
        # point is ARC_RADIUS_M or more from the top of the head, less as it nears.
        return (*self.offset(performer), self.engaged * ARC_M, ARC_RADIUS_M, 0.0)
