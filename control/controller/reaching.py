"""Interactions the performer starts by reaching forward (handshake, shoulder tap, head pat):
the common part of their :class:`~.interaction.HandInteraction` plug-ins.

In each copy's frame: the tracker follows a point between the performer's own hand (not
reaching: the copy's hand mirrors the performer's) and the interaction's target on the
participant (reaching; its ``aim``, made for every row in one pass by
:class:`~.chosen.ChosenInteractions`), by :func:`~.performer_motion.engagement`; the hand
target is that tracked point plus the interaction's offset driven exactly by the performer's
hand (lift off, stroke, shake), scaled by the engagement smoothed by the same minimum-jerk law
as the hand (so an offset fades as the hand leaves the target, not before: withdrawing does not
tap once more).
Touches are episodes (:class:`~.episodes.EpisodeDetector`), counted once the reach has arrived
(smoothed engagement at least :data:`TOUCH_FROM`; a hand passing near the target on its way
there does not touch).
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
from numba import njit, types

from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import Membership

from .contact import ContactEvents
from .episodes import EpisodeDetector
from .interaction import FrameContext, HandInteraction, PerformerFrame
from .performer_motion import PerformerSignals, engagement
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, points3, row_index, rows_served

TOUCH_FROM = 0.9
"""Smoothed engagement from which the hand's touches count (``touch_from`` of the class)."""


class ReachingInteraction(HandInteraction):
    """A reach-started interaction; subclasses give the target (``aim``), the offset and the
    episode detector (which measures the distance to the touched surface)."""

    touch_from = TOUCH_FROM

    def __init__(self) -> None:
        self.episodes = self.detector()
        self._world = np.zeros((0, 3))  # this frame's aims (N, 3), world ...
        self._target = np.zeros((0, 3))  # ... and copy frames
        self._engaged = 0.0
        self.engaged = 0.0
        """The engagement smoothed as the hand is (what scales the offset)."""

    @abstractmethod
    def detector(self) -> EpisodeDetector:
        """The episode detector of this kind."""

    @abstractmethod
    def action(self, performer: PerformerFrame) -> np.ndarray:
        """(3,) the performer-driven offset at full engagement, copy frame."""

    def offset(self, performer: PerformerFrame) -> np.ndarray:
        """(3,) the offset added to the tracked point this frame, copy frame."""
        return self.engaged * self.action(performer)

    def reset(self) -> None:
        self.episodes.reset()
        self.engaged = 0.0

    def observe(self, ctx: FrameContext, signals: PerformerSignals) -> None:
        self.engaged = signals.engaged

    def apply(self, change: Membership) -> None:
        self.episodes.apply(change)

    def enter(self, rows: np.ndarray) -> None:
        self.episodes.forget(rows)

    def leave(self, rows: np.ndarray, t: float, ids: tuple[str, ...]) -> ContactEvents:
        return self.episodes.close(rows, t, ids)

    def aimed(self, world: np.ndarray) -> None:
        self._world = world

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        self._engaged = share = engagement(ctx.performer)
        own = ctx.performer.points[RIGHT_HAND]
        index = row_index(rows)
        if self.aim == "right_hand":
            # In the copies' frames already (the high-five's goal).
            self._target = ctx.participant_right_hand_local
            _toward(own, share, self._target, index, out)
            return out
        if len(self._target) != len(out):
            self._target = np.empty((len(out), 3))
        copies = ctx.copies
        _toward_local(
            points3(copies.roots),
            np.ascontiguousarray(copies.cos, dtype=float),
            np.ascontiguousarray(copies.sin, dtype=float),
            points3(self._world),
            own,
            share,
            index,
            self._target,
            out,
        )
        return out

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        offset = self.offset(ctx.performer)
        _offset_rows(np.ascontiguousarray(tracked), offset, row_index(rows), out)

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        away = self.engaged < self.touch_from
        return self.episodes.update(ctx.t, rows, reached, self._target, ctx.ids, away)


@njit(
    types.void(types.float64[::1], types.float64, POINTS, types.intp[::1], POINTS),
    cache=True,
    error_model="numpy",
)
def _toward(
    own: np.ndarray, share: float, target: np.ndarray, index: np.ndarray, out: np.ndarray
) -> None:
    """Rows ``index`` (:func:`~.interaction.row_index`) of ``out`` <- ``own`` (3,) moved the
    ``share`` of the way to theirs of ``target`` (N, 3)."""
    for j in range(rows_served(index, out.shape[0])):
        r = nth_row(index, j)
        for x in range(3):
            out[r, x] = own[x] + share * (target[r, x] - own[x])


@njit(
    types.void(
        POINTS,
        types.float64[::1],
        types.float64[::1],
        POINTS,
        types.float64[::1],
        types.float64,
        types.intp[::1],
        POINTS,
        POINTS,
    ),
    cache=True,
    error_model="numpy",
)
def _toward_local(
    roots: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    world: np.ndarray,
    own: np.ndarray,
    share: float,
    index: np.ndarray,
    target: np.ndarray,
    out: np.ndarray,
) -> None:
    """Rows ``index`` of ``target`` (N, 3) <- those of ``world`` (N, 3) in their copies' frames
    (origins ``roots``, yaws' ``cos`` and ``sin``, as
    :meth:`~.interaction.CopyFrames.to_local`), and of ``out`` <- :func:`_toward` them: one
    pass."""
    for j in range(rows_served(index, out.shape[0])):
        r = nth_row(index, j)
        c, s = cos[r], sin[r]
        dx, dz = world[r, 0] - roots[r, 0], world[r, 2] - roots[r, 2]
        target[r, 0] = c * dx - s * dz
        target[r, 1] = world[r, 1] - roots[r, 1]
        target[r, 2] = s * dx + c * dz
        for x in range(3):
            out[r, x] = own[x] + share * (target[r, x] - own[x])


@njit(
    [
        types.void(points, types.float64[::1], types.intp[::1], POINTS)
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    error_model="numpy",
)
def _offset_rows(
    points: np.ndarray, offset: np.ndarray, index: np.ndarray, out: np.ndarray
) -> None:
    """Rows ``index`` of ``out`` <- those of ``points`` (N, 3) plus ``offset`` (3,)."""
    for j in range(rows_served(index, points.shape[0])):
        r = nth_row(index, j)
        for x in range(3):
            out[r, x] = points[r, x] + offset[x]
