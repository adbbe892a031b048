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

import math
from abc import abstractmethod

import numpy as np
from numba import njit, types

from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import Membership

from .contact import ContactEvents
from .episodes import EpisodeDetector
from .interaction import FrameContext, HandInteraction, PerformerFrame, into_copy_frame
from .performer_motion import PerformerSignals, engagement
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, points3, row_index, rows_served

TOUCH_FROM = 0.9
"""Smoothed engagement from which the hand's touches count (``touch_from`` of the class)."""


SHIFT, ARC, GRIP = 0, 1, 2
"""How a reach's hand target is made from its tracked point (:meth:`ReachingInteraction.compose`):
plus the offset; plus the offset, held up by a height while a radius or more from the target
(:class:`~.head_pat.HeadPat`); pulled onto the target by closeness within a radius, times a
lock, with the offset on top (:class:`~.handshake.Handshake`)."""


class ReachingInteraction(HandInteraction):
    """A reach-started interaction; subclasses give the target (``aim``), the offset, how the
    hand target is composed (``compose_mode``, :meth:`compose_params`) and the episode
    detector (which measures the distance to the touched surface)."""

    touch_from = TOUCH_FROM
    compose_mode = SHIFT

    def __init__(self) -> None:
        self.episodes = self.detector()
        self.episode_kind = 0  # its kind code in ``episodes``
        self._shares_episodes = False
        self._world = np.zeros((0, 3))  # this frame's aims (N, 3), world ...
        self._target = np.zeros((0, 3))  # ... and copy frames
        self._alone = SideBySide([self])  # its rows' goals and targets when served alone
        self._engaged = 0.0
        self.engaged = 0.0
        """The engagement smoothed as the hand is (what scales the offset)."""

    @abstractmethod
    def detector(self) -> EpisodeDetector:
        """The episode detector of this kind."""

    @abstractmethod
    def action(self, performer: PerformerFrame) -> tuple[float, float, float]:
        """The performer-driven offset (x, y, z) at full engagement, copy frame (floats: one
        frame's few numbers cost less as floats than as an array)."""

    def offset(self, performer: PerformerFrame) -> tuple[float, float, float]:
        """The offset (x, y, z) added to the tracked point this frame, copy frame."""
        e = self.engaged
        x, y, z = self.action(performer)
        return e * x, e * y, e * z

    def compose_params(self, performer: PerformerFrame) -> tuple[float, ...]:
        """This frame's offset (3 floats, copy frame), then the height, radius (metres) and
        lock of ``compose_mode``."""
        return (*self.offset(performer), 0.0, 0.0, 0.0)

    def share_episodes(self, episodes: EpisodeDetector, kind: int) -> None:
        """Keep this plug-in's episodes in ``episodes`` (shared with other plug-ins,
        :meth:`SideBySide.share_episodes`, which resets it and applies joins and leaves), as
        its kind ``kind``."""
        self.episodes, self.episode_kind, self._shares_episodes = episodes, kind, True

    def reset(self) -> None:
        if not self._shares_episodes:
            self.episodes.reset()
        self.engaged = 0.0

    def observe(self, ctx: FrameContext, signals: PerformerSignals) -> None:
        self.engaged = signals.engaged

    def apply(self, change: Membership) -> None:
        if not self._shares_episodes:
            self.episodes.apply(change)

    def enter(self, rows: np.ndarray) -> None:
        self.episodes.forget(rows)

    def leave(self, rows: np.ndarray, t: float, ids: tuple[str, ...]) -> ContactEvents:
        return self.episodes.close(rows, t, ids, self.episode_kind)

    def aimed(self, world: np.ndarray) -> None:
        self._world = world

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        return self._alone.goal(ctx, rows, out)

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        self._alone.compose(ctx, rows, tracked, out)

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        away = self.engaged < self.touch_from
        return self.episodes.update(
            ctx.t, rows, reached, self._target, ctx.ids, away, self.episode_kind
        )


_ONE = np.zeros(0, dtype=np.int8)
"""No member code per row: the rows come in spans, each of one member (:class:`SideBySide`)."""


@njit(inline="always")
def _member_of(each: bool, member: np.ndarray, spans: np.ndarray, r: int, j: int, m: int) -> int:
    """The member of row ``r``, the ``j``-th served: ``member[r]`` when ``each``, else the
    member whose span of the served rows holds ``j`` (``m``: the previous served row's; the
    rows come member after member)."""
    if each:
        return member[r]
    while j >= spans[m + 1]:
        m += 1
    return m


@njit(
    types.void(
        POINTS,
        types.float64[::1],
        types.float64[::1],
        POINTS,
        POINTS,
        POINTS,
        types.intp[::1],
        types.int8[::1],
        types.intp[::1],
        types.float64[::1],
        types.float64,
        types.intp[::1],
        POINTS,
        POINTS,
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _reach_goals(
    roots: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    hand: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    sources: np.ndarray,
    member: np.ndarray,
    spans: np.ndarray,
    own: np.ndarray,
    share: float,
    index: np.ndarray,
    target: np.ndarray,
    out: np.ndarray,
) -> None:
    """Rows ``index`` of ``target`` (N, 3) <- their aims in their copies' frames: by their
    member's ``sources``: 0 ``hand`` (N, 3, copy frames already), 1 ``first``, 2 ``second``
    (N, 3 world: turned into the frames of origins ``roots``, yaws' ``cos`` and ``sin``,
    :func:`~.interaction.into_copy_frame`); and of ``out`` <- ``own`` (3,) moved the
    ``share`` of the way to them. Row r is of member ``member[r]``; with ``member`` empty the
    served rows j in ``spans[m]:spans[m + 1]`` are of member m (each member's settings then
    stay put over its rows)."""
    each, m = member.shape[0] > 0, 0
    ox, oy, oz = own[0], own[1], own[2]
    for j in range(rows_served(index, out.shape[0])):
        r = nth_row(index, j)
        m = _member_of(each, member, spans, r, j, m)
        source = sources[m]
        if source == 0:
            tx, ty, tz = hand[r, 0], hand[r, 1], hand[r, 2]
        else:
            if source == 1:
                wx, wy, wz = first[r, 0], first[r, 1], first[r, 2]
            else:
                wx, wy, wz = second[r, 0], second[r, 1], second[r, 2]
            tx, ty, tz = into_copy_frame(
                wx, wy, wz, roots[r, 0], roots[r, 1], roots[r, 2], cos[r], sin[r]
            )
        # Written from registers (read back from target, each store would be reloaded).
        target[r, 0], target[r, 1], target[r, 2] = tx, ty, tz
        out[r, 0] = ox + share * (tx - ox)
        out[r, 1] = oy + share * (ty - oy)
        out[r, 2] = oz + share * (tz - oz)


@njit(
    [
        types.void(
            points,
            POINTS,
            POINTS,
            types.intp[::1],
            types.int8[::1],
            types.intp[::1],
            types.intp[::1],
            POINTS,
        )
        for points in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _reach_targets(
    tracked: np.ndarray,
    target: np.ndarray,
    params: np.ndarray,
    modes: np.ndarray,
    member: np.ndarray,
    spans: np.ndarray,
    index: np.ndarray,
    out: np.ndarray,
) -> None:
    """Rows ``index`` of ``out`` (N, 3) <- their hand targets from ``tracked`` and ``target``
    (N, 3) by their member's mode (:data:`SHIFT`, :data:`ARC`, :data:`GRIP`) and ``params``
    (offset x, y, z, height, radius, lock), copy frames; rows' members as in
    :func:`_reach_goals`."""
    each, m, k = member.shape[0] > 0, 0, -1
    mode, ox, oy, oz, height, radius, lock = 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(rows_served(index, out.shape[0])):
        r = nth_row(index, j)
        m = _member_of(each, member, spans, r, j, m)
        if m != k:  # the member's settings, loaded when the member changes
            k = m
            mode = modes[m]
            ox, oy, oz, height, radius, lock = (
                params[m, 0],
                params[m, 1],
                params[m, 2],
                params[m, 3],
                params[m, 4],
                params[m, 5],
            )
        px, py, pz = tracked[r, 0], tracked[r, 1], tracked[r, 2]
        if mode == 2:  # GRIP
            gx, gy, gz = target[r, 0] - px, target[r, 1] - py, target[r, 2] - pz
            closeness = 1.0 - math.sqrt(gx * gx + gy * gy + gz * gz) / radius
            grip = min(max(closeness, 0.0), 1.0) * lock
            out[r, 0] = px + grip * (gx + ox)
            out[r, 1] = py + grip * (gy + oy)
            out[r, 2] = pz + grip * (gz + oz)
        elif mode == 1:  # ARC
            gx, gy, gz = px - target[r, 0], py - target[r, 1], pz - target[r, 2]
            far = min(math.sqrt(gx * gx + gy * gy + gz * gz) / radius, 1.0)
            out[r, 0] = px + ox
            out[r, 1] = (py + oy) + height * far
            out[r, 2] = pz + oz
        else:  # SHIFT
            out[r, 0] = px + ox
            out[r, 1] = py + oy
            out[r, 2] = pz + oz


class SideBySide:
    """Several reaching plug-ins ``members`` (or one) serving their rows together: the goals
    and hand targets of all their rows in one pass each (:func:`_reach_goals`,
    :func:`_reach_targets`) rather than one per plug-in. Their rows are scattered over the
    table, so that each plug-in's pass alone touches nearly every cache line of the arrays it
    reads (at 100,000 rows, three such passes cost about three passes over every row). Their
    episodes, kept in one detector (:meth:`share_episodes`), are measured in one pass too."""

    def __init__(self, members: list[ReachingInteraction]) -> None:
        self.members = members
        self.member = _ONE
        """(N,) int8: each row's member (rows of none: anything), or empty: the rows come
        member after member, ``spans`` (or, ``None``, all of the first member)."""
        self.spans: np.ndarray | None = None
        """(members + 1,) intp: member m's rows are the served rows ``spans[m]:spans[m + 1]``."""
        self.kinds = _ONE
        """(N,) int8: each row's member, for the episodes (which walk the rows as given)."""
        self._all_of_one = np.zeros(2, dtype=np.intp)
        self._modes = np.array([p.compose_mode for p in members], dtype=np.intp)
        self._target = np.zeros((0, 3))
        self._sources = np.zeros(0, dtype=np.intp)
        self.episodes: EpisodeDetector | None = None

    def share_episodes(self) -> None:
        """The members' episodes kept in one detector of their kinds (kind code: the
        member's index), which this resets and applies joins and leaves to."""
        self.episodes = EpisodeDetector.together([p.episodes for p in self.members])
        for k, plugin in enumerate(self.members):
            plugin.share_episodes(self.episodes, k)

    def reset(self) -> None:
        if self.episodes is not None:
            self.episodes.reset()

    def apply(self, change: Membership) -> None:
        if self.episodes is not None:
            self.episodes.apply(change)

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        """The goals of ``rows`` to ``out`` (N, 3); their targets (aims in the copies' frames)
        to this frame's target buffer, which every member reads (its ``_target``)."""
        if len(self._target) != len(out):
            self._target = np.empty((len(out), 3))
        target = self._target
        share = engagement(ctx.performer)
        # Each member's aims: 0 the participant's hand (in the copies' frames already, as the
        # high-five's goal), else 1 + which of the aims' arrays (world frame; at most two: the
        # gaze's and another).
        worlds: list[np.ndarray] = []
        sources: list[int] = []
        for plugin in self.members:
            plugin._engaged = share
            plugin._target = target
            if plugin.aim == "right_hand":
                sources.append(0)
                continue
            known = [k for k, w in enumerate(worlds) if w is plugin._world]
            if not known:
                worlds.append(plugin._world)
                known = [len(worlds) - 1]
            sources.append(1 + known[0])
        if sources != self._sources.tolist():
            self._sources = np.array(sources, dtype=np.intp)
        first, second = [*worlds, target, target][:2]
        hand = ctx.participant_right_hand_local if 0 in sources else target
        copies = ctx.copies
        _reach_goals(
            points3(copies.roots),
            np.ascontiguousarray(copies.cos, dtype=float),
            np.ascontiguousarray(copies.sin, dtype=float),
            points3(hand),
            points3(first),
            points3(second),
            self._sources,
            self.member,
            self._spans(rows, len(out)),
            ctx.performer.points[RIGHT_HAND],
            share,
            row_index(rows),
            target,
            out,
        )
        return out

    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        """The hand targets of ``rows`` from their tracked points (``tracked`` (N, 3)) and
        targets, to ``out`` (N, 3)."""
        params = np.array([p.compose_params(ctx.performer) for p in self.members])
        _reach_targets(
            np.ascontiguousarray(tracked),
            self._target,
            params,
            self._modes,
            self.member,
            self._spans(rows, len(out)),
            row_index(rows),
            out,
        )

    def _spans(self, rows: Rows, n: int) -> np.ndarray:
        if self.spans is not None:
            return self.spans
        self._all_of_one[1] = n if isinstance(rows, slice) else len(rows)
        return self._all_of_one

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        """The episodes of ``rows`` that ended this frame (after :meth:`share_episodes`)."""
        assert self.episodes is not None
        away = [p.engaged < p.touch_from for p in self.members]
        return self.episodes.update(ctx.t, rows, reached, self._target, ctx.ids, away, self.kinds)
