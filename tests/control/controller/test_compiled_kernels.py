"""The controller's compiled per-row passes agree with the numpy formulas they replaced (kept
here as the references) and with numpy's own functions."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fanfive.control.controller.angles import atan2, cos_sin_rows
from fanfive.control.controller.contact import ContactDetector, ContactThresholds
from fanfive.control.controller.interaction import ParticipantRows
from fanfive.control.controller.minimum_jerk import (
    PEAK_SPEED_FACTOR,
    _exact_step,
    _step_matrix,
    _with_goal,
    limited_durations,
)
from fanfive.control.controller.orientation import OrientationController, wrap_angle
from fanfive.control.controller.participant_body import (
    HEAD_FRONT_M,
    HEAD_TOP_M,
    SHOULDER_DROP_M,
    SHOULDER_HALF_WIDTH_M,
    head_top,
    left_shoulder,
)
from fanfive.control.controller.rows import take_rows

RNG = np.random.default_rng(16)


@njit
def _atan2_rows(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty(len(y))
    for i in range(len(y)):
        out[i] = atan2(y[i], x[i])
    return out


def test_atan2_is_numpys_within_one_ulp_including_the_axes_and_signed_zeros() -> None:
    y = np.concatenate([RNG.normal(size=20000), [0.0, -0.0, 0.0, -0.0, 1.0, -1.0, 0.0, 3.0]])
    x = np.concatenate([RNG.normal(size=20000), [1.0, 1.0, -1.0, -1.0, 0.0, 0.0, 0.0, -3.0]])
    got, ref = _atan2_rows(y, x), np.arctan2(y, x)
    assert np.all(np.abs(got - ref) <= np.spacing(np.abs(ref)))
    assert np.array_equal(np.signbit(got), np.signbit(ref))


def test_sin_and_cos_are_numpys_within_2e_16_over_several_turns() -> None:
    a = np.concatenate([RNG.uniform(-20.0, 20.0, 20000), np.arange(-8, 9) * math.pi / 4])
    cos, sin = np.empty(len(a)), np.empty(len(a))
    cos_sin_rows(a, cos, sin)
    assert np.abs(cos - np.cos(a)).max() <= 2.3e-16
    assert np.abs(sin - np.sin(a)).max() <= 2.3e-16


def _turn_reference(o: OrientationController, dt, roots, heads, gaze, offset):
    """The numpy steps the kernel replaced (float64 trigonometry)."""
    lim = o.limits

    def approach(current, goal, tau, speed, wrap=True):
        err = wrap_angle(goal - current) if wrap else goal - current
        gain = 1.0 if tau == 0 else -math.expm1(-dt / tau)
        return current + np.clip(err * gain, -speed * dt, speed * dt)

    to = heads - roots
    body = wrap_angle(
        approach(o.body_yaw, np.arctan2(to[:, 0], to[:, 2]), lim.body_tau, lim.body_max_speed)
    )
    c, s = np.cos(body), np.sin(body)
    to = gaze - roots
    lx, ly, lz = offset
    hx = to[:, 0] - (c * lx + s * lz)
    hz = to[:, 2] - (c * lz - s * lx)
    rel = np.clip(wrap_angle(np.arctan2(hx, hz) - body), -lim.head_yaw_limit, lim.head_yaw_limit)
    pitch = np.clip(
        np.arctan2(ly - to[:, 1], np.hypot(hx, hz)), -lim.head_pitch_limit, lim.head_pitch_limit
    )
    head_yaw = np.clip(
        approach(o.head_yaw, rel, lim.head_tau, lim.head_max_speed, False),
        -lim.head_yaw_limit,
        lim.head_yaw_limit,
    )
    return body, head_yaw, approach(o.head_pitch, pitch, lim.head_tau, lim.head_max_speed, False)


def test_the_turning_pass_equals_the_numpy_steps() -> None:
    n = 3000
    o = OrientationController()
    o.set_angles(
        RNG.uniform(-math.pi, math.pi, n), RNG.uniform(-1.0, 1.0, n), RNG.uniform(-0.7, 0.7, n)
    )
    roots = RNG.normal(size=(n, 3)) * [3.0, 0.0, 3.0]
    heads = roots + RNG.normal(size=(n, 3)) + [0.0, 1.6, 0.0]
    gaze = heads + RNG.normal(size=(n, 3)) * 0.2
    offset = np.array([0.0, 1.55, 0.05])
    ref = _turn_reference(o, 1 / 60, roots, heads, gaze, offset)
    frames = o.update(1 / 60, roots, heads, offset, gaze)
    for got, want in zip((o.body_yaw, o.head_yaw, o.head_pitch), ref, strict=True):
        assert np.abs(got - want).max() < 1e-12
    assert np.abs(frames.cos - np.cos(ref[0])).max() < 1e-15


def _durations_reference(e, v, a, duration, max_speed):
    """limited_durations as numpy arrays (rows, ladder, samples, 3), as it was."""
    norm = lambda x: np.sqrt(np.einsum("ij,ij->i", x, x))  # noqa: E731
    bound = PEAK_SPEED_FACTOR * norm(e) / duration + norm(v) + 0.06779 * duration * norm(a)
    out = np.full(len(e), float(duration))
    slow = np.flatnonzero(bound > max_speed)
    ladder = duration * 1.15 ** np.arange(24)
    s = np.linspace(0.0, 1.0, 41)[1:][None, None, :, None]
    t = ladder[None, :, None, None]
    de = s * s * (-30.0 + s * (60.0 - 30.0 * s))
    dv = 1.0 + s * s * (-18.0 + s * (32.0 - 15.0 * s))
    da = s * (1.0 + s * (-4.5 + s * (6.0 - 2.5 * s)))
    vel = e[slow, None, None] * (de / t) + v[slow, None, None] * dv + a[slow, None, None] * (da * t)
    peak = np.sqrt(np.einsum("rksi,rksi->rks", vel, vel)).max(axis=2)
    ok = peak <= 0.99 * max_speed
    out[slow] = ladder[np.where(ok.any(axis=1), ok.argmax(axis=1), peak.argmin(axis=1))]
    return out


def test_limited_durations_pick_what_the_array_search_picked() -> None:
    n = 4000
    e = RNG.normal(size=(n, 3)) * RNG.uniform(0.0, 3.0, (n, 1))
    v = RNG.normal(size=(n, 3)) * RNG.uniform(0.0, 4.0, (n, 1))
    a = RNG.normal(size=(n, 3)) * RNG.uniform(0.0, 60.0, (n, 1))
    got = limited_durations(e, v, a, 0.4, 1.6)
    want = _durations_reference(e, v, a, 0.4, 1.6)
    assert (got > 0.4).sum() > n // 4 and len(np.unique(got)) > 10  # the ladder is searched
    assert np.array_equal(got, want)


def test_the_compiled_step_matrix_is_the_exact_steps() -> None:
    for h, d in [(1 / 60, 0.4), (1 / 90, 0.013), (0.004, 0.3999), (1 / 30, 0.05)]:
        assert np.array_equal(_exact_step(h, d), _with_goal(_step_matrix("exact", h, d)))


def test_shoulders_and_head_tops_are_the_formulas() -> None:
    n = 500
    head = RNG.normal(size=(n, 3)) + np.array([0.0, 1.6, 0.0])
    roots = RNG.normal(size=(n, 3)) * [1.0, 0.0, 1.0]
    q = RNG.normal(size=(n, 4))
    q[::3] = np.nan
    sent = RNG.normal(size=(n, 3))
    sent[::2] = np.nan
    rows = np.sort(RNG.choice(n, 200, replace=False))
    participants = ParticipantRows(head, head, roots, q, sent)
    fx, fz = roots[:, 0] - head[:, 0], roots[:, 2] - head[:, 2]
    x, y, z, w = q.T
    qx, qz = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)
    use = np.isfinite(qx + qz) & (np.hypot(qx, qz) > 1e-6)
    fx, fz = np.where(use, qx, fx), np.where(use, qz, fz)
    norm = np.hypot(fx, fz)
    fx, fz = fx / norm, fz / norm
    est = head + SHOULDER_HALF_WIDTH_M * np.stack(
        [-fz, np.full(n, -SHOULDER_DROP_M / SHOULDER_HALF_WIDTH_M), fx], axis=1
    )
    shoulder = np.where(np.isfinite(sent).all(axis=1, keepdims=True), sent, est)
    top = head + HEAD_FRONT_M * np.stack([fx, np.zeros(n), fz], axis=1) + [0.0, HEAD_TOP_M, 0.0]
    assert np.abs(left_shoulder(participants, rows) - shoulder[rows]).max() < 1e-15
    assert np.abs(left_shoulder(participants, slice(None)) - shoulder).max() < 1e-15
    assert np.abs(head_top(participants, rows) - top[rows]).max() < 1e-15


def test_rows_are_taken_as_numpy_indexes_them() -> None:
    points = RNG.normal(size=(100, 3))
    rows = np.array([3, 7, 8, 50, 99])
    assert np.array_equal(take_rows(points, rows), points[rows])
    assert np.array_equal(take_rows(points, slice(None)), points)


def _contacts_reference(frames, t, th, rows):
    """The contact rule in plain Python, row by row and frame by frame (the closest approach
    with its division): (time, row, speed) of every hit of ``rows``."""
    hits = []
    prev = {r: None for r in rows}
    armed = dict.fromkeys(rows, True)
    last = dict.fromkeys(rows, -math.inf)
    for k, (a, b) in enumerate(frames):
        for r in rows:
            rel = a[r] - b[r]
            p, prev[r] = prev[r], rel
            if k == 0 or p is None:
                continue
            dt = t[k] - t[k - 1]
            s = rel - p
            step2, along, prev2 = s @ s, p @ s, p @ p
            f = min(max(-along / step2, 0.0), 1.0) if step2 > 0 else 0.0
            near = prev2 + f * (2 * along + f * step2) <= th.distance**2
            if rel @ rel > th.rearm_distance**2 and t[k] - last[r] >= th.refractory:
                armed[r] = True
            if not (armed[r] and near):
                continue
            u = 0.0
            if prev2 > th.distance**2:
                u = (
                    -along - math.sqrt(max(along**2 - step2 * (prev2 - th.distance**2), 0))
                ) / step2
            at = p + u * s
            if -(at @ s) / (max(math.sqrt(at @ at), 1e-12) * dt) >= th.closing_speed:
                armed[r], last[r] = False, t[k - 1] + u * dt
                hits.append((last[r], r, math.sqrt(step2) / dt))
    return sorted(hits)


def test_contacts_equal_the_rule_row_by_row_for_every_row_and_a_subset() -> None:
    n, frames = 400, 90
    t = np.cumsum(RNG.uniform(1 / 90, 1 / 30, frames))
    phase = RNG.uniform(0, 2 * math.pi, (n, 1))
    # Hands swinging through each other (some pass within 10 cm, some never), with jitter.
    b = RNG.normal(size=(n, 3))
    swing = [
        (
            b
            + np.hstack([0.25 * np.sin(3 * tk + phase), 0.05 * np.cos(5 * tk + phase), 0 * phase])
            + RNG.normal(scale=0.01, size=(n, 3)),
            b,
        )
        for tk in t
    ]
    th = ContactThresholds()
    # Every row; 40 % of them (served as flags on a pass over every row); 10 % (an index).
    for rows in (slice(None), *(np.flatnonzero(RNG.random(n) < share) for share in (0.4, 0.1))):
        served = list(range(n)) if isinstance(rows, slice) else rows.tolist()
        detector = ContactDetector("highfive", th)
        detector.relative = np.full((n, 3), np.nan)
        detector.armed = np.ones(n, dtype=bool)
        detector.last_t = np.full(n, -np.inf)
        got = []
        ids = tuple(str(i) for i in range(n))
        for tk, (a, bb) in zip(t, swing, strict=True):
            before = detector.relative.copy(), detector.armed.copy(), detector.last_t.copy()
            ev = detector.update(float(tk), a, bb, ids, rows)
            unserved = np.setdiff1d(np.arange(n), served)
            after = detector.relative, detector.armed, detector.last_t
            for old, new in zip(before, after, strict=True):  # the rows not served as they were
                assert np.array_equal(old[unserved], new[unserved], equal_nan=True)
            got += [(w, int(p), v) for w, p, v in zip(ev.t, ev.participant, ev.speed, strict=True)]
        want = _contacts_reference(swing, t, th, served)
        assert len(want) > 50
        assert [r for _, r, _ in sorted(got)] == [r for _, r, _ in want]
        np.testing.assert_allclose(
            [w for w, _, _ in sorted(got)], [w for w, _, _ in want], atol=1e-12
        )
        np.testing.assert_allclose([v for *_, v in sorted(got)], [v for *_, v in want], rtol=1e-12)
