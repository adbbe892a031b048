"""Touch episodes of a copy's hand on its participant (a grip, a series of taps, a pat), as
events with a start, an end and a count, vectorised over the rows that use one interaction.

Per row, each frame: the distance from the hand to its target surface. A touch starts when the
distance falls to ``on`` metres or less and ends when it rises above ``off`` (hysteresis, so a
hand resting at the threshold does not chatter); both instants are interpolated linearly between
the two frames around the crossing. Touches less than ``gap_s`` apart belong to one episode,
which is reported once ``gap_s`` has passed after its last touch ended (or when the row stops
using the interaction, leaves, or the run ends): start = first touch began, end = last touch
ended, count = touches, or with ``sweep_min`` the strokes: movements of the hand along a
given coordinate, while touching, of at least ``sweep_min`` metres in one direction (a reversal
after such a movement starts the next stroke). Speed = closing speed at the first touch.
"""

from __future__ import annotations

import numpy as np

from fanfive.control.participants.table import Membership

from .contact import ContactEvents
from .interaction import Rows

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
    """Row-aligned touch episodes of one kind (see the module docstring).

    Args:
        kind: the events' kind.
        on, off: metres, 0 < on < off.
        gap_s: seconds between touches of one episode.
        sweep_min: metres; ``None`` counts touches, else strokes of this length.
    """

    def __init__(
        self, kind: str, on: float, off: float, gap_s: float, sweep_min: float | None = None
    ) -> None:
        self.kind, self.on, self.off, self.gap_s, self.sweep_min = kind, on, off, gap_s, sweep_min
        self._t = np.nan
        self.reset()

    def reset(self) -> None:
        self.state: dict[str, np.ndarray] = {
            k: np.full(0, v, dtype=d) for k, (d, v) in _FIELDS.items()
        }
        self._t = np.nan

    def apply(self, change: Membership) -> None:
        k = change.n_joined
        for name, (dtype, value) in _FIELDS.items():
            kept = self.state[name][change.keep]
            self.state[name] = np.concatenate([kept, np.full(k, value, dtype=dtype)])

    def forget(self, rows: np.ndarray) -> None:
        """Rows start fresh (no touch, no episode)."""
        for name, (_, value) in _FIELDS.items():
            self.state[name][rows] = value

    def close(self, rows: np.ndarray, t: float, ids: tuple[str, ...]) -> ContactEvents:
        """Close the open episodes of ``rows`` now (a touch still on ends at ``t``)."""
        st = self.state
        rows = np.asarray(rows, dtype=np.intp)
        r = rows[st["open"][rows]]
        end = np.where(st["touching"][r], t, st["released"][r])
        events = self._events(r, end, ids)
        self.forget(rows)
        return events

    def _events(self, r: np.ndarray, end: np.ndarray, ids: tuple[str, ...]) -> ContactEvents:
        st = self.state
        if not r.size:
            return ContactEvents.none()
        return ContactEvents(
            st["start"][r].copy(),
            tuple(ids[i] for i in r.tolist()),
            (self.kind,) * r.size,
            st["speed"][r].copy(),
            end,
            st["count"][r].copy(),
        )

    def update(
        self,
        t: float,
        rows: Rows,
        distance: np.ndarray,
        ids: tuple[str, ...],
        sweep: np.ndarray | None = None,
    ) -> ContactEvents:
        """Advance ``rows`` to ``t`` with their hands' ``distance`` (k,) metres to the target
        surface and, for strokes, the hand's coordinate along the stroke ``sweep`` (k,);
        returns the episodes that ended."""
        st = self.state
        dt = t - self._t
        self._t = t
        idx = np.arange(len(st["open"]))[rows]
        prev = st["distance"][idx]
        st["distance"][idx] = distance
        if not dt > 0:
            return ContactEvents.none()
        touching = st["touching"][idx]
        seen = ~(np.isnan(prev) | np.isnan(distance))  # inf: far (not eligible to touch)
        starts = seen & ~touching & (distance <= self.on)
        ends = seen & touching & (distance > self.off)
        t0 = t - dt
        if starts.any():
            k = np.flatnonzero(starts)
            r = idx[k]
            p, d = prev[k], distance[k]
            with np.errstate(invalid="ignore"):
                crossed = t0 + dt * (p - self.on) / np.maximum(p - d, 1e-12)
            when = np.where(np.isinf(p), t, np.where(p > self.on, crossed, t0))
            fresh = ~st["open"][r]
            st["start"][r[fresh]] = when[fresh]
            st["speed"][r[fresh]] = np.where(np.isinf(p[fresh]), 0.0, (p[fresh] - d[fresh]) / dt)
            st["count"][r[fresh]] = 0
            st["open"][r] = True
            st["touching"][r] = True
            if self.sweep_min is None:
                st["count"][r] += 1
            else:
                st["sweep_from"][r] = sweep[k]  # type: ignore[index]
                st["sweep_dir"][r] = 0
        if self.sweep_min is not None and sweep is not None:
            self._strokes(idx[touching & ~ends], sweep[touching & ~ends])
        if ends.any():
            k = np.flatnonzero(ends)
            r = idx[k]
            p, d = prev[k], distance[k]
            with np.errstate(invalid="ignore"):
                crossed = t0 + dt * (self.off - p) / np.maximum(d - p, 1e-12)
            st["released"][r] = np.where(np.isinf(d), t0, crossed)
            st["touching"][r] = False
        done = idx[st["open"][idx] & ~st["touching"][idx] & (t - st["released"][idx] >= self.gap_s)]
        if not done.size:
            return ContactEvents.none()
        events = self._events(done, st["released"][done].copy(), ids)
        self.forget(done)
        return events

    def _strokes(self, r: np.ndarray, x: np.ndarray) -> None:
        """Count strokes of rows ``r`` now at ``x`` along the stroke."""
        st, m = self.state, float(self.sweep_min)  # type: ignore[arg-type]
        ext, d = st["sweep_from"][r], st["sweep_dir"][r].astype(float)
        moved = x - ext
        first = (d == 0) & (np.abs(moved) >= m)
        further = (d != 0) & (moved * d > 0)
        back = (d != 0) & (-moved * d >= m)
        new_dir = np.where(first, np.sign(moved), np.where(back, -d, d))
        st["count"][r] += (first | back).astype(np.int64)
        st["sweep_from"][r] = np.where(first | further | back, x, ext)
        st["sweep_dir"][r] = new_dir.astype(np.int8)
