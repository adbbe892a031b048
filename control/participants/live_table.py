"""The live participant table: every participant's latest head, right hand, shoulders, head
orientation and interaction choice, bounded and thread-safe. The participant transports (the
OSC listener, the browser page) fill it with :class:`~.inputs.InputBatch` es; the per-frame loop
reads :meth:`LiveParticipants.snapshot`.

Rules, for each update in arrival order (one numba-compiled kernel applies a whole batch, so
the interpreter does no work per update; about 10 us for a batch of a hundred):

1. Participants silent for more than ``timeout_s`` (2 s: no update of theirs accepted) leave.
2. A leave removes its participant now.
3. An id not present joins, in the lowest free slot, if there is one (at most
   ``max_participants``, 64); else the update is refused (``table_full``).
4. At most ``max_rate_hz`` (240) updates a second per participant, with bursts of a quarter
   second (a token bucket, full on joining); over that the update is refused (``rate_limited``).
5. The update replaces that participant's latest of its kind (a head without a quaternion
   forgets the head's orientation).

Compilation: importing this module compiles the kernel (about 1 s, once after installing) or
loads it from numba's on-disk cache (``cache=True``); it has one explicit signature, so that
never happens on a live update.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError

from .inputs import HEAD, INTERACTION, LEAVE, InputBatch
from .table import ParticipantsSample

DEFAULT_MAX_PARTICIPANTS = 64
DEFAULT_MAX_RATE_HZ = 240.0
DEFAULT_TIMEOUT_S = 2.0
BURST_S = 0.25
ACCEPTED, JOINED, RATE_LIMITED, TABLE_FULL, LEFT, UNKNOWN_LEAVE = range(6)
OUTCOMES = ("accepted", "joined", "rate_limited", "table_full", "left", "unknown_leave")
"""What became of an update, by outcome code (:meth:`LiveParticipants.apply`)."""
_POINTS = 4  # head, right hand, left and right shoulder
_SHOULDERS = (2, 3)
_FREE, _OTHER = -2, -1
"""A slot's name index in the kernel: free, or held by an id not in the batch."""

_I32 = types.Array(types.int32, 1, "C", readonly=True)
_I8 = types.Array(types.int8, 1, "C", readonly=True)
_F64 = types.Array(types.float64, 1, "C", readonly=True)
_F64_2 = types.Array(types.float64, 2, "C", readonly=True)


@njit(
    types.void(
        types.int64,
        types.Array(types.float64, 3, "C"),
        types.Array(types.float64, 2, "C"),
        types.Array(types.int8, 1, "C"),
        types.Array(types.float64, 1, "C"),
    ),
    cache=True,
)
def _free(s, points, rotation, interaction, last):
    """Slot ``s`` holds nobody."""
    points[s] = np.nan
    rotation[s] = np.nan
    interaction[s] = -1
    last[s] = np.inf


@njit(
    types.UniTuple(types.int64, 2)(
        _I32,
        _I8,
        _F64,
        _F64_2,
        types.Array(types.int64, 1, "C"),
        types.Array(types.int64, 1, "C"),
        types.Array(types.float64, 3, "C"),
        types.Array(types.float64, 2, "C"),
        types.Array(types.int8, 1, "C"),
        types.Array(types.float64, 1, "C"),
        types.Array(types.float64, 1, "C"),
        types.Array(types.float64, 1, "C"),
        types.Array(types.int64, 1, "C"),
        types.int64,
        types.float64,
        types.float64,
        types.float64,
        types.Array(types.int8, 1, "C"),
    ),
    cache=True,
)
def _apply(
    who, kind, t, values, slot_of, name_at, points, rotation, interaction, last, tokens,
    refill_t, join_seq, seq, timeout_s, burst, rate_hz, outcome,
):  # fmt: skip
    """The module docstring's rules over one batch. ``slot_of`` (names): each name's slot or
    -1; ``name_at`` (slots): each slot's name index, :data:`_FREE` or :data:`_OTHER`; both
    kept up to date. Returns (the join counter after the batch, participants timed out)."""
    m = len(name_at)
    expired = 0
    for i in range(len(who)):
        now, j = t[i], who[i]
        if kind[i] == LEAVE:
            s = slot_of[j]
            if s < 0:
                outcome[i] = UNKNOWN_LEAVE
            else:
                _free(s, points, rotation, interaction, last)
                name_at[s], slot_of[j] = _FREE, -1
                outcome[i] = LEFT
            continue
        for s in range(m):
            if now - last[s] > timeout_s:
                if name_at[s] >= 0:
                    slot_of[name_at[s]] = -1
                if name_at[s] != _FREE:
                    expired += 1
                _free(s, points, rotation, interaction, last)
                name_at[s] = _FREE
        s = slot_of[j]
        joined = s < 0
        if joined:
            for free in range(m):
                if name_at[free] == _FREE:
                    s = free
                    break
            if s < 0:
                outcome[i] = TABLE_FULL
                continue
            name_at[s], slot_of[j] = j, s
            points[s] = np.nan
            rotation[s] = np.nan
            interaction[s] = -1
            tokens[s], refill_t[s] = burst, now
            seq += 1
            join_seq[s] = seq
        available = min(burst, tokens[s] + (now - refill_t[s]) * rate_hz)
        refill_t[s] = now
        if available < 1.0:
            tokens[s] = available
            outcome[i] = RATE_LIMITED
            continue
        tokens[s] = available - 1.0
        if kind[i] == INTERACTION:
            interaction[s] = np.int8(values[i, 0])
        else:
            points[s, kind[i]] = values[i, :3]
            if kind[i] == HEAD:
                rotation[s] = values[i, 3:]
        last[s] = now
        outcome[i] = JOINED if joined else ACCEPTED
    return seq, expired


class LiveParticipants:
    """Participants' latest head, right hand and the rest (see the module docstring).

    State is one array per quantity over ``max_participants`` slots. Times are seconds on
    ``time.monotonic`` (the updates' arrival times, ``now`` of :meth:`snapshot`).
    :attr:`timed_out` counts participants removed for silence.
    """

    def __init__(
        self,
        max_participants: int = DEFAULT_MAX_PARTICIPANTS,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
    ) -> None:
        if max_participants < 1 or not timeout_s > 0 or not max_rate_hz > 0:
            raise InputError("participants: max, timeout and rate must be positive")
        self.max_participants = max_participants
        self.timeout_s = timeout_s
        self.max_rate_hz = max_rate_hz
        self.burst = max(1.0, max_rate_hz * BURST_S)
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        """Forget every participant."""
        m = self.max_participants
        with self._lock:
            self._ids: list[str | None] = [None] * m
            self._slot: dict[str, int] = {}
            self._points = np.full((m, _POINTS, 3), np.nan)
            self._head_rotation = np.full((m, 4), np.nan)
            self._interaction = np.full(m, -1, dtype=np.int8)
            self._last = np.full(m, np.inf)
            self._tokens = np.zeros(m)
            self._refill_t = np.zeros(m)
            self._join_seq = np.zeros(m, dtype=np.int64)
            self._seq = 0
            self._last_ids: tuple[str, ...] = ()
            self.timed_out = 0

    def apply(self, batch: InputBatch) -> np.ndarray:
        """Apply ``batch`` (the module docstring's rules, in order); each update's outcome code
        (:data:`OUTCOMES`), (n,) int8."""
        outcome = np.empty(len(batch), np.int8)
        with self._lock:
            slot_of = np.array([self._slot.get(pid, -1) for pid in batch.names], np.int64)
            name_at = np.array([_OTHER if pid else _FREE for pid in self._ids], np.int64)
            held = np.flatnonzero(slot_of >= 0)
            name_at[slot_of[held]] = held
            self._seq, expired = _apply(
                batch.who, batch.kind, batch.t, batch.values, slot_of, name_at, self._points,
                self._head_rotation, self._interaction, self._last, self._tokens,
                self._refill_t, self._join_seq, self._seq, self.timeout_s, self.burst,
                self.max_rate_hz, outcome,
            )  # fmt: skip
            if expired or np.any((outcome == JOINED) | (outcome == LEFT)):
                self._ids = [
                    None if a == _FREE else pid if a == _OTHER else batch.names[a]
                    for pid, a in zip(self._ids, name_at.tolist(), strict=True)
                ]
                self._slot = {pid: s for s, pid in enumerate(self._ids) if pid is not None}
            self.timed_out += expired
        return outcome

    def update(self, kind: int, pid: str, values: Sequence[float], now: float) -> str:
        """Apply one update of ``kind`` (:mod:`~fanfive.control.participants.inputs`) of
        participant ``pid`` at time ``now``; its outcome's name (:data:`OUTCOMES`)."""
        return OUTCOMES[int(self.apply(InputBatch.one(kind, pid, values, now))[0])]

    def leave(self, pid: str) -> bool:
        """Remove ``pid``; False if it was not present."""
        with self._lock:
            slot = self._slot.pop(pid, None)
            if slot is None:
                return False
            self._free(slot)
            return True

    def expire(self, now: float) -> int:
        """Remove participants silent for more than ``timeout_s``; returns how many."""
        with self._lock:
            return self._expire(now)

    def snapshot(self, now: float) -> ParticipantsSample:
        """The participants present at ``now`` whose head and right hand have both arrived, in
        the order they joined (after removing those timed out)."""
        with self._lock:
            self._expire(now)
            complete = np.all(np.isfinite(self._points[:, :2]), axis=(1, 2))
            slots = np.flatnonzero(complete)
            slots = slots[np.argsort(self._join_seq[slots], kind="stable")]
            ids = tuple(str(self._ids[i]) for i in slots)
            if ids == self._last_ids:
                ids = self._last_ids
            self._last_ids = ids
            p = self._points[slots]
            rotation = self._head_rotation[slots]
            codes = self._interaction[slots]
            shoulders = [p[:, k] if np.isfinite(p[:, k]).any() else None for k in _SHOULDERS]
            return ParticipantsSample(
                now,
                ids,
                p[:, 0],
                p[:, 1],
                head_rotation=rotation if np.isfinite(rotation).any() else None,
                left_shoulder=shoulders[0],
                right_shoulder=shoulders[1],
                interaction=codes if np.any(codes >= 0) else None,
            )

    def present(self) -> int:
        """How many participants are in the table (complete or not)."""
        with self._lock:
            return len(self._slot)

    def _expire(self, now: float) -> int:
        gone = np.flatnonzero(now - self._last > self.timeout_s)
        for slot in gone.tolist():
            del self._slot[str(self._ids[slot])]
            self._free(slot)
        self.timed_out += len(gone)
        return len(gone)

    def _free(self, slot: int) -> None:
        self._ids[slot] = None
        _free(slot, self._points, self._head_rotation, self._interaction, self._last)
