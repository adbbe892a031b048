"""Where each participant's copy of the avatar stands, so participants do not crowd one point
(the seed paper moves its controlled avatar per player for exactly this reason).

Two placements, both row-aligned with a
:class:`~fanfive.control.participants.table.ParticipantTable` and both stable: a join or a leave
never moves anyone else's copy.

* :class:`BoothPlacement`: fixed slots (a ring or a grid, :func:`ring_slots`,
  :func:`grid_slots`); a joining participant gets the free slot nearest to their head (joiners in
  one sample are served in row order, as if one after the other) and keeps it until leaving.
* :class:`InFrontPlacement`: the copy stands ``distance`` in front of the participant, "front"
  meaning toward a stage point, fixed where the participant stood when joining.

A copy's spot (``roots``) is a floor point (y = 0), metres, world frame: the performer's waist,
dropped to the floor, is re-rooted there.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from scipy.spatial import cKDTree

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership

DEFAULT_BOOTH_SPACING_M = 2.0
"""Distance between neighbouring booth slots."""
DEFAULT_IN_FRONT_DISTANCE_M = 0.8
"""Head-to-copy floor distance of the "in front" placement: two people high-fiving stand about
0.8 m apart, each reaching some 0.4 m to the meeting point."""


class Placement(ABC):
    """Row-aligned copy spots: ``roots`` (N, 3) floor points, metres, world frame."""

    roots: np.ndarray
    capacity: int | None = None
    """The most copies placed at once (``None``: no limit)."""

    @abstractmethod
    def apply(self, change: Membership, joined_heads: np.ndarray) -> None:
        """Drop the rows ``change.keep`` leaves out and append one spot per joiner.

        ``joined_heads``: (k, 3) heads of ``change.joined``, metres, world frame.
        """

    @abstractmethod
    def reset(self) -> None:
        """Nobody placed."""


def ring_slots(
    n: int, spacing: float = DEFAULT_BOOTH_SPACING_M, center: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """``n`` floor slots (n, 3) on a circle about ``center`` (x, z) with ``spacing`` metres
    between neighbours along the circle; the first at the circle's +z point."""
    if n < 1 or not spacing > 0:
        raise InputError(f"ring slots: need n >= 1 and spacing > 0, got n={n}, spacing={spacing}")
    radius = n * spacing / (2 * math.pi)
    a = 2 * math.pi * np.arange(n) / n
    return np.stack(
        [center[0] + radius * np.sin(a), np.zeros(n), center[1] + radius * np.cos(a)], axis=1
    )


def grid_slots(
    n: int,
    spacing: float = DEFAULT_BOOTH_SPACING_M,
    origin: tuple[float, float] = (0.0, 0.0),
    columns: int | None = None,
) -> np.ndarray:
    """``n`` floor slots (n, 3) on a square-ish grid (``columns`` wide, default ceil(sqrt n)),
    ``spacing`` metres apart, rows along +z from ``origin`` (x, z), centred on it in x."""
    if n < 1 or not spacing > 0:
        raise InputError(f"grid slots: need n >= 1 and spacing > 0, got n={n}, spacing={spacing}")
    cols = columns or math.ceil(math.sqrt(n))
    k = np.arange(n)
    x = origin[0] + (k % cols - (cols - 1) / 2) * spacing
    z = origin[1] + (k // cols) * spacing
    return np.stack([x, np.zeros(n), z], axis=1)


class BoothPlacement(Placement):
    """Fixed slots; a joiner takes the nearest free slot (horizontal distance) and keeps it.

    Joiners of one sample are served as if one after the other in row order: the result is the
    serial "nearest free slot" assignment, computed as a deferred-acceptance matching (slots
    prefer earlier joiners), vectorised over the joiners.
    """

    def __init__(self, slots: np.ndarray) -> None:
        s = np.asarray(slots, dtype=float)
        if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] == 0:
            raise InputError(f"booth slots must have shape (S, 3) with S >= 1, got {s.shape}")
        self.slots = s
        self.capacity = len(s)
        self._tree = cKDTree(s[:, [0, 2]])
        self.reset()

    def reset(self) -> None:
        self.slot_of_row = np.zeros(0, dtype=np.intp)
        self.taken = np.zeros(len(self.slots), dtype=bool)
        self.roots = np.zeros((0, 3))

    def apply(self, change: Membership, joined_heads: np.ndarray) -> None:
        self.taken[self.slot_of_row[~change.keep]] = False
        kept = self.slot_of_row[change.keep]
        new = self._nearest_free(np.asarray(joined_heads, dtype=float).reshape(-1, 3))
        self.taken[new] = True
        self.slot_of_row = np.concatenate([kept, new])
        self.roots = self.slots[self.slot_of_row]

    def _nearest_free(self, heads: np.ndarray) -> np.ndarray:
        k = len(heads)
        n_free = int(np.count_nonzero(~self.taken))
        if k > n_free:
            raise InputError(f"booths: {k} participants joining but only {n_free} free slots")
        if k == 0:
            return np.zeros(0, dtype=np.intp)
        n_slots = len(self.slots)
        width = min(n_slots, 8)
        cand = self._candidates(heads, width)
        holder = np.full(n_slots, -1, dtype=np.intp)
        nxt = np.zeros(k, dtype=np.intp)
        waiting = np.arange(k)
        while waiting.size:
            if np.any(nxt[waiting] >= width):
                width = min(n_slots, 2 * width)
                cand = self._candidates(heads, width)
            slot = cand[waiting, nxt[waiting]]
            nxt[waiting] += 1
            free = ~self.taken[slot]
            who, slot = waiting[free], slot[free]
            held = np.unique(slot)
            prev = holder[held]
            who = np.concatenate([who, prev[prev >= 0]])
            slot = np.concatenate([slot, held[prev >= 0]])
            by = np.lexsort((who, slot))
            who, slot = who[by], slot[by]
            first = np.ones(len(slot), dtype=bool)
            first[1:] = slot[1:] != slot[:-1]
            holder[slot[first]] = who[first]
            lost = who[~first]
            waiting = np.concatenate([waiting[~free], lost])
        out = np.empty(k, dtype=np.intp)
        placed = np.flatnonzero(holder >= 0)
        out[holder[placed]] = placed
        return out

    def _candidates(self, heads: np.ndarray, width: int) -> np.ndarray:
        _, idx = self._tree.query(heads[:, [0, 2]], k=width)
        return np.asarray(idx, dtype=np.intp).reshape(len(heads), width)


class InFrontPlacement(Placement):
    """The copy stands ``distance`` metres in front of the participant: on the floor, from the
    participant's head at joining, toward ``stage`` (x, z). A participant at the stage point
    itself faces -z (toward the default camera side)."""

    def __init__(
        self, distance: float = DEFAULT_IN_FRONT_DISTANCE_M, stage: tuple[float, float] = (0, 0)
    ) -> None:
        if not distance > 0:
            raise InputError(f"in-front distance must be > 0, got {distance}")
        self.distance = float(distance)
        self.stage = np.array([stage[0], 0.0, stage[1]], dtype=float)
        self.reset()

    def reset(self) -> None:
        self.roots = np.zeros((0, 3))

    def apply(self, change: Membership, joined_heads: np.ndarray) -> None:
        heads = np.asarray(joined_heads, dtype=float).reshape(-1, 3)
        floor = heads * np.array([1.0, 0.0, 1.0])
        d = self.stage - floor
        n = np.hypot(d[:, 0], d[:, 2])
        d = np.where(n[:, None] > 1e-9, d / np.maximum(n, 1e-9)[:, None], [0.0, 0.0, -1.0])
        self.roots = np.concatenate([self.roots[change.keep], floor + self.distance * d])


PLACEMENTS: tuple[str, ...] = ("in_front", "booths")
"""The placements :func:`placement_for` knows."""


def placement_for(kind: str, distance: float, booth_slots: np.ndarray) -> Placement:
    """Where the copies stand: ``"in_front"`` of each participant at ``distance`` metres, or
    ``"booths"`` at ``booth_slots`` (B, 3) floor points, metres, world frame."""
    if kind == "in_front":
        return InFrontPlacement(distance)
    if kind != "booths":
        raise InputError(f"--placement {kind}: expected one of {', '.join(PLACEMENTS)}")
    return BoothPlacement(booth_slots)
