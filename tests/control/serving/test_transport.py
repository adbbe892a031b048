"""Participant serving behind one interface: the simulated crowd as its own feed (ids
prefixed, one tuple while nobody comes or goes), OSC into the shared table, nothing asked for
is no serving, and a transport that cannot open says which option."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from fanfive.capture.errors import InputError
from fanfive.control.crowd.simulated import SimulatedCrowd
from fanfive.control.participants.osc import ADDRESS_HEAD, ADDRESS_RIGHT_HAND
from fanfive.control.serving.transport import serve_participants


def test_nothing_asked_for_is_no_serving() -> None:
    assert serve_participants() is None


def test_simulated_crowd_ids_are_prefixed_and_stable() -> None:
    crowd = SimulatedCrowd(5, seed=2)
    serving = serve_participants(crowd=crowd, crowd_prefix="edge-3-")
    assert serving is not None
    first, second = serving.snapshot(100.0), serving.snapshot(100.5)
    assert first.ids == tuple(f"edge-3-p{k:06d}" for k in range(5))
    assert second.ids is first.ids  # the controller's fast path survives the prefix
    np.testing.assert_array_equal(second.right_hand, crowd.sample(0.5).right_hand)
    assert serving.lines() == ["participants: a simulated crowd of 5"]
    serving.close()


def test_osc_participants_reach_the_shared_table() -> None:
    serving = serve_participants(listen=("127.0.0.1", 0))
    assert serving is not None
    try:
        (line,) = serving.lines()
        port = int(line.rsplit(":", 1)[1])
        client = SimpleUDPClient("127.0.0.1", port)
        deadline = time.monotonic() + 5
        while True:
            client.send_message(ADDRESS_HEAD, ["ana", 0.0, 1.6, 2.0])
            client.send_message(ADDRESS_RIGHT_HAND, ["ana", 0.3, 1.2, 1.7])
            sample = serving.snapshot(time.monotonic())
            if sample.ids or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert sample.ids == ("ana",)
        np.testing.assert_allclose(sample.right_hand[0], [0.3, 1.2, 1.7], atol=1e-6)
    finally:
        serving.close()
        serving.close()  # closing twice is harmless


def test_a_port_in_use_names_the_option() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        with pytest.raises(InputError, match="--listen"):
            serve_participants(listen=("127.0.0.1", taken.getsockname()[1]))
