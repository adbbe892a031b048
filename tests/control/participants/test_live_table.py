"""The live participant table applies a batch of updates in one call exactly as a plain Python
model of its rules applies them one by one (joins, a full table, leaves, timeouts, the rate
limit, every kind), wherever the batches are cut; and browser inputs arrive as one batch."""

from __future__ import annotations

import itertools
import math

import numpy as np

from fanfive.control.participants.inputs import (
    HEAD,
    INTERACTION,
    LEAVE,
    LEFT_SHOULDER,
    RIGHT_HAND,
    RIGHT_SHOULDER,
    VALUES,
    InputBatch,
)
from fanfive.control.participants.live_table import OUTCOMES, LiveParticipants

MAX, TIMEOUT_S, RATE_HZ = 4, 2.0, 20.0
BURST = RATE_HZ / 4


class Model:
    """The table's rules (live_table's module docstring), one update at a time, in plain
    Python: slots as dicts."""

    def __init__(self) -> None:
        self.slots: list[dict | None] = [None] * MAX
        self.joins = 0
        self.timed_out = 0

    def find(self, pid: str) -> int | None:
        return next((s for s, v in enumerate(self.slots) if v and v["pid"] == pid), None)

    def update(self, kind: int, pid: str, values: np.ndarray, now: float) -> str:
        if kind == LEAVE:
            s = self.find(pid)
            if s is None:
                return "unknown_leave"
            self.slots[s] = None
            return "left"
        for s, v in enumerate(self.slots):
            if v and now - v["last"] > TIMEOUT_S:
                self.slots[s] = None
                self.timed_out += 1
        s = self.find(pid)
        joined = s is None
        if s is None:
            free = [k for k, v in enumerate(self.slots) if v is None]
            if not free:
                return "table_full"
            s = free[0]
            self.joins += 1
            self.slots[s] = {
                "pid": pid, "points": np.full((4, 3), np.nan), "rotation": np.full(4, np.nan),
                "interaction": -1, "tokens": BURST, "refill": now, "seq": self.joins,
            }  # fmt: skip
        v = self.slots[s]
        assert v is not None
        tokens = min(BURST, v["tokens"] + (now - v["refill"]) * RATE_HZ)
        v["refill"] = now
        if tokens < 1:
            v["tokens"] = tokens
            return "rate_limited"
        v["tokens"] = tokens - 1
        if kind == INTERACTION:
            v["interaction"] = int(values[0])
        else:
            v["points"][kind] = values[:3]
            if kind == HEAD:
                v["rotation"] = values[3:].copy()
        v["last"] = now
        return "joined" if joined else "accepted"

    def present(self, now: float) -> list[dict]:
        for s, v in enumerate(self.slots):
            if v and now - v["last"] > TIMEOUT_S:
                self.slots[s] = None
                self.timed_out += 1
        complete = [v for v in self.slots if v and np.isfinite(v["points"][:2]).all()]
        return sorted(complete, key=lambda v: v["seq"])


def _stream(rng: np.random.Generator, n: int) -> InputBatch:
    """``n`` random updates of six ids (more than the table holds), in bursts and pauses."""
    names = tuple(f"p{k}" for k in range(6))
    kind = rng.choice(
        [HEAD, RIGHT_HAND, LEFT_SHOULDER, RIGHT_SHOULDER, INTERACTION, LEAVE],
        n, p=[0.35, 0.35, 0.08, 0.08, 0.08, 0.06],
    )  # fmt: skip
    gaps = rng.choice([0.0, 0.01, 0.2, 2.5], n, p=[0.5, 0.3, 0.17, 0.03])
    values = np.full((n, VALUES), np.nan)
    values[:, :3] = rng.uniform(-2, 2, (n, 3))
    with_rotation = (kind == HEAD) & (rng.random(n) < 0.5)
    q = rng.normal(size=(n, 4))
    values[with_rotation, 3:] = (q / np.linalg.norm(q, axis=1, keepdims=True))[with_rotation]
    values[kind == INTERACTION, 0] = rng.integers(0, 4, np.sum(kind == INTERACTION))
    values[kind == LEAVE] = np.nan
    return InputBatch(names, rng.integers(0, 6, n), kind, 100.0 + np.cumsum(gaps), values)


def _part(batch: InputBatch, a: int, b: int) -> InputBatch:
    return InputBatch(batch.names, batch.who[a:b], batch.kind[a:b], batch.t[a:b], batch.values[a:b])


def test_a_batch_does_what_its_updates_do_one_by_one_wherever_it_is_cut() -> None:
    rng = np.random.default_rng(4)
    batch = _stream(rng, 3000)
    model = Model()
    expected = [
        model.update(int(k), batch.names[w], v, t)
        for w, k, t, v in zip(batch.who, batch.kind, batch.t, batch.values, strict=True)
    ]
    assert {o for o in expected} == set(OUTCOMES)  # every rule was exercised
    end = float(batch.t[-1]) + 0.5
    present = model.present(end)
    cuts = np.sort(rng.choice(np.arange(1, len(batch)), 40, replace=False))
    for bounds in ([0, len(batch)], [0, *cuts.tolist(), len(batch)]):
        table = LiveParticipants(MAX, TIMEOUT_S, RATE_HZ)
        outcomes = np.concatenate(
            [table.apply(_part(batch, a, b)) for a, b in itertools.pairwise(bounds)]
        )
        assert [OUTCOMES[k] for k in outcomes] == expected
        s = table.snapshot(end)
        assert s.ids == tuple(v["pid"] for v in present)
        np.testing.assert_array_equal(s.head, [v["points"][0] for v in present])
        np.testing.assert_array_equal(s.right_hand, [v["points"][1] for v in present])
        rotation = np.array([v["rotation"] for v in present])
        if s.head_rotation is None:
            assert np.isnan(rotation).all()
        else:
            np.testing.assert_array_equal(s.head_rotation, rotation)
        interaction = [v["interaction"] for v in present]
        if s.interaction is None:
            assert max(interaction) < 0
        else:
            assert list(s.interaction) == interaction
        assert table.timed_out == model.timed_out
        assert table.present() == sum(v is not None for v in model.slots)


def test_browser_inputs_are_one_batch_of_heads_then_hands() -> None:
    ids = ("web-1", "web-2", "web-3")
    head = np.array([[0.0, 1.6, 2.0], [1.0, 1.5, 2.0], [2.0, 1.7, 2.0]])
    hand = head + np.array([0.1, -0.4, -0.3])
    batch = InputBatch.heads_and_hands(ids, 10.0, head, hand)
    assert batch.kind.tolist() == [HEAD, RIGHT_HAND] * 3
    table = LiveParticipants()
    assert [OUTCOMES[k] for k in table.apply(batch)] == ["joined", "accepted"] * 3
    s = table.snapshot(10.5)
    assert s.ids == ids and s.head_rotation is None
    np.testing.assert_array_equal(s.head, head)
    np.testing.assert_array_equal(s.right_hand, hand)


def test_a_batch_logs_each_update_as_it_was_sent() -> None:
    """What the recording's messages.csv gets: the id and the numbers sent (a head's quaternion
    only when it came; an interaction's index; nothing for a leave)."""
    q = [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)]
    updates: list[tuple[int, str, list[float]]] = [
        (HEAD, "a", [0.0, 1.6, 2.0]),
        (HEAD, "b", [1.0, 1.6, 2.0, *q]),
        (RIGHT_SHOULDER, "a", [0.2, 1.4, 2.0]),
        (INTERACTION, "b", [2]),
        (LEAVE, "a", []),
    ]
    values = np.full((5, VALUES), np.nan)
    for row, (_, _, v) in zip(values, updates, strict=True):
        row[: len(v)] = v
    batch = InputBatch(
        ("a", "b"), [0, 1, 0, 1, 0], [k for k, _, _ in updates], [1.0, 1.5, 2.0, 2.5, 3.0], values
    )
    assert list(batch.messages()) == [
        (1.0, "head", ["a", 0.0, 1.6, 2.0]),
        (1.5, "head", ["b", 1.0, 1.6, 2.0, *q]),
        (2.0, "right_shoulder", ["a", 0.2, 1.4, 2.0]),
        (2.5, "interaction", ["b", 2.0]),
        (3.0, "leave", ["a"]),
    ]
