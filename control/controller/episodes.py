"""Touch episodes of a copy's hand on its participant (a grip, a series of taps, a pat), as
events with a start, an end and a count, vectorised over the rows that use one interaction.

Per row, each frame: the distance from the hand to its target surface (a point, or with
``disc_radius`` a horizontal disc of that radius centred on the target: the height above it
while over it, infinitely far beside it). A touch starts when the distance falls to ``on``
metres or less and ends when it rises above ``off`` (hysteresis, so a hand resting at the
threshold does not chatter); both instants are interpolated linearly between the two frames
around the crossing. Touches less than ``gap_s`` apart belong to one episode, which is reported
once ``gap_s`` has passed after its last touch ended (or when the row stops using the
interaction, leaves, or the run ends): start = first touch began, end = last touch
ended, count = touches, or with ``sweep_min`` the strokes: movements of the hand along the
copy's x from the target, while touching, of at least ``sweep_min`` metres in one direction (a
reversal after such a movement starts the next stroke). Speed = closing speed at the first
touch. One compiled pass over the rows per frame, the distances made in it.

Several kinds (the reaching plug-ins side by side, each row of one kind at a time) may share
one detector (:meth:`EpisodeDetector.together`): one state, one pass over all their rows, each
row by its kind's thresholds.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from fanfive.control.participants.table import Membership

from .contact import ContactEvents
from .rows import POINTS, READ_ONLY_POINTS, Rows, nth_row, points3, row_index, rows_served

_FIELDS: dict[str, tuple[type, float]] = {
    "distance": (float, np.nan),  # last frame's distance
    "touching": (bool, 0),
    "open": (bool, 0),  # an episode is under way
    "start": (float, np.nan),
    "released": (float, -np.inf),  # when the last touch ended
    "count": (np.int64, 0),
    "speed": (float, np.nan),
    "sweep_from": (float, np.nan),  # where the current stroke's extreme is
    "sweep_dir": (np.int8, 0),  # -1, 0 (none yet), +1
}


class EpisodeDetector:
    """Row-aligned touch episodes of one kind (see the module docstring), or of several
    (:meth:`together`; kind codes 0, 1, ... in their order).

    Args:
        kind: the events' kind.
        on, off: metres, 0 < on < off.
        gap_s: seconds between touches of one episode.
        sweep_min: metres; ``None`` counts touches, else strokes of this length.
        disc_radius: metres; ``None``: the target is a point, else a horizontal disc.
    """

    def __init__(
        self,
        kind: str,
        on: float,
        off: float,
        gap_s: float,
        sweep_min: float | None = None,
        disc_radius: float | None = None,
    ) -> None:
        self.kind, self.on, self.off, self.gap_s, self.sweep_min = kind, on, off, gap_s, sweep_min
        self.disc_radius = disc_radius
        self.kinds: tuple[str, ...] = (kind,)
        self._limits = np.array(
            [
                [
                    on,
                    off,
                    gap_s,
                    np.nan if sweep_min is None else sweep_min,
                    np.nan if disc_radius is None else disc_radius,
                ]
            ]
        )
        self.reset()

    @classmethod
    def together(cls, detectors: list[EpisodeDetector]) -> EpisodeDetector:
        """One detector for the kinds of ``detectors`` (each of one kind), kind code k being
        ``detectors[k]``'s: the episodes of all their rows in one state and one pass."""
        first = detectors[0]
        shared = cls(first.kind, first.on, first.off, first.gap_s, first.sweep_min)
        shared.kinds = tuple(k for d in detectors for k in d.kinds)
        shared._limits = np.concatenate([d._limits for d in detectors])
        shared.reset()
        return shared

    def reset(self) -> None:
        self.state: dict[str, np.ndarray] = {
            k: np.full(0, v, dtype=d) for k, (d, v) in _FIELDS.items()
        }
        self._t = np.nan
        # Room for the episodes ended in a frame (kept): rows, kind codes, (start, end, speed,
        # count).
        self._done = np.zeros(0, np.intp)
        self._done_kinds = np.zeros(0, np.int8)
        self._ended = np.zeros((0, 4))
        self._away = np.zeros(len(self.kinds), dtype=bool)

    def apply(self, change: Membership) -> None:
        k = change.n_joined
        for name, (dtype, value) in _FIELDS.items():
            kept = self.state[name][change.keep]
            self.state[name] = np.concatenate([kept, np.full(k, value, dtype=dtype)])

    def forget(self, rows: np.ndarray) -> None:
        """Rows start fresh (no touch, no episode)."""
        for name, (_, value) in _FIELDS.items():
            self.state[name][rows] = value

    def close(
        self, rows: np.ndarray, t: float, ids: tuple[str, ...], code: int = 0
    ) -> ContactEvents:
        """Close the open episodes of ``rows`` (of kind ``code``) now (a touch still on ends at
        ``t``)."""
        st = self.state
        rows = np.asarray(rows, dtype=np.intp)
        r = rows[st["open"][rows]]
        end = np.where(st["touching"][r], t, st["released"][r])
        events = self._events(r, end, ids, code)
        self.forget(rows)
        return events

    def _events(
        self, r: np.ndarray, end: np.ndarray, ids: tuple[str, ...], code: int
    ) -> ContactEvents:
        st = self.state
        if not r.size:
            return ContactEvents.none()
        return ContactEvents(
            st["start"][r].copy(),
            tuple(ids[i] for i in r.tolist()),
            (self.kinds[code],) * r.size,
            st["speed"][r].copy(),
            end,
            st["count"][r].copy(),
        )

    def update(
        self,
        t: float,
        rows: Rows,
        hands: np.ndarray,
        targets: np.ndarray,
        ids: tuple[str, ...],
        away: bool | list[bool] = False,
        kinds: np.ndarray | int = 0,
    ) -> ContactEvents:
        """Advance ``rows`` to ``t`` with their ``hands`` and ``targets`` (N, 3, every row;
        copy frames, metres). ``kinds``: the rows' kind code, or each row's ((N,) int8);
        ``away``: whether every hand of the kind (or of each kind, by code) counts as
        infinitely far (not touching). Returns the episodes that ended, by kind code, then
        row. One compiled pass over the rows (:func:`_advance`)."""
        st = self.state
        dt = t - self._t
        self._t = t
        k = len(hands) if isinstance(rows, slice) else len(rows)
        if len(self._done) < k:
            self._done, self._done_kinds = np.empty(k, np.intp), np.empty(k, np.int8)
            self._ended = np.empty((k, 4))
        if isinstance(kinds, np.ndarray):
            each, codes, code = True, kinds, 0
        else:
            each, codes, code = False, _ONE_KIND, kinds
        if isinstance(away, list):
            self._away[:] = away
        else:
            self._away[code] = away
        found = _advance(
            row_index(rows),
            codes,
            code,
            points3(hands),
            points3(targets),
            self._away,
            t,
            dt,
            self._limits,
            st["distance"],
            st["touching"],
            st["open"],
            st["start"],
            st["released"],
            st["count"],
            st["speed"],
            st["sweep_from"],
            st["sweep_dir"],
            self._done,
            self._done_kinds,
            self._ended,
        )
        if not found:
            return ContactEvents.none()
        ended, done, of = self._ended[:found], self._done[:found], self._done_kinds[:found]
        if each and found > 1:  # by kind (rows walked in row order interleave them)
            order = np.argsort(of, kind="stable")
            ended, done, of = ended[order], done[order], of[order]
        return ContactEvents(
            ended[:, 0].copy(),
            tuple(ids[i] for i in done.tolist()),
            tuple(self.kinds[c] for c in of.tolist()),
            ended[:, 2].copy(),
            ended[:, 1].copy(),
            ended[:, 3].copy(),
        )


_ONE_KIND = np.zeros(0, dtype=np.int8)
"""The kinds of rows all of one kind (:func:`_advance`)."""
_F = types.float64[::1]
_B = types.boolean[::1]


@njit(
    [
        types.intp(
            types.intp[::1],
            types.int8[::1],
            types.intp,
            hands,
            POINTS,
            _B,
            types.float64,
            types.float64,
            types.float64[:, ::1],
            _F,  # distance
            _B,  # touching
            _B,  # open
            _F,  # start
            _F,  # released
            types.int64[::1],  # count
            _F,  # speed
            _F,  # sweep_from
            types.int8[::1],  # sweep_dir
            types.intp[::1],
            types.int8[::1],
            POINTS,
        )
        for hands in (POINTS, READ_ONLY_POINTS)
    ],
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _advance(
    index: np.ndarray,
    kinds: np.ndarray,
    kind: int,
    hands: np.ndarray,
    targets: np.ndarray,
    away: np.ndarray,
    t: float,
    dt: float,
    limits: np.ndarray,
    last: np.ndarray,
    touching: np.ndarray,
    open_: np.ndarray,
    start: np.ndarray,
    released: np.ndarray,
    count: np.ndarray,
    speed: np.ndarray,
    sweep_from: np.ndarray,
    sweep_dir: np.ndarray,
    done: np.ndarray,
    done_kinds: np.ndarray,
    ended: np.ndarray,
) -> int:
    """One frame of the rows ``index`` (:func:`~.rows.row_index`), each of kind ``kinds[r]``
    (empty: all of ``kind``), in the order of the module docstring (``dt`` <= 0: only the
    distances kept); the episodes that ended are written to ``done`` (rows), ``done_kinds``
    and ``ended`` (start, end, speed, count) in the order walked; returns how many.
    ``limits`` (kinds, 5): on, off, gap_s, sweep_min (NaN: count touches), disc radius (NaN: a
    point); ``away`` (kinds,): the kind's hands count as infinitely far."""
    one = kinds.shape[0] == 0
    t0 = t - dt
    found = 0
    m, on, off, gap_s, sweep_min, radius = -1, 0.0, 0.0, 0.0, 0.0, 0.0
    per_touch, disc = True, False
    for j in range(rows_served(index, last.shape[0])):
        r = nth_row(index, j)
        k = kind if one else kinds[r]
        if k != m:  # the kind's thresholds (rows come kind after kind, or all of one)
            m = k
            on, off, gap_s = limits[m, 0], limits[m, 1], limits[m, 2]
            sweep_min, radius = limits[m, 3], limits[m, 4]
            per_touch = math.isnan(sweep_min)
            disc = not math.isnan(radius)
        dx, dy, dz = (
            hands[r, 0] - targets[r, 0],
            hands[r, 1] - targets[r, 1],
            hands[r, 2] - targets[r, 2],
        )
        if away[m]:
            d = math.inf
        elif disc:
            d = abs(dy) if math.sqrt(dx * dx + dz * dz) <= radius else math.inf
        else:
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
        p = last[r]
        last[r] = d
        if not dt > 0:
            continue
        was_touching = touching[r]
        seen = not (math.isnan(p) or math.isnan(d))
        if seen and not was_touching and d <= on:  # a touch starts
            if math.isinf(p):
                when = t
            elif p > on:
                when = t0 + dt * (p - on) / max(p - d, 1e-12)
            else:
                when = t0
            if not open_[r]:
                start[r] = when
                speed[r] = 0.0 if math.isinf(p) else (p - d) / dt
                count[r] = 0
            open_[r] = True
            touching[r] = True
            if per_touch:
                count[r] += 1
            else:
                sweep_from[r] = dx
                sweep_dir[r] = 0
        ends = seen and was_touching and d > off
        if not per_touch and was_touching and not ends:
            x, ext, sd = dx, sweep_from[r], float(sweep_dir[r])
            moved = x - ext
            first = sd == 0 and abs(moved) >= sweep_min
            further = sd != 0 and moved * sd > 0
            back = sd != 0 and -moved * sd >= sweep_min
            if first:
                sweep_dir[r] = 1 if moved > 0 else (-1 if moved < 0 else 0)
            elif back:
                sweep_dir[r] = -sweep_dir[r]
            if first or back:
                count[r] += 1
            if first or further or back:
                sweep_from[r] = x
        if ends:
            if math.isinf(d):
                released[r] = t0
            else:
                released[r] = t0 + dt * (off - p) / max(d - p, 1e-12)
            touching[r] = False
        if open_[r] and not touching[r] and t - released[r] >= gap_s:
            done[found], done_kinds[found] = r, m
            ended[found, 0], ended[found, 1] = start[r], released[r]
            ended[found, 2], ended[found, 3] = speed[r], count[r]
            found += 1
            # forget(): the row starts fresh
            last[r], touching[r], open_[r], start[r] = math.nan, False, False, math.nan
            released[r], count[r], speed[r] = -math.inf, 0, math.nan
            sweep_from[r], sweep_dir[r] = math.nan, 0
    return found
