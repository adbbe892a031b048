"""Touch episodes of several kinds kept in one detector (the reaching plug-ins side by side) are
each kind's episodes as its own detector finds them."""

from __future__ import annotations

import numpy as np

from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.episodes import EpisodeDetector
from fanfive.control.participants.table import Membership

N = 300


def _kinds() -> list[EpisodeDetector]:
    # A grip (point, 2 / 5 cm), taps (point, 2 / 4 cm, long gap), strokes on a disc.
    return [
        EpisodeDetector("grip", 0.02, 0.05, 0.3),
        EpisodeDetector("tap", 0.02, 0.04, 1.0),
        EpisodeDetector("stroke", 0.02, 0.04, 0.5, sweep_min=0.03, disc_radius=0.09),
    ]


def _joined(detector: EpisodeDetector, ids: tuple[str, ...]) -> None:
    detector.apply(Membership(np.zeros(0, dtype=bool), ids, np.arange(len(ids))))


def _as_set(events: ContactEvents) -> set[tuple[float, str, str, float, float, int]]:
    return {
        (t, p, k, s, e, c)
        for t, p, k, s, e, c in zip(
            events.t.tolist(),
            events.participant,
            events.kind,
            events.speed.tolist(),
            events.end.tolist(),
            events.count.tolist(),
            strict=True,
        )
    }


def test_kinds_together_find_what_each_kind_alone_finds_in_either_row_order() -> None:
    rng = np.random.default_rng(3)
    ids = tuple(f"p{i}" for i in range(N))
    kind = rng.integers(0, 3, N).astype(np.int8)
    groups = [np.flatnonzero(kind == k) for k in range(3)]
    by_kind = np.concatenate(groups)
    alone = _kinds()
    shared, in_row_order = EpisodeDetector.together(_kinds()), EpisodeDetector.together(_kinds())
    for d in (*alone, shared, in_row_order):
        _joined(d, ids)
    targets = rng.normal(size=(N, 3))
    # Hands bobbing on and off their targets (vertically, and sideways across a disc), each row
    # at its own rate and phase: touches start, end, and episodes close over 6 s.
    rate, phase = rng.uniform(0.5, 3.0, N), rng.uniform(0, 2 * np.pi, N)
    sideways = np.where(kind == 2, 0.05, 0.005)
    found: list[set[tuple[float, str, str, float, float, int]]] = [set(), set(), set()]
    found_alone: set[tuple[float, str, str, float, float, int]] = set()
    n_events = 0
    for frame in range(1, 361):
        t = frame / 60
        a = rate * t + phase
        hands = targets + np.c_[sideways * np.sin(3 * a), 0.06 * np.sin(a) + 0.03, np.zeros(N)]
        away = [frame % 90 < 10, False, frame % 120 < 5]
        for k, d in enumerate(alone):
            events = d.update(t, groups[k], hands, targets, ids, away[k])
            n_events += len(events)
            found_alone |= _as_set(events)
        found[0] |= _as_set(shared.update(t, by_kind, hands, targets, ids, away, kind))
        rows = np.sort(by_kind)
        found[1] |= _as_set(in_row_order.update(t, rows, hands, targets, ids, away, kind))
    closing = rng.choice(N, 40, replace=False)
    for k, d in enumerate(alone):
        found_alone |= _as_set(d.close(np.intersect1d(closing, groups[k]), 6.5, ids))
        found[2] |= _as_set(shared.close(np.intersect1d(closing, groups[k]), 6.5, ids, k))
    assert n_events > 100 and {e[2] for e in found_alone} == {"grip", "tap", "stroke"}
    assert found[0] | found[2] == found_alone
    assert found[1] | found[2] == found_alone


def test_kinds_together_report_their_episodes_kind_by_kind() -> None:
    """Side by side the episodes come kind after kind, then row after row, however the rows
    were walked (as each kind's own detectors reported them one after the other)."""
    ids = tuple(f"p{i}" for i in range(6))
    shared = EpisodeDetector.together(_kinds()[:2])
    _joined(shared, ids)
    kind = np.array([1, 0, 1, 0, 1, 0], dtype=np.int8)
    targets = np.zeros((6, 3))
    touching, apart = np.zeros((6, 3)), np.full((6, 3), 1.0)
    shared.update(0.0, slice(None), apart, targets, ids, [False, False], kind)
    shared.update(0.1, slice(None), touching, targets, ids, [False, False], kind)
    shared.update(0.2, slice(None), apart, targets, ids, [False, False], kind)
    events = shared.update(2.0, slice(None), apart, targets, ids, [False, False], kind)
    assert events.participant == ("p1", "p3", "p5", "p0", "p2", "p4")
    assert events.kind == ("grip",) * 3 + ("tap",) * 3
