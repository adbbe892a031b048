"""Copy placement: booths and in front."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fanfive.capture.errors import InputError
from fanfive.control.controller.placement import (
    BoothPlacement,
    InFrontPlacement,
    grid_slots,
    ring_slots,
)
from fanfive.control.participants.table import ParticipantTable


def _change(table: ParticipantTable, ids: tuple[str, ...]):
    change = table.sync(ids)
    assert change is not None
    return change


def _serial_nearest(slots: np.ndarray, taken: set[int], heads: np.ndarray) -> list[int]:
    """Independent reference: one joiner after the other takes the nearest free slot."""
    out = []
    for h in heads:
        d = np.hypot(slots[:, 0] - h[0], slots[:, 2] - h[2])
        order = [int(k) for k in np.argsort(d, kind="stable") if int(k) not in taken]
        out.append(order[0])
        taken.add(order[0])
    return out


def test_booths_nearest_free_slot_matches_serial_assignment() -> None:
    rng = np.random.default_rng(4)
    slots = grid_slots(60, spacing=1.5)
    booths = BoothPlacement(slots)
    table = ParticipantTable()
    first = tuple(f"a{i}" for i in range(25))
    heads = rng.uniform(-3, 3, size=(25, 3))  # clustered: many want the same slots
    booths.apply(_change(table, first), heads)
    assert booths.slot_of_row.tolist() == _serial_nearest(slots, set(), heads)
    np.testing.assert_array_equal(booths.roots, slots[booths.slot_of_row])


def test_booths_are_stable_when_others_join_and_leave() -> None:
    rng = np.random.default_rng(5)
    booths = BoothPlacement(ring_slots(40, spacing=1.0))
    table = ParticipantTable()
    ids = tuple(f"p{i}" for i in range(30))
    booths.apply(_change(table, ids), rng.uniform(-6, 6, size=(30, 3)))
    spot = dict(zip(table.ids, booths.roots.tolist(), strict=True))
    # Ten leave, five join (wanting the freed slots and others).
    now = (*(i for k, i in enumerate(ids) if k % 3), "n0", "n1", "n2", "n3", "n4")
    change = _change(table, now)
    booths.apply(change, rng.uniform(-6, 6, size=(5, 3)))
    for pid, root in zip(table.ids, booths.roots.tolist(), strict=True):
        if pid in spot:
            assert root == spot[pid]
    assert len(set(booths.slot_of_row.tolist())) == len(table)  # nobody shares a booth
    free_before = set(range(40)) - {int(k) for k in booths.slot_of_row[: len(table) - 5]}
    assert set(booths.slot_of_row[-5:].tolist()) <= free_before


def test_booths_full_is_an_input_error() -> None:
    booths = BoothPlacement(grid_slots(2))
    table = ParticipantTable()
    with pytest.raises(InputError, match="free slots"):
        booths.apply(_change(table, ("a", "b", "c")), np.zeros((3, 3)))


def test_ring_and_grid_spacing() -> None:
    ring = ring_slots(12, spacing=1.5)
    gaps = np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1)
    # Neighbours are `spacing` apart along the circle (the chord is a little shorter).
    np.testing.assert_allclose(gaps, 2 * (12 * 1.5 / (2 * math.pi)) * math.sin(math.pi / 12))
    grid = grid_slots(9, spacing=2.0)
    assert sorted(set(grid[:, 0].tolist())) == [-2.0, 0.0, 2.0]
    assert np.all(grid[:, 1] == 0)


def test_in_front_geometry_and_stability() -> None:
    place = InFrontPlacement(distance=0.8, stage=(1.0, -2.0))
    table = ParticipantTable()
    heads = np.array([[4.0, 1.7, 2.0], [1.0, 1.6, 5.0]])
    place.apply(_change(table, ("a", "b")), heads)
    for head, root in zip(heads, place.roots, strict=True):
        toward = np.array([1.0, 0.0, -2.0]) - head * [1, 0, 1]
        want = head * [1, 0, 1] + 0.8 * toward / np.linalg.norm(toward)
        np.testing.assert_allclose(root, want, atol=1e-12)
    before = place.roots[1].copy()
    place.apply(_change(table, ("b", "c")), np.array([[0.0, 1.5, 0.0]]))
    np.testing.assert_array_equal(place.roots[0], before)
