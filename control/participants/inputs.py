"""Participant updates in batches: what a participant transport (the OSC listener's process, the
browser page) hands the live participant table, already decoded and validated.

One :class:`InputBatch` is many updates in arrival order, as arrays: the table applies it in one
call (:meth:`fanfive.control.participants.live_table.LiveParticipants.apply`), so the show's
interpreter does no work per message. It pickles small (a tuple of ids and four arrays), to
cross a pipe between processes.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fanfive.capture.errors import InputError

HEAD, RIGHT_HAND, LEFT_SHOULDER, RIGHT_SHOULDER, INTERACTION, LEAVE = range(6)
KIND_NAMES = ("head", "right_hand", "left_shoulder", "right_shoulder", "interaction", "leave")
"""What each kind of update carries, by kind index (as the recording names it)."""
VALUES = 7
"""Numbers per update: x, y, z metres (world frame) and, for a head, optionally its unit
quaternion x, y, z, w; an interaction's index into
:data:`~fanfive.control.participants.table.INTERACTION_KINDS` in the first; NaN where unsent."""


@dataclass(frozen=True)
class InputBatch:
    """Updates in arrival order.

    Attributes:
        names: the distinct participant ids the updates are of.
        who: (n,) int32, each update's index into ``names``.
        kind: (n,) int8, :data:`HEAD` ... :data:`LEAVE`.
        t: (n,) float64 arrival times, seconds on ``time.monotonic`` (one clock for every
            process of a machine).
        values: (n, :data:`VALUES`) float64 (see :data:`VALUES`).
    """

    names: tuple[str, ...]
    who: np.ndarray
    kind: np.ndarray
    t: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.who)
        arrays = (("who", np.int32, (n,)), ("kind", np.int8, (n,)), ("t", np.float64, (n,)))
        for name, dtype, shape in (*arrays, ("values", np.float64, (n, VALUES))):
            a = np.ascontiguousarray(getattr(self, name), dtype=dtype)
            if a.shape != shape:
                raise InputError(f"InputBatch.{name} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        if len(set(self.names)) != len(self.names):
            raise InputError("InputBatch.names: an id appears twice")
        if n and (self.who.min() < 0 or self.who.max() >= len(self.names)):
            raise InputError("InputBatch.who: index out of range")
        if n and (self.kind.min() < HEAD or self.kind.max() > LEAVE):
            raise InputError("InputBatch.kind: unknown kind")

    def __len__(self) -> int:
        return len(self.who)

    @classmethod
    def one(cls, kind: int, pid: str, values: Sequence[float], t: float) -> InputBatch:
        """One update (``values`` as :data:`VALUES` says, the unsent left out)."""
        row = np.full((1, VALUES), np.nan)
        row[0, : len(values)] = values
        return cls((pid,), np.zeros(1), np.array([kind]), np.array([t]), row)

    @classmethod
    def heads_and_hands(
        cls, ids: Sequence[str], t: float, head: ArrayLike, right_hand: ArrayLike
    ) -> InputBatch:
        """Every participant's head and right hand at ``t``: ids (N) distinct, head and right
        hand (N, 3) metres, world frame; each head before its hand."""
        n = len(ids)
        values = np.full((2 * n, VALUES), np.nan)
        values[0::2, :3] = head
        values[1::2, :3] = right_hand
        return cls(
            tuple(ids),
            np.repeat(np.arange(n), 2),
            np.tile([HEAD, RIGHT_HAND], n),
            np.full(2 * n, t),
            values,
        )

    def messages(self) -> Iterator[tuple[float, str, list[object]]]:
        """Each update as the recording logs it: (time, kind name, [id, the numbers sent])."""
        sent = np.where(self.kind == LEAVE, 0, np.where(self.kind == INTERACTION, 1, 3))
        sent[(self.kind == HEAD) & np.isfinite(self.values[:, 3])] = VALUES
        for t, kind, who, count, values in zip(
            self.t.tolist(), self.kind.tolist(), self.who.tolist(), sent.tolist(),
            self.values.tolist(), strict=True,
        ):  # fmt: skip
            yield t, KIND_NAMES[kind], [self.names[who], *values[:count]]
