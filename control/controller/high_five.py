"""The high-five (the seed paper's interaction), a :class:`~.interaction.HandInteraction`.

Per participant i, in copy i's facing frame (x right, y up, z toward participant i): the copy's
right hand x and y follow participant i's right hand through the (speed-limited) minimum-jerk
tracker; its z is the performer's own right-hand z in the performer's body frame, exactly, so
the performer decides *when* to push forward (seed §2.1). A ``"highfive"`` event fires when the
copy's hand (where IK got it) meets the participant's hand; the copy looks at their face.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import Membership

from .contact import ContactDetector, ContactEvents, ContactThresholds
from .interaction import FrameContext, HandInteraction
from .rows import POINTS, READ_ONLY_POINTS, Rows, copy_rows, nth_row, row_index, rows_served


class HighFive(HandInteraction):
    """The high-five; events of kind ``"highfive"`` (start = end = the contact, count 1)."""

    kind = "high_five"
    event_kind = "highfive"

    def __init__(self, thresholds: ContactThresholds | None = None) -> None:
        self.contact = ContactDetector(self.event_kind, thresholds)

    def reset(self) -> None:
        self.contact.reset()

    def apply(self, change: Membership) -> None:
        self.contact.apply(change)

    def enter(self, rows: np.ndarray) -> None:
        self.contact.forget(rows)

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        # The tracker follows the participant's hand in all three axes; its z is then replaced
        # by the performer's.
        if isinstance(rows, slice):
            return ctx.participant_right_hand_local
        copy_rows(ctx.participant_right_hand_local, rows, out)
        return out

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        z = float(ctx.performer.points[RIGHT_HAND, 2])
        _with_z(np.ascontiguousarray(tracked), z, row_index(rows), out)

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        theirs = ctx.participant_right_hand_local
        return self.contact.update(ctx.t, reached, theirs, ctx.ids, rows)


@njit(
    [
        types.void(points, types.float64, types.intp[::1], POINTS)
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    nogil=True,
)
def _with_z(points: np.ndarray, z: float, index: np.ndarray, out: np.ndarray) -> None:
    """Rows ``index`` (:func:`~.interaction.row_index`) of ``out`` <- those of ``points``
    (N, 3) with z replaced by ``z``."""
    for j in range(rows_served(index, points.shape[0])):
        r = nth_row(index, j)
        out[r, 0], out[r, 1], out[r, 2] = points[r, 0], points[r, 1], z
