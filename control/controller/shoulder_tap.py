"""The shoulder tap (the seed paper's next interaction), a :class:`~.reaching.ReachingInteraction`.

The copy's right hand goes to the participant's left shoulder (the one on the copy's right,
facing them; :func:`~.participant_body.left_shoulder`: sent, or estimated from the head) when
the performer reaches forward, and lifts off it as far as the performer's hand is above their
own shoulder (:func:`~.performer_motion.lift`): tapping at shoulder height taps. The copy looks
at the shoulder (its body keeps facing the participant, the shoulder in front of its right
hand). One ``"shoulder_tap"`` event per series of taps
(touches less than :data:`TAP_SERIES_GAP_S` apart): start, end, count = taps.
"""

from __future__ import annotations

from .episodes import EpisodeDetector
from .interaction import PerformerFrame
from .performer_motion import lift
from .reaching import ReachingInteraction

TAP_ON_M = 0.02
"""A tap touches when the hand comes within 2 cm of the shoulder point ..."""
TAP_OFF_M = 0.04
"""... and has ended when it is more than 4 cm off it again."""
TAP_SERIES_GAP_S = 1.0
"""Taps closer than this are one series (a "tap tap" is about 0.3-0.5 s apart)."""


class ShoulderTap(ReachingInteraction):
    """Taps on the participant's shoulder; events of kind ``"shoulder_tap"``."""

    kind = "shoulder_tap"
    event_kind = "shoulder_tap"
    aim = "left_shoulder"
    looks_at_aim = True

    def detector(self) -> EpisodeDetector:
        return EpisodeDetector(self.event_kind, TAP_ON_M, TAP_OFF_M, TAP_SERIES_GAP_S)

    def action(self, performer: PerformerFrame) -> tuple[float, float, float]:
        return 0.0, lift(performer), 0.0
