"""The high-five (the seed paper's interaction), an :class:`~.interaction.Interaction` plug-in.

Per participant i, in copy i's facing frame (x right, y up, z toward participant i): the copy's
right hand x and y follow participant i's right hand through a minimum-jerk tracker; its z is
the performer's own right-hand z in the performer's body frame, exactly, so the performer
decides *when* to push forward (seed §2.1). A ``"highfive"`` event fires when the copy's hand
(where IK got it) meets the participant's hand.
"""

from __future__ import annotations

import numpy as np

from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import Membership

from .contact import ContactDetector, ContactEvents, ContactThresholds
from .interaction import FrameContext, Interaction
from .minimum_jerk import MinimumJerkTracker


class HighFive(Interaction):
    """The high-five: drives ``right_arm``; events of kind ``"highfive"``.

    ``tracker_options`` go to :class:`~fanfive.control.controller.minimum_jerk.MinimumJerkTracker`
    (default: Yeo et al.'s re-planning with the exact feedback law).
    """

    kind = "highfive"
    limb = "right_arm"

    def __init__(
        self, thresholds: ContactThresholds | None = None, **tracker_options: object
    ) -> None:
        self._tracker_options = tracker_options
        self.contact = ContactDetector(self.kind, thresholds)
        self.reset()

    def reset(self) -> None:
        self.tracker = MinimumJerkTracker(**self._tracker_options)  # type: ignore[arg-type]
        self.contact.reset()

    def apply(self, change: Membership, ctx: FrameContext) -> None:
        self.tracker.remove(~change.keep)
        k = change.n_joined
        if k:
            # A joining copy's hand starts where the performer's is (z then tracks the
            # participant's, unused: the output z is always the performer's).
            self.tracker.add(np.broadcast_to(ctx.performer.points[RIGHT_HAND], (k, 3)))
        self.contact.apply(change)

    def targets(self, ctx: FrameContext) -> np.ndarray:
        # The tracker follows the participant's hand in all three axes; its z is then replaced
        # by the performer's.
        local = np.array(self.tracker.update(ctx.t, ctx.participant_right_hand_local))
        local[:, 2] = ctx.performer.points[RIGHT_HAND, 2]
        return local

    def events(self, ctx: FrameContext, reached: np.ndarray) -> ContactEvents:
        return self.contact.update(ctx.t, reached, ctx.participant_right_hand_local, ctx.ids)
