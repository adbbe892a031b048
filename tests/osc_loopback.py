"""A real python-osc UDP server on 127.0.0.1 (ephemeral port) that records what it receives:
every datagram as bytes, and every message its dispatcher handled, in arrival order."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from pythonosc import dispatcher, osc_bundle, osc_packet, osc_server
from pythonosc.osc_message_builder import OscMessageBuilder

from fanfive.control.participants.osc import ADDRESS_HEAD, ADDRESS_RIGHT_HAND


class _RecordingDispatcher(dispatcher.Dispatcher):
    def __init__(self, datagrams: list[bytes]) -> None:
        super().__init__(strict_timing=False)
        self._datagrams = datagrams

    def call_handlers_for_packet(self, data: bytes, client_address: tuple[str, int]) -> list:
        self._datagrams.append(bytes(data))
        return super().call_handlers_for_packet(data, client_address)


class RecordingServer:
    """python-osc ``BlockingOSCUDPServer`` on a background thread; use as a context manager."""

    def __init__(self) -> None:
        self.datagrams: list[bytes] = []
        self.messages: list[tuple[str, tuple[Any, ...]]] = []
        disp = _RecordingDispatcher(self.datagrams)
        disp.set_default_handler(lambda address, *args: self.messages.append((address, args)))
        self._server = osc_server.BlockingOSCUDPServer(("127.0.0.1", 0), disp)
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True
        )

    def __enter__(self) -> RecordingServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._server.shutdown()
        self._thread.join()
        self._server.server_close()

    def wait_for_datagrams(self, n: int, timeout_s: float = 5.0) -> list[bytes]:
        """The first ``n`` datagrams; fails the test if they do not come within ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while len(self.datagrams) < n and time.monotonic() < end:
            time.sleep(0.005)
        assert len(self.datagrams) >= n, f"received {len(self.datagrams)} datagrams, expected {n}"
        time.sleep(0.02)  # let the dispatcher finish the last one
        return self.datagrams[:n]


def bundle_messages(dgram: bytes) -> list[tuple[str, list[Any]]]:
    """The messages of one datagram, which must be an OSC bundle."""
    assert osc_bundle.OscBundle.dgram_is_bundle(dgram), "datagram is not an OSC bundle"
    return [
        (m.message.address, list(m.message.params)) for m in osc_packet.OscPacket(dgram).messages
    ]


def osc_message(address: str, *typed: tuple[object, str]) -> bytes:
    b = OscMessageBuilder(address)
    for value, kind in typed:
        b.add_arg(value, kind)
    return bytes(b.build().dgram)


def malformed_packet(rng: np.random.Generator, k: int) -> bytes:
    """Malformed packet number ``k``: ten kinds in turn (random bytes, wrong types and arity,
    NaN/inf/huge values, bad ids, unknown addresses, truncated messages)."""
    kind = k % 10
    if kind == 0:
        return rng.bytes(int(rng.integers(0, 200)))  # random bytes
    if kind == 1:
        return b"/" + rng.bytes(int(rng.integers(0, 120)))  # random bytes that start like OSC
    if kind == 2:
        return b"#bundle\x00" + rng.bytes(int(rng.integers(0, 120)))
    if kind == 3:  # wrong types
        return osc_message(ADDRESS_HEAD, ("x", "s"), ("1.0", "s"), (2.0, "f"), (3.0, "f"))
    if kind == 4:  # wrong arity
        return osc_message(ADDRESS_RIGHT_HAND, ("x", "s"), (1.0, "f"), (2.0, "f"))
    if kind == 5:  # NaN, infinity, huge
        bad = [float("nan"), float("inf"), 1e9][k % 3]
        return osc_message(ADDRESS_HEAD, ("y", "s"), (0.0, "f"), (bad, "d"), (0.0, "f"))
    if kind == 6:  # a huge id, a weird id
        pid = ["z" * 5000, "a b", "é", "", "../x"][k % 5]
        return osc_message(ADDRESS_HEAD, (pid, "s"), (0.0, "f"), (1.0, "f"), (2.0, "f"))
    if kind == 7:  # an id that is not a string; booleans as numbers
        return osc_message(ADDRESS_HEAD, (7, "i"), (True, "T"), (1.0, "f"), (2.0, "f"))
    if kind == 8:  # wildcard and unknown addresses
        return osc_message(
            ["/fanfive/participant/*", "/fanfive/participant/left_hand"][k % 2],
            ("w", "s"),
            (0.0, "f"),
            (1.0, "f"),
            (2.0, "f"),
        )
    # a truncated message: valid header, floats cut off
    good = osc_message(ADDRESS_HEAD, ("v", "s"), (0.0, "f"), (1.0, "f"), (2.0, "f"))
    return good[: len(good) - 1 - (k % 7)]
