"""How the performer's own right hand starts and drives each interaction (the triggers).

All in the performer's body frame (x right, y up, z forward, metres), relative to their right
shoulder joint; every quantity here is a function of the performer's pose at this instant, so
it moves exactly as fast as the performer's hand does, with no lag:

- high-five: the push forward, z itself (seed §2.1: the performer decides when).
- handshake, shoulder tap, head pat: reaching forward starts them. :func:`engagement` is 0
  with the hand less than :data:`REACH_START_M` in front of the shoulder, 1 from
  :data:`REACH_FULL_M` on (smoothstep between): the copy's hand goes from mirroring the
  performer's to its target on the participant.
- shoulder tap and head pat: raising the hand lifts the copy's hand off the target,
  :func:`lift` = how far the performer's hand is above their own shoulder (0 to
  :data:`LIFT_MAX_M`). Tapping in the air at shoulder height taps the participant's shoulder;
  the same at shoulder height pats the head.
- head pat: moving the hand sideways strokes, :func:`stroke` = the hand's x from
  :data:`STROKE_CENTRE_M` (within +- :data:`STROKE_MAX_M`), along the copy's x over the
  participant's head.
- handshake: moving the hand up and down shakes (:class:`~.handshake.Handshake`: the hand's
  height less its minimum-jerk-smoothed height, within +- its ``SHAKE_MAX_M``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.points import RIGHT_HAND

from .interaction import PerformerFrame
from .minimum_jerk import MinimumJerkTracker

REACH_START_M = 0.12
"""Hand this far in front of the shoulder: not reaching yet (a hand at rest hangs 0-0.1 m)."""
REACH_FULL_M = 0.32
"""Hand this far in front: fully reaching (an arm's length is about 0.55-0.65 m)."""
LIFT_MAX_M = 0.15
"""Highest the copy's hand lifts off a shoulder or a head."""
STROKE_CENTRE_M = -0.05
"""Where a stroke is centred: a hand reaching forward comes a little inside the shoulder."""
STROKE_MAX_M = 0.08
"""Furthest a stroke goes to each side of the head's centre (a head is about 0.15 m wide)."""


def engagement(performer: PerformerFrame) -> float:
    """0 (not reaching) to 1 (reaching forward): smoothstep of the forward reach."""
    z = performer.right_hand_from_shoulder[2]
    u = min(max((z - REACH_START_M) / (REACH_FULL_M - REACH_START_M), 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def lift(performer: PerformerFrame) -> float:
    """How far above their own shoulder the performer holds the hand, 0 to LIFT_MAX_M."""
    return min(max(performer.right_hand_from_shoulder[1], 0.0), LIFT_MAX_M)


def stroke(performer: PerformerFrame) -> float:
    """The hand's sideways offset from STROKE_CENTRE_M, within +- STROKE_MAX_M."""
    x = performer.right_hand_from_shoulder[0] - STROKE_CENTRE_M
    return min(max(x, -STROKE_MAX_M), STROKE_MAX_M)


@dataclass
class PerformerSignals:
    """This frame's triggers, raw and smoothed by the minimum-jerk law the copies' hands follow
    (so what fades with them fades as they move). Metres, body frame. A plain dataclass,
    read-only by convention, as the controller's other per-frame records
    (:mod:`.interaction`).

    Attributes:
        engagement: :func:`engagement` now.
        engaged: the engagement smoothed.
        height: the performer's right-hand height now.
        smooth_height: that height smoothed (the handshake's shake is the difference).
    """

    engagement: float
    engaged: float
    height: float
    smooth_height: float


class PerformerSmoother:
    """One minimum-jerk tracker of (engagement, hand height) shared by every interaction."""

    def __init__(self) -> None:
        self.tracker = MinimumJerkTracker()

    def reset(self) -> None:
        self.tracker.reset()

    def update(self, performer: PerformerFrame) -> PerformerSignals:
        """The signals at the performer's time (call once per frame, times increasing)."""
        e, y = engagement(performer), float(performer.points[RIGHT_HAND, 1])
        now = np.array([[e, y, 0.0]])
        if not len(self.tracker):
            self.tracker.add(now)
        smooth_e, smooth_y, _ = self.tracker.update(performer.t, now)[0].tolist()
        return PerformerSignals(e, smooth_e, y, smooth_y)
