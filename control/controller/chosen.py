"""Every copy's right hand doing the interaction its participant chose, side by side.

:class:`ChosenInteractions` is the right arm's :class:`~.interaction.Interaction`: it holds one
:class:`~.interaction.HandInteraction` plug-in per kind (default: :class:`~.high_five.HighFive`,
:class:`~.handshake.Handshake`, :class:`~.shoulder_tap.ShoulderTap`,
:class:`~.head_pat.HeadPat`) and one minimum-jerk tracker for every row, speed-limited
(:data:`~.minimum_jerk.HUMAN_PEAK_SPEED_M_S` by default), the sum of tracked and performer-
driven motion guarded by :class:`~.speed_limit.SpeedGuard`. Each frame the rows are grouped by
their kind (index arrays, remade only when the choices or the rows change; every row at once
when all share one), the points the plug-ins aim at are made (:func:`~.participant_body.aim_rows`,
straight into the copies' gaze where they look at them), each plug-in computes its rows' goals,
the tracker advances all rows in one call, each plug-in composes its rows' hand targets and
events. A participant who changes their choice has their open episode closed and starts
fresh in the new one; their hand moves on from where it is, at human speed. No Python loop per
participant.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import RIGHT_HAND
from fanfive.control.participants.table import INTERACTION_KINDS, Membership

from .contact import ContactEvents
from .handshake import Handshake
from .head_pat import HeadPat
from .high_five import HighFive
from .interaction import FrameContext, HandInteraction, Interaction, ParticipantRows
from .minimum_jerk import HUMAN_PEAK_SPEED_M_S, MinimumJerkTracker
from .participant_body import aim_code, aim_rows
from .performer_motion import PerformerSmoother
from .reaching import ReachingInteraction, SideBySide
from .rows import Rows
from .shoulder_tap import ShoulderTap
from .speed_limit import SpeedGuard

_EVERY_ROW = slice(None)
_NO_MEMBERS = np.zeros(0, dtype=np.int8)
TRACKED_SHARE = 0.8
"""The tracker plans under this share of the speed limit, leaving the rest to what the
performer drives on top (a lift, a stroke, the high-five's push), so that the guard, which
holds the sum to the limit and depends on frame times when it acts, rarely has to."""


MEMBER_ORDER_UP_TO = 50_000
"""Up to this many rows the reaching plug-ins' rows side by side are walked one plug-in after
another (each compiled pass's branches then go one way for long runs); above, in row order (the
arrays no longer fit in a cache, and walking the rows in order touches each cache line once).
Measured on a 2-core EPYC (1 MiB L2, 8 MiB L3; a pass reads about 120 bytes a row): at 10,000
rows plug-in order is about 0.05 ms faster a frame, at 100,000 row order about 0.5 ms."""


class _Stage(Protocol):
    """What serves rows in the goal and compose steps: a plug-in, or several side by side."""

    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray: ...

    def compose(
        self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray
    ) -> None: ...

    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents: ...


def default_plugins() -> list[HandInteraction]:
    """One plug-in of each kind, with default settings."""
    return [HighFive(), Handshake(), ShoulderTap(), HeadPat()]


class ChosenInteractions(Interaction):
    """Drives ``right_arm``: each row with the interaction its participant chose.

    Args:
        plugins: the interactions offered (default :func:`default_plugins`); kinds must be
            distinct names from :data:`~fanfive.control.participants.table.INTERACTION_KINDS`.
        default: the kind of a participant who chose none, or one not offered.
        max_speed: the hand tracker's speed limit, m/s (``None``: none).
        tracker_options: the rest of the tracker's settings
            (:class:`~fanfive.control.controller.minimum_jerk.MinimumJerkTracker`).
    """

    kind = "chosen"
    limb = "right_arm"

    def __init__(
        self,
        plugins: Sequence[HandInteraction] | None = None,
        default: str = "high_five",
        max_speed: float | None = HUMAN_PEAK_SPEED_M_S,
        **tracker_options: object,
    ) -> None:
        self.plugins = list(plugins) if plugins is not None else default_plugins()
        kinds = [p.kind for p in self.plugins]
        for k in kinds:
            if k not in INTERACTION_KINDS:
                raise InputError(
                    f"interaction {k!r}: expected one of {', '.join(INTERACTION_KINDS)}"
                )
        if len(set(kinds)) != len(kinds):
            raise InputError(f"two plug-ins of one interaction kind: {', '.join(kinds)}")
        if default not in kinds:
            raise InputError(f"default interaction {default!r}: offered {', '.join(kinds)}")
        self.default = default
        # Wire index (and -1, last) -> plug-in index.
        to_plugin = [
            kinds.index(k) if k in kinds else kinds.index(default) for k in INTERACTION_KINDS
        ]
        self._to_plugin = np.array([*to_plugin, kinds.index(default)], dtype=np.int8)
        self._wire = np.array([INTERACTION_KINDS.index(k) for k in kinds], dtype=np.int8)
        # The reaching plug-ins' goals, hand targets and episodes are made side by side, a
        # pass each for all their rows; member code of each plug-in (-1: not reaching).
        reaching = [p for p in self.plugins if isinstance(p, ReachingInteraction)]
        self._side_by_side = SideBySide(reaching)
        if reaching:
            self._side_by_side.share_episodes()
        member = [reaching.index(p) if p in reaching else -1 for p in self.plugins]
        aims = [-1 if p.aim is None else aim_code(p.aim) for p in self.plugins]
        self._aim_codes = np.array(aims, dtype=np.int8)
        self._member = np.array(member, dtype=np.int8)
        planned = None if max_speed is None else TRACKED_SHARE * max_speed
        self._tracker_options = {"max_speed": planned, **tracker_options}
        self.guard = SpeedGuard(max_speed) if max_speed is not None else None
        self.performer = PerformerSmoother()
        self.reset()

    def reset(self) -> None:
        self.tracker = MinimumJerkTracker(**self._tracker_options)  # type: ignore[arg-type]
        self.performer.reset()
        if self.guard is not None:
            self.guard.reset()
        for p in self.plugins:
            p.reset()
        self._side_by_side.reset()
        self._kinds = np.zeros(0, dtype=np.int8)  # plug-in index of each row, last frame
        self._now = np.zeros(0, dtype=np.int8)  # and this frame
        self._groups: list[tuple[HandInteraction, Rows]] = []
        self._stages: list[tuple[_Stage, Rows]] = []  # the groups, reaching ones side by side
        self._row_wire: np.ndarray | None = None
        self._uniform = False
        self._codes: bytes | None = None  # the choices the groups were made from
        self._regrouped = False  # rows' kinds may differ from last frame's (see _switch)
        self._ids: tuple[str, ...] = ()
        self._pending: list[ContactEvents] = []
        # This frame's aims, world (kept buffers): of the kinds the copy looks at, in the gaze
        # (the participant's head in the other rows); of the others, apart.
        self._gaze = np.zeros((0, 3))
        self._aimed = np.zeros((0, 3))
        self._gazing = False  # whether a row's copy looks at its aim
        self._aim_passes: list[tuple[str, Rows]] = []  # buffer and rows of each aims' pass
        self._aim_of_row = np.zeros(0, dtype=np.int8)
        self._aimed_for: ParticipantRows | None = None  # whose rows the aims are of

    def row_interactions(self) -> np.ndarray:
        if self._row_wire is None or len(self._row_wire) != len(self._now):
            self._row_wire = self._wire[self._now]
        return self._row_wire

    def _group(self, now: np.ndarray, uniform: bool) -> list[tuple[HandInteraction, Rows]]:
        if uniform:
            return [(self.plugins[int(now[0])], _EVERY_ROW)] if len(now) else []
        groups: list[tuple[HandInteraction, Rows]] = []
        for k, plugin in enumerate(self.plugins):
            rows = np.flatnonzero(now == k)
            if rows.size == len(now):
                return [(plugin, _EVERY_ROW)]
            if rows.size:
                groups.append((plugin, rows))
        return groups

    def _side_by_side_stages(self, now: np.ndarray) -> list[tuple[_Stage, Rows]]:
        """The groups, with those of two or more reaching plug-ins served side by side."""
        reaching = [(p, rows) for p, rows in self._groups if isinstance(p, ReachingInteraction)]
        if len(reaching) < 2:
            return list(self._groups)
        member = self._member[now]
        side = self._side_by_side
        side.kinds = member
        if len(now) <= MEMBER_ORDER_UP_TO:
            # Index arrays of two or more groups, member after member (even if every row).
            together: Rows = np.concatenate([r for _, r in reaching])
            counts = np.bincount(member[member >= 0], minlength=len(side.members))
            spans = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
            side.member, side.spans = _NO_MEMBERS, spans
        else:
            rows = np.flatnonzero(member >= 0)
            side.member, side.spans = member, None
            together = _EVERY_ROW if rows.size == len(now) else rows
        others = [(p, r) for p, r in self._groups if not isinstance(p, ReachingInteraction)]
        return [*others, (self._side_by_side, together)]

    def look_at(self, participants: ParticipantRows) -> np.ndarray | None:
        self._aim(participants)
        return self._gaze if self._gazing else None

    def _aim(self, participants: ParticipantRows) -> None:
        """This frame's groups (regrouped if the choices changed), the points the plug-ins aim
        at and the gaze, once a frame (the gaze is asked for first, the goals need them)."""
        if self._aimed_for is participants:
            return
        self._aimed_for = participants
        n = len(participants.head)
        codes = participants.interaction
        choices = None
        if codes is None:
            # Everyone the default: nothing to regroup unless the rows changed or they chose.
            same = len(self._now) == n and self._uniform
        else:
            # The same choices as last frame: the same groups (bytes compare in one memcmp;
            # np.array_equal was a tenth of a mixed crowd's extra cost).
            choices = codes.tobytes()
            same = choices == self._codes
        if not same:
            self._codes = choices
            if codes is None:
                now = np.full(n, self._to_plugin[-1], dtype=np.int8)
            else:
                now = self._to_plugin[codes]  # -1 indexes the last entry: the default
            self._now, self._row_wire, self._uniform = now, None, codes is None
            self._groups = self._group(now, codes is None)
            self._stages = self._side_by_side_stages(now)
            self._aim_passes = self._aim_passes_of(now)
            self._aim_of_row = self._aim_codes[now]
            self._gazing = any(p.looks_at_aim for p, _ in self._groups)
            self._regrouped = True
        if self._gazing:
            if len(self._gaze) != n:
                self._gaze = np.empty((n, 3))
            np.copyto(self._gaze, participants.head)
        for into, rows in self._aim_passes:
            if into == "aimed" and len(self._aimed) != n:
                self._aimed = np.empty((n, 3))
            aim_rows(participants, rows, self._aim_of_row, self._buffer(into))
        for plugin, _ in self._groups:
            if plugin.aim is not None:
                into = self._aims_into(plugin)
                plugin.aimed(participants.right_hand if into == "" else self._buffer(into))

    @staticmethod
    def _aims_into(plugin: HandInteraction) -> str:
        """Where the aims of ``plugin`` are made: the gaze where the copy looks at them, else
        apart ("aimed"); "" for the participant's hand not looked at (as sent)."""
        if plugin.looks_at_aim:
            return "gaze"
        return "" if plugin.aim == "right_hand" else "aimed"

    def _buffer(self, into: str) -> np.ndarray:
        return self._gaze if into == "gaze" else self._aimed

    def _aim_passes_of(self, now: np.ndarray) -> list[tuple[str, Rows]]:
        """One pass per buffer over the rows of every plug-in aiming into it."""
        passes: list[tuple[str, Rows]] = []
        for into in ("gaze", "aimed"):
            kinds = [k for k, p in enumerate(self.plugins) if p.aim and self._aims_into(p) == into]
            rows = np.flatnonzero(np.isin(now, kinds))
            if rows.size:
                passes.append((into, _EVERY_ROW if rows.size == len(now) else rows))
        return passes

    def apply(self, change: Membership, ctx: FrameContext) -> None:
        gone = np.flatnonzero(~change.keep)
        if gone.size:
            for k, plugin in enumerate(self.plugins):
                rows = gone[self._kinds[gone] == k]
                if rows.size:
                    self._pending.append(plugin.leave(rows, ctx.t, self._ids))
        self.tracker.remove(~change.keep)
        k = change.n_joined
        if k:
            # A joining copy's hand starts where the performer's is, at rest.
            self.tracker.add(np.broadcast_to(ctx.performer.points[RIGHT_HAND], (k, 3)))
        for plugin in self.plugins:
            plugin.apply(change)
        self._side_by_side.apply(change)
        if self.guard is not None:
            self.guard.apply(change)
        self._kinds = np.concatenate([self._kinds[change.keep], self._now[len(self._now) - k :]])
        self._regrouped = True

    def _switch(self, ctx: FrameContext) -> None:
        """Rows whose participant changed their choice leave the old plug-in, enter the new.
        (Only after a regrouping or a change of rows: otherwise every row's kind is as last
        frame's.) All leave before any enters: plug-ins side by side keep their episodes in
        one detector."""
        if not self._regrouped:
            return
        self._regrouped = False
        moved = np.flatnonzero(self._kinds != self._now)
        if moved.size:
            for k, plugin in enumerate(self.plugins):
                out = moved[self._kinds[moved] == k]
                if out.size:
                    self._pending.append(plugin.leave(out, ctx.t, ctx.ids))
            for k, plugin in enumerate(self.plugins):
                into = moved[self._now[moved] == k]
                if into.size:
                    plugin.enter(into)
            self._kinds = self._now.copy()

    def targets(self, ctx: FrameContext) -> np.ndarray:
        hands = self._targets(ctx)
        if self.guard is None:
            return hands
        return self.guard.limit(ctx.t, hands, ctx.copies.yaw, ctx.performer.right_hand_world)

    def _targets(self, ctx: FrameContext) -> np.ndarray:
        assert ctx.participants is not None
        self._aim(ctx.participants)
        self._switch(ctx)
        self._ids = ctx.ids
        signals = self.performer.update(ctx.performer)
        for plugin in self.plugins:
            plugin.observe(ctx, signals)
        n = len(ctx.ids)
        goal = np.empty((n, 3))
        for stage, rows in self._stages:
            goal = stage.goal(ctx, rows, goal)  # its own array only if it serves every row
        tracked = self.tracker.update(ctx.t, goal)
        out = np.empty((n, 3))
        for stage, rows in self._stages:
            stage.compose(ctx, rows, tracked, out)
        return out

    def events(self, ctx: FrameContext, reached: np.ndarray) -> ContactEvents:
        parts, self._pending = self._pending, []
        for stage, rows in self._stages:
            parts.append(stage.events(ctx, rows, reached))
        return ContactEvents.concat(parts)

    def finish(self, t: float, ids: tuple[str, ...]) -> ContactEvents:
        parts, self._pending = self._pending, []
        for k, plugin in enumerate(self.plugins):
            rows = np.flatnonzero(self._kinds == k)
            if rows.size:
                parts.append(plugin.leave(rows, t, ids))
        return ContactEvents.concat(parts)
