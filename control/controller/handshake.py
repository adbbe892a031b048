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

from .episodes import EpisodeDetector
from .interaction import FrameContext, PerformerFrame
from .performer_motion import PerformerSignals
from .reaching import GRIP, ReachingInteraction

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
    # Pulled onto the participant's hand by closeness within GRIP_RADIUS_M, times the lock,
    # with the shake on top.
    compose_mode = GRIP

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

    def action(self, performer: PerformerFrame) -> tuple[float, float, float]:
        return 0.0, self._shake, 0.0

    def compose_params(self, performer: PerformerFrame) -> tuple[float, ...]:
        lock = min(max((self._engaged - LOCK_FROM) / (1.0 - LOCK_FROM), 0.0), 1.0)
        return (*self.offset(performer), 0.0, GRIP_RADIUS_M, lock)
