"""Interactions the performer starts by reaching forward (handshake, shoulder tap, head pat):
the common part of their :class:`~.interaction.HandInteraction` plug-ins.

In each copy's frame: the tracker follows a point between the performer's own hand (not
reaching: the copy's hand mirrors the performer's) and the interaction's target on the
participant (reaching), by :func:`~.performer_motion.engagement`; the hand target is that
tracked point plus the interaction's offset driven exactly by the performer's hand (lift off,
stroke, shake), scaled by the engagement smoothed by the same minimum-jerk law as the hand (so
an offset fades as the hand leaves the target, not before: withdrawing does not tap once more).
Touches are episodes (:class:`~.episodes.EpisodeDetector`), counted once the reach has arrived
(smoothed engagement at least :data:`TOUCH_FROM`; a hand passing near the target on its way
there does not touch).
"""

from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np
from numba import njit, types

from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import Membership

from .contact import ContactEvents
from .episodes import EpisodeDetector
from .interaction import FrameContext, HandInteraction, ParticipantRows, PerformerFrame
from .performer_motion import PerformerSignals, engagement
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, row_index, rows_served

TOUCH_FROM = 0.9
"""Smoothed engagement from which the hand's touches count (``touch_from`` of the class)."""


class ReachingInteraction(HandInteraction):
    """A reach-started interaction; subclasses give the target, the offset, the distance to
    the touched surface and the episode detector."""

    touch_from = TOUCH_FROM

    def __init__(self) -> None:
        self.episodes = self.detector()
        self._target = np.zeros((0, 3))
        self._world = np.zeros((0, 3))
        self._world_of: ParticipantRows | None = None  # whose rows ``_world`` is of
        self._engaged = 0.0
        self.engaged = 0.0
        """The engagement smoothed as the hand is (what scales the offset)."""

    @abstractmethod
    def detector(self) -> EpisodeDetector:
        """The episode detector of this kind."""

    @abstractmethod
    def target_world(self, participants: ParticipantRows, rows: Rows) -> np.ndarray:
        """(k, 3) the hand's target on the participants of ``rows``, world frame."""

    @abstractmethod
    def action(self, performer: PerformerFrame) -> np.ndarray:
        """(3,) the performer-driven offset at full engagement, copy frame."""

    def offset(self, performer: PerformerFrame) -> np.ndarray:
        """(3,) the offset added to the tracked point this frame, copy frame."""
        return self.engaged * self.action(performer)

    def distance(self, reached: np.ndarray, rows: Rows, target: np.ndarray) -> np.ndarray:
        """(k,) metres from the hands of ``rows`` (``reached`` (N, 3), every row) to the
        touched surface at ``target`` (k, 3)."""
        out = np.empty(len(target))
        _distances(np.ascontiguousarray(reached), row_index(rows), target, out)
        return out

    def sweep(self, reached: np.ndarray, rows: Rows, target: np.ndarray) -> np.ndarray | None:
        """(k,) the coordinate strokes are counted along, or None (as :meth:`distance`)."""
        return None

    def reset(self) -> None:
        self.episodes.reset()
        self.engaged = 0.0
        self._world_of = None

    def observe(self, ctx: FrameContext, signals: PerformerSignals) -> None:
        self.engaged = signals.engaged

    def apply(self, change: Membership) -> None:
        self.episodes.apply(change)

    def enter(self, rows: np.ndarray) -> None:
        self.episodes.forget(rows)

    def leave(self, rows: np.ndarray, t: float, ids: tuple[str, ...]) -> ContactEvents:
        return self.episodes.close(rows, t, ids)

    def look_at(self, participants: ParticipantRows, rows: Rows) -> np.ndarray | None:
        return self._target_world(participants, rows)

    def _target_world(self, participants: ParticipantRows, rows: Rows) -> np.ndarray:
        """:meth:`target_world`, made once a frame (the gaze and the goal both need it)."""
        if self._world_of is not participants:
            self._world = self.target_world(participants, rows)
            self._world_of = participants
        return self._world

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        assert ctx.participants is not None
        world = self._target_world(ctx.participants, rows)
        self._target = ctx.copies.to_local_rows(world, rows)
        self._engaged = engagement(ctx.performer)
        own = ctx.performer.points[RIGHT_HAND]
        _toward(own, self._engaged, self._target, row_index(rows), out)
        return out

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        offset = self.offset(ctx.performer)
        _offset_rows(np.ascontiguousarray(tracked), offset, row_index(rows), out)

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        target = self._target
        distance = self.distance(reached, rows, target)
        if self.engaged < self.touch_from:
            distance = np.full(len(distance), np.inf)
        sweep = self.sweep(reached, rows, target)
        return self.episodes.update(ctx.t, rows, distance, ctx.ids, sweep)


@njit(
    types.void(types.float64[::1], types.float64, POINTS, types.intp[::1], POINTS),
    cache=True,
    error_model="numpy",
)
def _toward(
    own: np.ndarray, share: float, target: np.ndarray, index: np.ndarray, out: np.ndarray
) -> None:
    """Rows ``index`` (:func:`~.interaction.row_index`) of ``out`` <- ``own`` (3,) moved the
    ``share`` of the way to each of theirs of ``target`` (k, 3)."""
    for j in range(rows_served(index, out.shape[0])):
        r = nth_row(index, j)
        for x in range(3):
            out[r, x] = own[x] + share * (target[j, x] - own[x])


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


@njit(
    [
        types.void(points, types.intp[::1], POINTS, types.float64[::1])
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    error_model="numpy",
)
def _distances(a: np.ndarray, index: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out`` (k,) <- the distances from the rows ``index`` of ``a`` (N, 3) to ``b`` (k, 3)."""
    for j in range(out.shape[0]):
        r = nth_row(index, j)
        dx, dy, dz = a[r, 0] - b[j, 0], a[r, 1] - b[j, 1], a[r, 2] - b[j, 2]
        out[j] = math.sqrt(dx * dx + dy * dy + dz * dz)
