"""Participants over OSC: messages drive the table over loopback; joins, leaves, timeouts,
bounds and rate; of 10,000 malformed packets each is counted as malformed or was dropped before
the listener saw it, and none changes the table."""

from __future__ import annotations

import dataclasses
import socket
import sys
import time
from collections.abc import Callable

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import SimpleUDPClient

from fanfive.control.participants.inputs import HEAD, RIGHT_HAND
from fanfive.control.participants.live_table import LiveParticipants
from fanfive.control.participants.osc import (
    ADDRESS_HEAD,
    ADDRESS_LEAVE,
    ADDRESS_RIGHT_HAND,
    ParticipantsListener,
)

from osc_loopback import malformed_packet


def _wait(listener: ParticipantsListener, packets: int, timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while listener.stats.packets < packets and time.monotonic() < end:
        time.sleep(0.002)
    assert listener.stats.packets >= packets, f"{listener.stats.packets} of {packets} packets"


@pytest.fixture
def listener():
    with ParticipantsListener("127.0.0.1", 0) as lst:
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
    """Messages are stamped on arrival with ``time.monotonic`` in the listener's process: the
    same clock as here."""
    client = SimpleUDPClient(*listener.address)
    before = time.monotonic()
    client.send_message(ADDRESS_HEAD, ["p1", 0.0, 1.6, 2.0])
    client.send_message(ADDRESS_RIGHT_HAND, ["p1", 0.2, 1.2, 1.8])
    _wait(listener, 2)
    after = time.monotonic()  # both arrived between before and after
    assert listener.snapshot(before + 1.9).ids == ("p1",)
    assert listener.snapshot(after + 2.01).ids == ()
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


MALFORMED_COUNTERS = (
    "not_osc",
    "parse_errors",
    "empty",
    "bad_address",
    "bad_arguments",
    "bad_id",
    "out_of_range",
)
"""The counters a malformed packet may land in (never accepted, rate-limited, table-full ...)."""


def _udp_queue_and_drops(address: tuple[str, int]) -> tuple[int, int] | None:
    """(bytes waiting in the receive queue, datagrams the kernel dropped) of the UDP socket bound
    to ``address``, from Linux's /proc/net/udp; None where the kernel does not tell."""
    host, port = address
    local = f"{int.from_bytes(socket.inet_aton(host), sys.byteorder):08X}:{port:04X}"
    try:
        with open("/proc/net/udp") as f:
            rows = [line.split() for line in f.read().splitlines()[1:]]
    except OSError:
        return None
    for cols in rows:
        if len(cols) >= 13 and cols[1] == local:
            return int(cols[4].split(":")[1], 16), int(cols[12])
    return None


def _drain(listener: ParticipantsListener, packets: int, timeout_s: float = 60.0) -> None:
    """Wait until the listener has counted ``packets`` packets, or until its counters stop
    changing (with its socket's receive queue empty, where the kernel tells): the rest were
    dropped. Fails only if the listener is still busy after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    seen, unchanged = None, 0
    while listener.stats.packets < packets:
        counts = dataclasses.astuple(listener.stats)
        unchanged = unchanged + 1 if counts == seen else 0
        seen = counts
        if unchanged >= 50:  # fifty polls in a row without a change
            queue = _udp_queue_and_drops(listener.address)
            if queue is None or queue[0] == 0:
                return
        assert time.monotonic() < end, f"listener still busy after {timeout_s} s: {seen}"
        time.sleep(0.002)


def _eventually(condition: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= end:
            return False
        time.sleep(0.002)
    return True


@pytest.fixture
def patient_listener():
    """A listener whose participants never time out (the flood takes longer than 2 s)."""
    with ParticipantsListener("127.0.0.1", 0, table=LiveParticipants(timeout_s=1e6)) as lst:
        yield lst


@pytest.mark.slow
def test_ten_thousand_malformed_packets_are_counted_and_change_nothing(patient_listener) -> None:
    listener = patient_listener
    client = SimpleUDPClient(*listener.address)
    client.send_message(ADDRESS_HEAD, ["keep", 0.5, 1.5, 2.5])
    client.send_message(ADDRESS_RIGHT_HAND, ["keep", 0.25, 1.25, 2.0])
    assert _eventually(lambda: listener.stats.accepted == 2, 30.0), listener.stats
    before = listener.snapshot()
    assert before.ids == ("keep",)
    base = dataclasses.replace(listener.stats)
    rng = np.random.default_rng(9)
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for start in range(0, 10_000, 250):
            for k in range(start, start + 250):
                s.sendto(malformed_packet(rng, k), listener.address)
                sent += 1
            _drain(listener, base.packets + sent)
    assert listener.running
    flooded = listener.snapshot()  # the flood changed no participant
    assert flooded.ids == before.ids
    np.testing.assert_array_equal(flooded.head, before.head)
    np.testing.assert_array_equal(flooded.right_hand, before.right_hand)

    # Still listening; and once a message sent after the flood is applied, every packet before
    # it was handled (one thread, in order). Sent again if it too was dropped.
    probes, end = 0, time.monotonic() + 60.0
    while True:
        client.send_message(ADDRESS_HEAD, ["keep", 1.0, 1.5, 2.5])
        probes += 1
        if _eventually(lambda: listener.snapshot().head[0, 0] == 1.0, 2.0):
            break
        assert time.monotonic() < end, f"{probes} probes, none applied"
    kernel = _udp_queue_and_drops(listener.address)
    listener.close()  # the thread is joined: the counts are final
    stats = listener.stats
    d = {f.name: getattr(stats, f.name) - getattr(base, f.name) for f in dataclasses.fields(stats)}

    # Only the probes were accepted; nothing joined, left or touched the table's limits.
    assert 1 <= d["accepted"] <= probes, (d, probes)
    for name in ("joins", "leaves", "rate_limited", "table_full", "unknown_leave"):
        assert d[name] == 0, (name, d)
    # Every malformed packet sent was either received and counted as malformed (exactly once),
    # or dropped before the listener saw it.
    received = d["packets"] - d["accepted"]
    dropped = sent - received
    assert sent == 10_000
    assert 0 <= received <= sent, (received, sent)
    assert sum(d[name] for name in MALFORMED_COUNTERS) == received, d
    assert stats.ignored - base.ignored == received, d
    if kernel is not None:  # the kernel's own drop count: at most the packets never counted
        assert stats.packets + kernel[1] <= base.packets + sent + probes, (kernel, d, probes)
    for name in set(MALFORMED_COUNTERS) - {"empty"}:  # each kind of malformed input came
        assert d[name] > 0, (name, d, dropped)
    after = listener.snapshot()
    assert after.ids == before.ids
    np.testing.assert_array_equal(after.head, [[1.0, 1.5, 2.5]])
    np.testing.assert_array_equal(after.right_hand, before.right_hand)


def test_interaction_head_orientation_and_shoulders(listener) -> None:
    """The optional messages: a choice kept until the next, the head's quaternion (normalised;
    the short form still valid, and it forgets the rotation), shoulders; malformed ones are
    counted and ignored."""
    from fanfive.control.participants.osc import (
        ADDRESS_INTERACTION,
        ADDRESS_LEFT_SHOULDER,
        ADDRESS_RIGHT_SHOULDER,
    )
    from fanfive.control.participants.table import INTERACTION_KINDS

    client = SimpleUDPClient(*listener.address)
    client.send_message(ADDRESS_HEAD, ["amy", 0.0, 1.5, 2.0, 0.0, 0.0, 0.0, 2.0])
    client.send_message(ADDRESS_RIGHT_HAND, ["amy", 0.2, 1.2, 1.8])
    client.send_message(ADDRESS_HEAD, ["bob", 1.0, 1.6, 2.0])
    client.send_message(ADDRESS_RIGHT_HAND, ["bob", 1.2, 1.2, 1.8])
    client.send_message(ADDRESS_INTERACTION, ["bob", "head_pat"])
    client.send_message(ADDRESS_LEFT_SHOULDER, ["bob", 1.2, 1.4, 2.0])
    client.send_message(ADDRESS_RIGHT_SHOULDER, ["amy", -0.2, 1.4, 2.0])
    _wait(listener, 7)
    s = listener.snapshot()
    assert s.ids == ("amy", "bob")
    np.testing.assert_array_equal(s.head_rotation[0], [0, 0, 0, 1])  # normalised
    assert np.isnan(s.head_rotation[1]).all()
    assert list(s.interaction) == [-1, INTERACTION_KINDS.index("head_pat")]
    np.testing.assert_allclose(s.left_shoulder[1], [1.2, 1.4, 2.0], atol=1e-6)  # OSC f: float32
    assert np.isnan(s.left_shoulder[0]).all() and np.isnan(s.right_shoulder[1]).all()
    client.send_message(ADDRESS_HEAD, ["amy", 0.0, 1.5, 2.0])  # the short form
    client.send_message(ADDRESS_INTERACTION, ["bob", "handshake"])
    bad = [
        (ADDRESS_INTERACTION, ["bob", "hug"]),  # not an interaction
        (ADDRESS_INTERACTION, ["bob"]),
        (ADDRESS_HEAD, ["bob", 1.0, 1.6, 2.0, 0.0, 0.0, 0.0]),  # 6 numbers
        (ADDRESS_HEAD, ["bob", 1.0, 1.6, 2.0, 0.0, 0.0, 0.0, 0.0]),  # not a rotation
    ]
    for address, args in bad:
        client.send_message(address, args)
    _wait(listener, 9 + len(bad))
    s = listener.snapshot()
    assert s.head_rotation is None  # nobody has one now
    assert list(s.interaction) == [-1, INTERACTION_KINDS.index("handshake")]
    st = listener.stats
    assert (st.out_of_range, st.bad_arguments) == (2, 2)
    assert st.accepted == 9


def _position_messages(rng: np.random.Generator, n: int) -> list[bytes]:
    """Position messages as senders send them, valid or nearly: random ids (some bad), floats
    (some huge or NaN), heads with and without a quaternion (some not a rotation), and some
    with a byte flipped, cut off or added."""
    from fanfive.control.participants.osc import ADDRESS_LEFT_SHOULDER

    out = []
    for _ in range(n):
        address = [ADDRESS_HEAD, ADDRESS_RIGHT_HAND, ADDRESS_LEFT_SHOULDER][rng.integers(3)]
        pid = ["p1", "abc", "a_b.c-d", "x" * 64, "x" * 65, "a b", "", "abcd"][rng.integers(8)]
        count = 7 if address == ADDRESS_HEAD and rng.random() < 0.5 else 3
        values = rng.normal(0, 2, count)
        if rng.random() < 0.1:
            values[rng.integers(count)] = [np.nan, np.inf, 1e3][rng.integers(3)]
        if count == 7 and rng.random() < 0.1:
            values[3:] *= 1e-3
        b = OscMessageBuilder(address)
        b.add_arg(pid, "s")
        for v in values:
            b.add_arg(float(v), "f")
        dgram = bytearray(b.build().dgram)
        change = rng.integers(6)
        if change == 0:
            dgram[rng.integers(len(dgram))] ^= 1 << int(rng.integers(8))
        elif change == 1:
            del dgram[len(dgram) - int(rng.integers(1, 5)) :]
        elif change == 2:
            dgram += bytes(int(rng.integers(1, 5)))
        out.append(bytes(dgram))
    return out


def test_the_fast_path_decodes_exactly_as_python_osc() -> None:
    """Plain position messages skip python-osc; whatever the fast path takes, the python-osc
    path takes the same way (same updates, same counts), and it takes what it should."""
    from fanfive.control.participants.osc import _Decoder

    rng = np.random.default_rng(11)
    datagrams = _position_messages(rng, 4000) + [malformed_packet(rng, k) for k in range(2000)]
    fast, slow = _Decoder(100.0), _Decoder(100.0)
    slow._fast = lambda data, now: False  # type: ignore[method-assign]
    taken = sum(fast._fast(d, 1.0) for d in datagrams)
    fast = _Decoder(100.0)
    for k, d in enumerate(datagrams):
        fast.packet(d, float(k))
        slow.packet(d, float(k))
    assert fast.counts == slow.counts
    a, b = fast.batch(), slow.batch()
    assert a is not None and b is not None
    assert a.names == b.names
    for name in ("who", "kind", "t", "values"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert 1000 < taken == len(a) < 4000  # the fast path took every valid one, and only those
