"""The reaching plug-ins side by side: their rows' goals and hand targets are the same whether
the rows come member after member (spans) or in row order with a member code each, and are
each member's own when it serves its rows alone."""

from __future__ import annotations

import numpy as np

from fanfive.control.controller.reaching import GRIP, SHIFT, _reach_goals, _reach_targets

N = 500
_NONE = np.zeros(0, dtype=np.int8)


def _setup() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(5)
    yaw = rng.uniform(-np.pi, np.pi, N)
    member = rng.integers(-1, 3, N).astype(np.int8)  # -1: not reaching
    return {
        "roots": rng.normal(size=(N, 3)),
        "cos": np.cos(yaw),
        "sin": np.sin(yaw),
        "hand": rng.normal(size=(N, 3)),
        "first": rng.normal(size=(N, 3)),
        "second": rng.normal(size=(N, 3)),
        "tracked": rng.normal(size=(N, 3)),
        "member": member,
    }


def _goals(a: dict[str, np.ndarray], member: np.ndarray, spans: np.ndarray, rows: np.ndarray):
    target, out = np.full((N, 3), np.nan), np.full((N, 3), np.nan)
    sources = np.array([0, 1, 2], dtype=np.intp)
    own = np.array([0.1, 1.2, 0.3])
    args = (a["roots"], a["cos"], a["sin"], a["hand"], a["first"], a["second"], sources)
    _reach_goals(*args, member, spans, own, 0.7, rows, target, out)
    return target, out


def _targets(a: dict[str, np.ndarray], target: np.ndarray, member, spans, rows) -> np.ndarray:
    out = np.full((N, 3), np.nan)
    params = np.array([[0.0, 0.02, 0.0, 0.0, 0.06, 0.8], [0.0, 0.1, 0.0, 0.0, 0.0, 0.0],
                       [0.03, 0.05, 0.0, 0.2, 0.15, 0.0]])  # fmt: skip
    modes = np.array([GRIP, SHIFT, 1], dtype=np.intp)
    _reach_targets(a["tracked"], target, params, modes, member, spans, rows, out)
    return out


def test_spans_row_order_and_each_member_alone_agree_bitwise() -> None:
    a = _setup()
    member = a["member"]
    groups = [np.flatnonzero(member == m) for m in range(3)]
    by_member = np.concatenate(groups)
    spans = np.cumsum([0] + [len(g) for g in groups]).astype(np.intp)
    in_row_order = np.sort(by_member)
    t_spans, g_spans = _goals(a, _NONE, spans, by_member)
    t_rows, g_rows = _goals(a, member, spans, in_row_order)
    np.testing.assert_array_equal(t_spans, t_rows)
    np.testing.assert_array_equal(g_spans, g_rows)
    h_spans = _targets(a, t_spans, _NONE, spans, by_member)
    np.testing.assert_array_equal(h_spans, _targets(a, t_spans, member, spans, in_row_order))
    for m, rows in enumerate(groups):
        # Member m alone: its sources, modes and settings first (the others' rows untouched).
        one = np.array([0, len(rows)], dtype=np.intp)
        perm = np.array([m, *[k for k in range(3) if k != m]])
        sources = np.array([0, 1, 2], dtype=np.intp)[perm]
        target, out = np.full((N, 3), np.nan), np.full((N, 3), np.nan)
        args = (a["roots"], a["cos"], a["sin"], a["hand"], a["first"], a["second"], sources)
        _reach_goals(*args, _NONE, one, np.array([0.1, 1.2, 0.3]), 0.7, rows, target, out)
        np.testing.assert_array_equal(target[rows], t_spans[rows])
        np.testing.assert_array_equal(out[rows], g_spans[rows])
        others = np.setdiff1d(np.arange(N), rows)
        assert np.isnan(out[others]).all()
    # The goals of rows turned into copy frames are the turn itself, independently written.
    r = groups[1]
    d = a["first"][r] - a["roots"][r]
    c, s = a["cos"][r], a["sin"][r]
    expected = np.c_[c * d[:, 0] - s * d[:, 2], d[:, 1], s * d[:, 0] + c * d[:, 2]]
    np.testing.assert_allclose(t_spans[r], expected, atol=1e-12)
    np.testing.assert_array_equal(t_spans[groups[0]], a["hand"][groups[0]])
