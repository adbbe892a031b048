"""Contact between two effectors per participant (the copy's hand and the participant's hand),
as events with a time and a speed, vectorised over participants.

Between two frames the effectors' relative position is taken to move in a straight line. A
contact fires when on that line the distance falls to ``distance`` or less (so a hand that
passes through the other within one frame is not missed) while closing at ``closing_speed``
or more at that moment. Its time is where the distance crossed ``distance``; its speed is the
relative speed of the effectors over that frame, metres per second (for a head-on approach,
the closing speed). Exact for effectors moving at constant velocity over the frame. It is then
disarmed (debounced) until the effectors are ``rearm_distance`` apart again and
``refractory`` seconds have passed. One compiled kernel per frame (:func:`_contacts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership

from .rows import EVERY_ROW, POINTS, Rows, nth_row, row_index, rows_served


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
        """No events (one shared instance: its arrays are empty)."""
        return _NONE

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


_NONE = ContactEvents(np.zeros(0), (), (), np.zeros(0))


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


FLAGGED_FROM = 4
"""Rows served as flags on a pass over every row from a ``1 / FLAGGED_FROM`` share of them on,
below as an index (a gather that does not vectorise). At 10,000 rows on a 2-core Xeon, 4,000
high-five rows of a mixed crowd (fanfive bench controller's): 75-79 us a frame as an index,
53-60 us as flags (every row served: 45-50 us)."""
_NO_FLAGS = np.zeros(0, dtype=bool)


class ContactDetector:
    """Row-aligned contact detector for one kind of event."""

    def __init__(self, kind: str, thresholds: ContactThresholds | None = None) -> None:
        self.kind = kind
        self.thresholds = th = thresholds or ContactThresholds()
        self._limits = np.array([th.distance, th.closing_speed, th.rearm_distance, th.refractory])
        self.reset()

    def reset(self) -> None:
        self.relative = np.zeros((0, 3))
        self._spare = np.zeros((0, 3))  # the next relative positions when every row is served
        self.armed = np.zeros(0, dtype=bool)
        self._candidates = np.zeros(0, dtype=bool)
        self._hit_rows = np.zeros(0, np.intp)
        self._hit_times, self._hit_speeds = np.zeros(0), np.zeros(0)
        self.last_t = np.zeros(0)
        self._t = float("nan")
        self._served, self._flags_of = _NO_FLAGS, _NO_FLAGS  # flags of the rows served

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
        rows: Rows = slice(None),
    ) -> ContactEvents:
        """Events of this frame from effector positions ``a``, ``b`` (N, 3), metres (in one
        frame per row, the same frame over time; distances do not depend on which), of the
        rows served (:data:`~.rows.Rows`: every row by default)."""
        dt = t - self._t
        self._t = t
        if not dt > 0:
            self.relative[rows] = a[rows] - b[rows]
            return ContactEvents.none()
        index, served = row_index(rows), _NO_FLAGS
        if len(index) * FLAGGED_FROM >= len(a):
            index, served = EVERY_ROW, self._flags(index, len(a))
        every = len(index) == 0  # the kernel passes every row
        candidate, hit, when, speed = self._hits(len(a) if every else len(index))
        if every and self._spare.shape != self.relative.shape:
            self._spare = np.empty_like(self.relative)
        k = _contacts(
            np.ascontiguousarray(a, dtype=float),
            np.ascontiguousarray(b, dtype=float),
            index,
            served,
            t,
            dt,
            self._limits,
            self.relative,
            self._spare,
            self.armed,
            self.last_t,
            candidate,
            hit,
            when,
            speed,
        )
        if every:  # the kernel kept this frame's relative positions in the spare buffer
            self.relative, self._spare = self._spare, self.relative
        if not k:
            return ContactEvents.none()
        return ContactEvents(
            when[:k].copy(),
            tuple(ids[r] for r in hit[:k].tolist()),
            (self.kind,) * k,
            speed[:k].copy(),
        )

    def _flags(self, index: np.ndarray, n: int) -> np.ndarray:
        """(n,) the flags of the rows ``index``, remade when ``index`` is another array (the
        callers keep an index array as long as the rows it names, and never change it)."""
        if index is not self._flags_of or len(self._served) != n:
            self._served = np.zeros(n, dtype=bool)
            self._served[index] = True
            self._flags_of = index
        return self._served

    def _hits(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Room for ``k`` served rows' flags and ``k`` hits (rows, times, speeds): kept from
        frame to frame, as a frame rarely has any hits."""
        if len(self._hit_rows) < k:
            self._candidates = np.empty(k, dtype=bool)
            self._hit_rows = np.empty(k, np.intp)
            self._hit_times, self._hit_speeds = np.empty(k), np.empty(k)
        return self._candidates, self._hit_rows, self._hit_times, self._hit_speeds


_ROWS = types.float64[::1]


@njit(inline="always", error_model="numpy")
def _near(
    px: float, py: float, pz: float, sx: float, sy: float, sz: float, distance2: float
) -> bool:
    """Whether the segment from ``p`` to ``p + s`` comes within sqrt(``distance2``) of 0:
    its closest point is p (moving away), its end, or between, where |p|^2 - along^2 / |s|^2
    (compared multiplied out, without a division: a loop with one does not vectorise as
    well). False with a NaN (no previous position)."""
    step2 = sx * sx + sy * sy + sz * sz
    along = px * sx + py * sy + pz * sz
    prev2 = px * px + py * py + pz * pz
    end2 = prev2 + 2 * along + step2
    between = prev2 * step2 - along * along <= distance2 * step2
    return (
        (prev2 <= distance2)
        if along >= 0
        else ((end2 <= distance2) if -along >= step2 else between)
    )


@njit(inline="always", error_model="numpy")
def _armed(
    r: int,
    j: int,
    serve: bool,
    a: np.ndarray,
    b: np.ndarray,
    t: float,
    limits: np.ndarray,
    relative: np.ndarray,
    armed: np.ndarray,
    last_t: np.ndarray,
    candidate: np.ndarray,
) -> tuple[float, float, float]:
    """Row ``r`` (the ``j``-th passed; ``a``, ``b``, ``relative`` flat, indexed 3 r + axis), if
    ``serve``: re-armed if far apart and past the refractory time; ``candidate[j]``: served,
    armed and near (its contact is then checked); returns its relative position now (not
    served: its previous one, its state as it was). Bitwise ``|`` and ``&`` and selects, not
    ``or``, ``and`` and branches: the loop vectorises."""
    px, py, pz = relative[3 * r], relative[3 * r + 1], relative[3 * r + 2]
    ex, ey, ez = a[3 * r] - b[3 * r], a[3 * r + 1] - b[3 * r + 1], a[3 * r + 2] - b[3 * r + 2]
    end2 = ex * ex + ey * ey + ez * ez
    arm = armed[r] | (serve & (end2 > limits[2] * limits[2]) & (t - last_t[r] >= limits[3]))
    armed[r] = arm
    near = _near(px, py, pz, ex - px, ey - py, ez - pz, limits[0] * limits[0])
    candidate[j] = serve & arm & near
    if serve:
        return ex, ey, ez
    return px, py, pz


@njit(
    types.intp(
        POINTS,
        POINTS,
        types.intp[::1],
        types.boolean[::1],
        types.float64,
        types.float64,
        _ROWS,
        POINTS,
        POINTS,
        types.boolean[::1],
        _ROWS,
        types.boolean[::1],
        types.intp[::1],
        _ROWS,
        _ROWS,
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _contacts(
    a: np.ndarray,
    b: np.ndarray,
    index: np.ndarray,
    served: np.ndarray,
    t: float,
    dt: float,
    limits: np.ndarray,
    relative: np.ndarray,
    fresh: np.ndarray,
    armed: np.ndarray,
    last_t: np.ndarray,
    candidate: np.ndarray,
    hit: np.ndarray,
    when: np.ndarray,
    speed: np.ndarray,
) -> int:
    """One frame of the rows ``index`` (:func:`~.rows.row_index`) of ``a``, ``b`` (N, 3), or with
    ``index`` empty, of the rows ``served`` (N,) flags (empty: every row): the state updated,
    hits written to ``hit`` (rows), ``when`` and ``speed``; returns how many. ``limits``:
    distance, closing speed, rearm distance, refractory; ``candidate``: room for a flag per
    row passed. Every row passed re-armed and flagged when near (branch-free, so it
    vectorises), then the flagged few checked for a contact; each served row's relative
    position now is kept: with every row passed (``index`` empty), written to ``fresh`` in the
    first loop, an unserved row's as it was (``relative`` is then last frame's, which the
    caller swaps for it), else to ``relative`` in a last loop. Flags cost a pass over every
    row but one that vectorises: for a large share of the rows, less than an index's gather."""
    distance2, closing_speed = limits[0] ** 2, limits[1]
    n = rows_served(index, a.shape[0])
    af, bf, rf, ff = a.ravel(), b.ravel(), relative.ravel(), fresh.ravel()
    if index.shape[0] == 0 and served.shape[0] == 0:  # every row: r = j, a loop that vectorises
        for j in range(n):
            ff[3 * j], ff[3 * j + 1], ff[3 * j + 2] = _armed(
                j, j, True, af, bf, t, limits, rf, armed, last_t, candidate
            )
    elif index.shape[0] == 0:  # the flagged rows, in a pass over every row
        for j in range(n):
            ff[3 * j], ff[3 * j + 1], ff[3 * j + 2] = _armed(
                j, j, served[j], af, bf, t, limits, rf, armed, last_t, candidate
            )
    else:
        for j in range(n):
            _armed(index[j], j, True, af, bf, t, limits, rf, armed, last_t, candidate)
    k = 0
    for j in range(n):
        if not candidate[j]:
            continue
        r = nth_row(index, j)
        px, py, pz = relative[r, 0], relative[r, 1], relative[r, 2]
        sx, sy, sz = a[r, 0] - b[r, 0] - px, a[r, 1] - b[r, 1] - py, a[r, 2] - b[r, 2] - pz
        step2 = sx * sx + sy * sy + sz * sz
        along = px * sx + py * sy + pz * sz
        prev2 = px * px + py * py + pz * pz
        # First crossing of the threshold: |prev + s step|^2 = distance^2 (s = 0 if inside).
        disc = max(along**2 - step2 * (prev2 - distance2), 0.0)
        s = 0.0 if prev2 <= distance2 else (-along - math.sqrt(disc)) / step2
        ax, ay, az = px + s * sx, py + s * sy, pz + s * sz
        closing = -(ax * sx + ay * sy + az * sz) / (
            max(math.sqrt(ax * ax + ay * ay + az * az), 1e-12) * dt
        )
        if closing >= closing_speed:
            at = t - dt + s * dt
            armed[r] = False
            last_t[r] = at
            hit[k], when[k], speed[k] = r, at, math.sqrt(step2) / dt
            k += 1
    if index.shape[0] > 0:
        for j in range(n):
            r = index[j]
            for axis in range(3):
                relative[r, axis] = a[r, axis] - b[r, axis]
    return k
