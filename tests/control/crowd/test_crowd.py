"""The simulated crowd: deterministic, minimum-jerk-like reaches, churn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fanfive.control.crowd.simulated import REACH_FORWARD_M, SimulatedCrowd


def test_crowd_is_deterministic_and_independent_of_sampling_order() -> None:
    a, b = SimulatedCrowd(50, seed=7), SimulatedCrowd(50, seed=7)
    times = [3.0, 0.5, 2.25, 0.5]
    for t in times:
        sa, sb = a.sample(t), b.sample(t)
        assert sa.ids == sb.ids
        np.testing.assert_array_equal(sa.right_hand, sb.right_hand)
        np.testing.assert_array_equal(sa.head, sb.head)
    other = SimulatedCrowd(50, seed=8).sample(3.0)
    assert not np.allclose(other.right_hand, a.sample(3.0).right_hand)


@pytest.mark.slow
def test_crowd_reaches_are_minimum_jerk_like_toward_the_front() -> None:
    crowd = SimulatedCrowd(20, seed=3)
    t = np.arange(0.0, 12.0, 1 / 240)
    hands = np.stack([crowd.sample(x).right_hand for x in t])  # (T, N, 3)
    forward = np.stack([np.sin(crowd.yaw), np.cos(crowd.yaw)], axis=1)
    ahead = np.einsum("tnk,nk->tn", hands[:, :, [0, 2]] - crowd.stand[None, :, [0, 2]], forward)
    # Every participant reaches out about REACH_FORWARD_M and comes back to the side.
    assert np.all(ahead.max(axis=0) > REACH_FORWARD_M - 0.06)
    assert np.all(ahead.max(axis=0) < REACH_FORWARD_M + 0.06)
    assert np.all(ahead.min(axis=0) < 0.1)
    # Smooth: no speed jump between 240 Hz samples beyond a minimum-jerk reach's peak
    # acceleration (10/sqrt(3) D/T^2, Flash & Hogan) for D <= 1 m in T >= 0.6 s; and its peak
    # speed (1.875 D/T) bounds the speed.
    speed = np.linalg.norm(np.diff(hands, axis=0), axis=2) * 240
    assert np.max(np.abs(np.diff(speed, axis=0))) * 240 < 10 / math.sqrt(3) * 1.0 / 0.6**2
    assert speed.max() < 1.875 * 1.0 / 0.6


def test_crowd_churn_joins_and_leaves() -> None:
    crowd = SimulatedCrowd(200, seed=1, churn=True)
    counts = [len(crowd.sample(t).ids) for t in (0.0, 1.0, 2.5, 6.0, 20.0)]
    assert counts[0] < counts[2] and counts[-1] == 0
    s1, s2 = crowd.sample(2.5), crowd.sample(2.5)
    assert s1.ids is s2.ids  # same participants: the same tuple (the controller's fast path)


def test_crowd_mix_chooses_with_its_weights_and_sends_the_choice() -> None:
    from fanfive.capture.errors import InputError
    from fanfive.control.crowd.simulated import parse_mix
    from fanfive.control.participants.table import INTERACTION_KINDS

    mix = parse_mix("high_five=0.5, handshake=0.3,shoulder_tap=0.1,head_pat=0.1")
    crowd = SimulatedCrowd(4000, seed=1, mix=mix)
    share = np.bincount(crowd.interaction, minlength=4) / 4000
    want = [mix[k] for k in INTERACTION_KINDS]
    np.testing.assert_allclose(share, want, atol=0.025)
    s = crowd.sample(1.0)
    np.testing.assert_array_equal(s.interaction, crowd.interaction)
    assert SimulatedCrowd(10).sample(1.0).interaction is None
    for bad, message in (
        ("hug=1", "--mix: interaction 'hug'"),
        ("high_five", "expected KIND=WEIGHT"),
        ("high_five=-1", "must be >= 0"),
        ("high_five=0", "add up to 0"),
        ("high_five=x", "not a number"),
        ("handshake=1,handshake=2", "given twice"),
    ):
        with pytest.raises(InputError, match=message):
            parse_mix(bad)


def _reference_sample(crowd: SimulatedCrowd, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Heads and hands at ``t`` as whole-array numpy passes over the crowd's attributes (the
    module docstring's motion written independently of the compiled kernel)."""
    from fanfive.control.controller.minimum_jerk import point_to_point
    from fanfive.control.crowd.simulated import HANDSHAKE_FORWARD_M, STEP_IN_M, _hash_uniform
    from fanfive.control.participants.table import INTERACTION_KINDS

    k = np.flatnonzero((crowd.join_t <= t) & (t < crowd.leave_t))
    h, period, phase = crowd.height[k], crowd.period[k], crowd.phase[k]
    cycle = np.floor((t - phase) / period)
    u = t - phase - cycle * period

    def r(salt: int) -> np.ndarray:
        return _hash_uniform(crowd.seed, k, cycle, salt)

    rest = np.stack([np.full_like(h, 0.2), 0.48 * h, np.full_like(h, 0.06)], axis=1)
    aim = np.stack([0.02 + 0.16 * r(20), 0.78 * h + 0.1 + 0.15 * r(21),
                    REACH_FORWARD_M - 0.05 + 0.1 * r(22)], axis=1)  # fmt: skip
    still = np.zeros(len(k), dtype=bool)
    if crowd.interaction is not None:
        kinds = crowd.interaction[k]
        shake = kinds == INTERACTION_KINDS.index("handshake")
        aim[shake, 1] = (0.55 + 0.1 * r(21)[shake]) * h[shake]
        aim[shake, 2] = HANDSHAKE_FORWARD_M
        still = ~shake & (kinds != INTERACTION_KINDS.index("high_five"))
        aim[still] = rest[still]
    reach, hold, back = crowd.reach_s[k], crowd.hold_s[k], crowd.return_s[k]
    out = point_to_point(rest, aim, 1.0, (u / reach)[:, None])
    ret = point_to_point(aim, rest, 1.0, ((u - reach - hold) / back)[:, None])
    hand = np.where((u < reach + hold)[:, None], out, ret)
    lean = np.clip(np.minimum(u / reach, (reach + hold + back - u) / back), 0.0, 1.0)
    w = crowd.sway[k] * t + phase[:, None]
    head = np.stack([0.03 * np.sin(w[:, 0]), h - 0.1 + 0.015 * np.sin(w[:, 1]),
                     0.02 * np.sin(w[:, 2]) + 0.06 * lean], axis=1)  # fmt: skip
    head[:, 2] += STEP_IN_M * lean * still
    hand[:, 2] += STEP_IN_M * lean * still
    c, s = np.cos(crowd.yaw[k]), np.sin(crowd.yaw[k])

    def world(v: np.ndarray) -> np.ndarray:
        turned = np.stack([c * v[:, 0] + s * v[:, 2], v[:, 1], c * v[:, 2] - s * v[:, 0]], axis=1)
        return crowd.stand[k] + turned

    return world(head), world(hand)


@pytest.mark.parametrize("churn", [False, True])
def test_compiled_sample_equals_the_numpy_reference(churn: bool) -> None:
    mix = {"high_five": 0.4, "handshake": 0.3, "shoulder_tap": 0.2, "head_pat": 0.1}
    for crowd in (SimulatedCrowd(500, seed=4, churn=churn), SimulatedCrowd(500, 2, mix=mix)):
        # From 2e4 s on some sway angles are past LIBM_SINE_FROM_RAD (libm's sines).
        for t in (0.0, 0.4, 1.9, 3.3, 8.25, 61.7, 3600.3, 2e4, 4e5):
            sample = crowd.sample(t)
            head, hand = _reference_sample(crowd, t)
            np.testing.assert_allclose(sample.head, head, rtol=0, atol=1e-12)
            np.testing.assert_allclose(sample.right_hand, hand, rtol=0, atol=1e-12)


def test_members_stand_distance_behind_their_booths_facing_them() -> None:
    from fanfive.control.controller.placement import grid_slots

    booths = grid_slots(400, 2.0)[np.random.default_rng(3).permutation(400)[:300]]
    booths[0] = 0.0  # a booth on the stage point itself: its member on its +z side
    crowd = SimulatedCrowd(300, seed=5, booths=booths, distance=0.8)
    gap = crowd.stand - booths
    np.testing.assert_allclose(np.hypot(gap[:, 0], gap[:, 2]), 0.8, atol=1e-12)
    np.testing.assert_allclose(crowd.stand[0], [0.0, 0.0, 0.8], atol=1e-12)
    np.testing.assert_array_equal(crowd.stand[:, 1], 0.0)
    forward = np.stack([np.sin(crowd.yaw), np.cos(crowd.yaw)], axis=1)
    to_booth = -gap[:, [0, 2]] / 0.8
    np.testing.assert_allclose(np.einsum("nk,nk->n", forward[1:], to_booth[1:]), 1.0, atol=1e-9)
    # A reaching hand goes toward the booth: at its farthest about REACH_FORWARD_M nearer it.
    hands = np.stack([crowd.sample(t).right_hand for t in np.arange(0.0, 6.0, 0.05)])
    nearest = np.hypot(*(hands[:, :, [0, 2]] - booths[None, :, [0, 2]]).transpose(2, 0, 1))
    assert np.all(nearest.min(axis=0) < 0.8 - REACH_FORWARD_M + 0.1)
    from fanfive.capture.errors import InputError

    with pytest.raises(InputError, match="crowd booths: expected shape"):
        SimulatedCrowd(3, booths=booths)
