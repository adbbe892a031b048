"""Participants over OSC: messages drive the table over loopback; joins, leaves, timeouts,
bounds and rate; 10,000 malformed packets are counted and leave the table unchanged."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import SimpleUDPClient

from fanfive.control.participants.osc import (
    ADDRESS_HEAD,
    ADDRESS_LEAVE,
    ADDRESS_RIGHT_HAND,
    HEAD,
    RIGHT_HAND,
    LiveParticipants,
    ParticipantsListener,
)

from osc_loopback import malformed_packet


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _wait(listener: ParticipantsListener, packets: int, timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while listener.stats.packets < packets and time.monotonic() < end:
        time.sleep(0.002)
    assert listener.stats.packets >= packets, f"{listener.stats.packets} of {packets} packets"


@pytest.fixture
def listener():
    clock = FakeClock()
    with ParticipantsListener("127.0.0.1", 0, clock=clock) as lst:
        lst.clock_ref = clock  # type: ignore[attr-defined]
        yield lst


def test_messages_drive_the_table_in_join_order(listener) -> None:
    client = SimpleUDPClient(*listener.address)
    client.send_message(ADDRESS_HEAD, ["bob", 0.5, 1.625, 3.0])
    client.send_message(ADDRESS_HEAD, ["amy", -1.0, 1.5, 2.5])
    _wait(listener, 2)
    assert listener.snapshot().ids == ()  # no right hand yet: not complete
    client.send_message(ADDRESS_RIGHT_HAND, ["amy", -0.75, 1.25, 2.0])
    client.send_message(ADDRESS_RIGHT_HAND, ["bob", 0.25, 1.0, 2.75])
    _wait(listener, 4)
    s = listener.snapshot()
    assert s.ids == ("bob", "amy")
    np.testing.assert_array_equal(s.head, [[0.5, 1.625, 3.0], [-1.0, 1.5, 2.5]])
    np.testing.assert_array_equal(s.right_hand, [[0.25, 1.0, 2.75], [-0.75, 1.25, 2.0]])
    assert listener.snapshot().ids is s.ids  # same participants: the same ids tuple
    client.send_message(ADDRESS_LEAVE, ["bob"])
    _wait(listener, 5)
    assert listener.snapshot().ids == ("amy",)
    assert (listener.stats.accepted, listener.stats.joins, listener.stats.leaves) == (4, 2, 1)
    assert listener.stats.ignored == 0


def test_a_silent_participant_times_out(listener) -> None:
    client = SimpleUDPClient(*listener.address)
    client.send_message(ADDRESS_HEAD, ["p1", 0.0, 1.6, 2.0])
    client.send_message(ADDRESS_RIGHT_HAND, ["p1", 0.2, 1.2, 1.8])
    _wait(listener, 2)
    clock = listener.clock_ref
    clock.now += 1.9
    assert listener.snapshot().ids == ("p1",)
    clock.now += 0.2
    assert listener.snapshot().ids == ()
    assert listener.table.timed_out == 1


def test_participants_are_bounded_and_each_one_rate_limited() -> None:
    table = LiveParticipants(max_participants=3, max_rate_hz=240.0)
    assert [table.update(HEAD, f"p{i}", [0, 1, 2], 0.0) for i in range(4)] == ["joined"] * 3 + [
        "table_full"
    ]
    outcomes = [table.update(RIGHT_HAND, "p0", [0, 1, 1], 0.0) for _ in range(100)]
    assert outcomes.count("accepted") == 60 - 1  # a burst of 240 Hz x 0.25 s, one used to join
    assert outcomes.count("rate_limited") == 41
    assert table.update(HEAD, "p0", [0, 1, 2], 0.5) == "accepted"  # refilled at 240/s
    table.leave("p1")
    assert table.update(HEAD, "p3", [0, 1, 2], 0.5) == "joined"


def test_a_future_time_tag_does_not_stall_the_listener(listener) -> None:
    bundle = OscBundleBuilder(time.time() + 3600.0)
    b = OscMessageBuilder(ADDRESS_HEAD)
    for v, k in (("late", "s"), (0.0, "f"), (1.0, "f"), (2.0, "f")):
        b.add_arg(v, k)
    bundle.add_content(b.build())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(bundle.build().dgram, listener.address)
    _wait(listener, 1, timeout_s=5.0)
    assert listener.stats.accepted == 1


def test_ten_thousand_malformed_packets_are_counted_and_change_nothing(listener) -> None:
    client = SimpleUDPClient(*listener.address)
    client.send_message(ADDRESS_HEAD, ["keep", 0.5, 1.5, 2.5])
    client.send_message(ADDRESS_RIGHT_HAND, ["keep", 0.25, 1.25, 2.0])
    _wait(listener, 2)
    before = listener.snapshot()
    rng = np.random.default_rng(9)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for start in range(0, 10_000, 250):
            for k in range(start, start + 250):
                s.sendto(malformed_packet(rng, k), listener.address)
            _wait(listener, 2 + start + 250)
    assert listener.running
    stats = listener.stats
    assert stats.packets == 10_002
    assert stats.ignored == 10_000
    assert stats.accepted == 2 and stats.joins == 1
    after = listener.snapshot()
    assert after.ids == before.ids
    np.testing.assert_array_equal(after.head, before.head)
    np.testing.assert_array_equal(after.right_hand, before.right_hand)
    for name in (
        "not_osc",
        "parse_errors",
        "bad_address",
        "bad_arguments",
        "bad_id",
        "out_of_range",
    ):
        assert getattr(stats, name) > 0, name
    client.send_message(ADDRESS_HEAD, ["keep", 1.0, 1.5, 2.5])  # still listening
    _wait(listener, 10_003)
    assert listener.snapshot().head[0, 0] == 1.0
