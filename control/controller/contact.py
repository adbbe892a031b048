"""Contact between two effectors per participant (the copy's hand and the participant's hand),
as events with a time and a speed, vectorised over participants.

Between two frames the effectors' relative position is taken to move in a straight line. A
contact fires when on that line the distance falls to ``distance`` or less (so a hand that
passes through the other within one frame is not missed) while closing at ``closing_speed``
or more at that moment. Its time is where the distance crossed ``distance``; its speed is the
relative speed of the effectors over that frame, metres per second (for a head-on approach,
the closing speed). Exact for effectors moving at constant velocity over the frame. It is then
disarmed (debounced) until the effectors are ``rearm_distance`` apart again and
``refractory`` seconds have passed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership, row_blocks


@dataclass(frozen=True)
class ContactEvents:
    """Events of one kind or many.

    Attributes:
        t: (K,) seconds: the contact, or the start of an episode (a grip, a series of taps).
        participant: participant ids, one per event.
        kind: event kinds ("highfive", "handshake", "shoulder_tap", "head_pat"), one per event.
        speed: (K,) relative speed of the effectors at (first) contact, metres per second.
        end: (K,) seconds: when the episode ended (``t`` for a high-five; ``end - t`` is a
            handshake's grip duration); default ``t``.
        count: (K,) what the episode counted: taps of a shoulder tap, strokes of a head pat,
            1 for a high-five and a handshake; default 1.
    """

    t: np.ndarray
    participant: tuple[str, ...]
    kind: tuple[str, ...]
    speed: np.ndarray
    end: np.ndarray = None  # type: ignore[assignment]
    count: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).ravel()
        s = np.asarray(self.speed, dtype=float).ravel()
        end = t if self.end is None else np.asarray(self.end, dtype=float).ravel()
        count = np.ones(len(t), np.int64) if self.count is None else np.asarray(self.count)
        count = count.astype(np.int64).ravel()
        if not (
            len(t) == len(s) == len(self.participant) == len(self.kind) == len(end) == len(count)
        ):
            raise InputError("ContactEvents: t, participant, kind, speed, end, count differ")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "speed", s)
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "count", count)

    def __len__(self) -> int:
        return int(self.t.size)

    @classmethod
    def none(cls) -> ContactEvents:
        return cls(np.zeros(0), (), (), np.zeros(0))

    @classmethod
    def concat(cls, parts: list[ContactEvents]) -> ContactEvents:
        parts = [p for p in parts if len(p)]
        if len(parts) < 2:
            return parts[0] if parts else cls.none()
        return cls(
            np.concatenate([p.t for p in parts]),
            tuple(x for p in parts for x in p.participant),
            tuple(x for p in parts for x in p.kind),
            np.concatenate([p.speed for p in parts]),
            np.concatenate([p.end for p in parts]),
            np.concatenate([p.count for p in parts]),
        )


@dataclass(frozen=True)
class ContactThresholds:
    """Metres, metres per second, seconds. Defaults: palms whose centres come within 10 cm while
    closing at 0.3 m/s or more; re-armed 20 cm apart after 0.4 s."""

    distance: float = 0.10
    closing_speed: float = 0.3
    rearm_distance: float = 0.20
    refractory: float = 0.4

    def __post_init__(self) -> None:
        if not (0 < self.distance < self.rearm_distance):
            raise InputError("contact thresholds: need 0 < distance < rearm_distance")
        if self.closing_speed < 0 or self.refractory < 0:
            raise InputError("contact thresholds: closing_speed and refractory must be >= 0")


class ContactDetector:
    """Row-aligned contact detector for one kind of event."""

    def __init__(self, kind: str, thresholds: ContactThresholds | None = None) -> None:
        self.kind = kind
        self.thresholds = thresholds or ContactThresholds()
        self.reset()

    def reset(self) -> None:
        self.relative = np.zeros((0, 3))
        self.armed = np.zeros(0, dtype=bool)
        self.last_t = np.zeros(0)
        self._t = float("nan")

    def apply(self, change: Membership) -> None:
        """Drop left rows; joiners start armed with no previous position."""
        k = change.n_joined
        self.relative = np.concatenate([self.relative[change.keep], np.full((k, 3), np.nan)])
        self.armed = np.concatenate([self.armed[change.keep], np.ones(k, dtype=bool)])
        self.last_t = np.concatenate([self.last_t[change.keep], np.full(k, -np.inf)])

    def forget(self, rows: np.ndarray) -> None:
        """Rows start fresh: armed, no previous position."""
        self.relative[rows] = np.nan
        self.armed[rows] = True
        self.last_t[rows] = -np.inf

    def update(
        self,
        t: float,
        a: np.ndarray,
        b: np.ndarray,
        ids: tuple[str, ...],
        rows: np.ndarray | None = None,
    ) -> ContactEvents:
        """Events of this frame from effector positions ``a``, ``b`` (N, 3), metres (in one
        frame per row, the same frame over time; distances do not depend on which); with
        ``rows`` (k indices), ``a`` and ``b`` are (k, 3), those rows' only."""
        dt = t - self._t
        self._t = t
        if not dt > 0:
            self.relative[slice(None) if rows is None else rows] = a - b
            return ContactEvents.none()
        if rows is None:
            blocks: list[slice | np.ndarray] = list(row_blocks(len(a)))
            parts = [self._rows(r, t, dt, a[r], b[r]) for r in blocks]
        else:
            parts = [self._rows(rows, t, dt, a, b)]
        hits = [p for p in parts if p is not None]
        if not hits:
            return ContactEvents.none()
        rows = np.concatenate([h[0] for h in hits])
        return ContactEvents(
            np.concatenate([h[1] for h in hits]),
            tuple(ids[r] for r in rows),
            (self.kind,) * len(rows),
            np.concatenate([h[2] for h in hits]),
        )

    def _rows(
        self, rows: slice | np.ndarray, t: float, dt: float, a: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Update ``rows`` (a block or indices); their hits as (row indices, times, speeds),
        or None."""
        th = self.thresholds
        rel = a - b
        prev = self.relative[rows].copy()
        self.relative[rows] = rel
        step = rel - prev
        step2 = np.einsum("ij,ij->i", step, step)
        along = np.einsum("ij,ij->i", prev, step)
        prev2 = np.einsum("ij,ij->i", prev, prev)
        # Closest approach on the segment prev -> rel, and the squared distance at its end.
        f = np.clip(-along / np.where(step2 > 0, step2, 1.0), 0.0, 1.0)
        near = prev2 + f * (2 * along + f * step2) <= th.distance**2
        far = prev2 + 2 * along + step2 > th.rearm_distance**2
        armed, last_t = self.armed[rows], self.last_t[rows]
        armed |= far & (t - last_t >= th.refractory)
        self.armed[rows] = armed  # (a no-op for a block: armed is a view)
        k = np.flatnonzero(armed & near)
        if not k.size:
            return None
        # First crossing of the threshold: |prev + s step|^2 = distance^2 (s = 0 if inside).
        p2 = prev2[k]
        disc = np.maximum(along[k] ** 2 - step2[k] * (p2 - th.distance**2), 0.0)
        s = np.where(p2 <= th.distance**2, 0.0, (-along[k] - np.sqrt(disc)) / step2[k])
        at = prev[k] + s[:, None] * step[k]
        closing = -np.einsum("ij,ij->i", at, step[k]) / (
            np.maximum(np.sqrt(np.einsum("ij,ij->i", at, at)), 1e-12) * dt
        )
        fire = closing >= th.closing_speed
        if not np.any(fire):
            return None
        k, s = k[fire], s[fire]
        when = t - dt + s * dt
        hit = k + (rows.start or 0) if isinstance(rows, slice) else rows[k]
        self.armed[hit] = False
        self.last_t[hit] = when
        return hit, when, np.sqrt(step2[k]) / dt
