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
