"""The participants: who is present (string ids mapped to dense rows), one sample at a time.

Every per-participant state in ``fanfive.control`` is an array whose row ``k`` belongs to the
participant at row ``k`` of a :class:`ParticipantTable`. Rows are dense (``0..n-1``): a leave
removes rows and the rows behind close up in order; a join appends rows. The table tells each
state what to keep and how many rows to append (:class:`Membership`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError

DEFAULT_CAPACITY = 1_000_000
"""Most participants a table holds at once unless told otherwise."""
INTERACTION_KINDS: tuple[str, ...] = ("high_five", "handshake", "shoulder_tap", "head_pat")
"""The interactions a participant may choose, as they are named on the wire (OSC, the
participants file's ``interaction`` column, ``--mix``, ``--interaction``); a sample carries the
choice as an index into this tuple (``-1``: the controller's default)."""
ROW_BLOCK = 16384
"""Rows per block in per-frame loops over many participants: every temporary array of a block
stays in the CPU cache, so the cost per participant stays flat up to 100,000 and more."""


def interaction_code(kind: str, what: str = "interaction") -> int:
    """The index of ``kind`` in :data:`INTERACTION_KINDS`; an :class:`InputError` naming
    ``what`` (the option, field or message) otherwise."""
    try:
        return INTERACTION_KINDS.index(kind)
    except ValueError:
        raise InputError(
            f"{what} {kind!r}: expected one of {', '.join(INTERACTION_KINDS)}"
        ) from None


def row_blocks(n: int) -> list[slice]:
    """Slices covering rows ``0..n-1`` in blocks of :data:`ROW_BLOCK` (one empty slice if 0)."""
    return [slice(k, min(k + ROW_BLOCK, n)) for k in range(0, max(n, 1), ROW_BLOCK)]


_SAMPLE_ARRAYS = (
    ("head", 3),
    ("right_hand", 3),
    ("head_rotation", 4),
    ("left_shoulder", 3),
    ("right_shoulder", 3),
)


@dataclass(frozen=True)
class ParticipantsSample:
    """Where the participants present at time ``t`` are.

    Attributes:
        t: seconds.
        ids: participant ids, unique, in the order of the rows below.
        head: (N, 3) head positions, metres, world frame.
        right_hand: (N, 3) right-hand positions, metres, world frame.
        head_rotation: (N, 4) head orientations (x, y, z, w), world frame, NaN rows where not
            sent; ``None`` when nobody sent one.
        left_shoulder, right_shoulder: (N, 3) metres, world frame, NaN rows where not sent;
            ``None`` when nobody sent one (the controller then estimates them from the head).
        interaction: (N,) int8 indices into :data:`INTERACTION_KINDS`, ``-1`` where the
            participant chose none; ``None`` when nobody chose (the controller's default).
    """

    t: float
    ids: tuple[str, ...]
    head: np.ndarray
    right_hand: np.ndarray
    head_rotation: np.ndarray | None = None
    left_shoulder: np.ndarray | None = None
    right_shoulder: np.ndarray | None = None
    interaction: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name, width in _SAMPLE_ARRAYS:
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if a.shape != (n, width):
                raise InputError(
                    f"ParticipantsSample.{name} must have shape ({n}, {width}), got {a.shape}"
                )
            object.__setattr__(self, name, a)
        if self.interaction is not None:
            codes = np.asarray(self.interaction)
            if codes.shape != (n,) or not np.issubdtype(codes.dtype, np.integer):
                raise InputError(f"ParticipantsSample.interaction must be ({n},) integers")
            if codes.size and (codes.min() < -1 or codes.max() >= len(INTERACTION_KINDS)):
                raise InputError("ParticipantsSample.interaction: index out of range")
            object.__setattr__(self, "interaction", codes.astype(np.int8, copy=False))
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "ids", tuple(self.ids))

    @classmethod
    def empty(cls, t: float) -> ParticipantsSample:
        """Nobody present."""
        return cls(t, (), np.zeros((0, 3)), np.zeros((0, 3)))

    def at(self, t: float) -> ParticipantsSample:
        """The same participants, re-stamped ``t`` seconds."""
        return dataclasses.replace(self, t=t)


@dataclass(frozen=True)
class Membership:
    """A change of who is present, as every row-aligned state must apply it.

    Attributes:
        keep: (n_before,) bool, the old rows that stay (in order).
        joined: ids appended after the kept rows, in this order.
        order: (n_after,) int, for each row after the change, the index of its participant in
            the sample that caused the change (``sample_array[order]`` is in row order).
    """

    keep: np.ndarray
    joined: tuple[str, ...]
    order: np.ndarray

    @property
    def n_joined(self) -> int:
        return len(self.joined)


class ParticipantTable:
    """Participant ids mapped to dense rows, at most ``capacity`` at once.

    :meth:`sync` takes the ids of one sample and returns the :class:`Membership` change (or
    ``None`` when the same ids come in the same order, the per-frame fast path: a sample whose
    ``ids`` is the very tuple seen last costs nothing to check).
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        if capacity < 1:
            raise InputError(f"participant capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self.reset()

    def reset(self) -> None:
        self.ids: tuple[str, ...] = ()
        self._row: dict[str, int] = {}
        self._last_ids: tuple[str, ...] = ()
        self._order: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def rows(self, ids: Sequence[str]) -> np.ndarray:
        """Rows of ``ids``; an id not present is an :class:`InputError`."""
        try:
            return np.array([self._row[i] for i in ids], dtype=np.intp)
        except KeyError as exc:
            raise InputError(f"participant {exc.args[0]!r} is not present") from None

    @property
    def order(self) -> np.ndarray | None:
        """Row order of the last synced sample (see :class:`Membership`); ``None`` if identity."""
        return self._order

    def sync(self, ids: tuple[str, ...]) -> Membership | None:
        """Make the present participants exactly ``ids``; ``None`` when nothing changed."""
        if ids is self._last_ids or ids == self._last_ids:
            self._last_ids = ids
            return None
        index = {pid: k for k, pid in enumerate(ids)}
        if len(index) != len(ids):
            raise InputError("participants sample: a participant id appears twice")
        if len(ids) > self.capacity:
            raise InputError(
                f"participants: {len(ids)} present, more than the capacity {self.capacity}"
            )
        keep = np.fromiter((pid in index for pid in self.ids), dtype=bool, count=len(self.ids))
        kept = tuple(pid for pid, k in zip(self.ids, keep, strict=True) if k)
        joined = tuple(pid for pid in ids if pid not in self._row)
        self.ids = kept + joined
        self._row = {pid: r for r, pid in enumerate(self.ids)}
        order = np.fromiter((index[pid] for pid in self.ids), dtype=np.intp, count=len(ids))
        self._order = None if np.array_equal(order, np.arange(len(ids))) else order
        self._last_ids = ids
        return Membership(keep, joined, order)

    def in_row_order(self, a: np.ndarray) -> np.ndarray:
        """A per-participant array of the last synced sample, reordered to rows."""
        return a if self._order is None else a[self._order]

    def optional_in_row_order(self, a: np.ndarray | None) -> np.ndarray | None:
        """:meth:`in_row_order` of an optional per-participant array (``None`` stays)."""
        return None if a is None else self.in_row_order(a)
