"""Browser participants without a browser: clients speaking viser's websocket protocol
(:mod:`~fanfive.control.web.wire`), in processes of their own, recording when each copy update
reaches them. For ``fanfive bench web``: how many clients the page keeps at the show's rate,
how long a copy takes from the performer's frame to a client, how soon a closed client leaves.

Each client joins as a tab does (its first camera report), then receives. For every
``/copy`` update of its own copy it records the time it arrived (``time.monotonic``, which on
one machine is one clock for every process) and a digest of the bone positions it carried
(:func:`copy_digest`), so the show side can tell which performer frame it was.
"""

from __future__ import annotations

import asyncio
import hashlib
import multiprocessing
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from .body import bone_instances
from .wire import camera_message, decode, given_id, subprotocol


def copy_digests(joints: np.ndarray) -> list[bytes]:
    """The digest of each copy's bone positions as its tab receives them: joints (N, J, 3)
    float32, world frame, as the page is sent them."""
    positions = bone_instances(np.asarray(joints, np.float32))[0].astype(np.float32)
    return [copy_digest(p.tobytes()) for p in positions]


def copy_digest(buffer: bytes) -> bytes:
    return hashlib.blake2b(buffer, digest_size=8).digest()


@dataclass
class ClientRecord:
    """What one client got: the id the page gave it, and each copy update's arrival time
    (seconds, monotonic) and digest."""

    pid: str = ""
    arrived: list[float] = field(default_factory=list)
    digests: list[bytes] = field(default_factory=list)
    closed_at: float = float("nan")
    error: str = ""
    """Why the client ended early (its connection failed or broke), empty if it did not."""


@dataclass(frozen=True)
class ClientsPlan:
    """A run of ``n`` clients: all connect; once all have been given an id (or ``join_s``
    passed), they receive ``settle_s`` and then the measured ``window_s``; then the client
    given its id first closes and the rest receive ``linger_s`` more."""

    port: int
    n: int
    window_s: float
    settle_s: float = 1.0
    linger_s: float = 3.0
    join_s: float = 60.0
    camera_hz: float = 0.0
    """How often each client reports its camera (a tab looking around); 0: only to join."""


CLIENTS_PER_PROCESS = 16
"""Clients one process runs (as browsers give each tab a process of its own). One process of
64 clients was itself the slowest hop: its single interpreter's share of two loaded cores,
about 0.2 ms of Python per update received, fell behind the page, and the updates waited in
its sockets for seconds."""
WATCH_S = 0.1
"""How often a client looks whether its time is up (it stops within this)."""
CONNECT_RETRY_S = 0.5
"""How long a client waits before opening its websocket again after an open failed."""


@dataclass
class _Timeline:
    """When the measured window starts and ends, once every client (of every process) has
    joined: the count and the start are shared between the clients' processes, start
    ``inf`` until then (monotonic seconds); and which client closes early, the first to join
    (``closer``: its number, -1 until then; on a loaded machine client 0 may join late or
    never)."""

    plan: ClientsPlan
    joined: Any
    start: Any
    closer: Any

    def join(self, client: int) -> None:
        with self.closer.get_lock():
            if self.closer.value < 0:
                self.closer.value = client
        with self.joined.get_lock():
            self.joined.value += 1
            if self.joined.value == self.plan.n:
                self.open()

    def open(self) -> None:
        with self.start.get_lock():
            if self.start.value == float("inf"):
                self.start.value = time.monotonic() + self.plan.settle_s

    @property
    def window(self) -> tuple[float, float]:
        a = float(self.start.value)
        return a, a + self.plan.window_s

    def until(self, client: int) -> float:
        closing = self.closer.value == client
        return self.window[1] + (0.0 if closing else self.plan.linger_s)


async def _client(port: int, record: ClientRecord, timeline: _Timeline, client: int) -> None:
    async with await _connected(port, time.monotonic() + timeline.plan.join_s) as ws:
        await ws.send(camera_message())
        helpers = [asyncio.ensure_future(_close_when_done(ws, timeline, client))]
        if timeline.plan.camera_hz > 0:
            helpers.append(asyncio.ensure_future(_look_around(ws, timeline.plan.camera_hz)))
        try:
            async for raw in ws:
                _received(raw, time.monotonic(), record, timeline, client)
        finally:
            for helper in helpers:
                helper.cancel()
    if timeline.closer.value == client:
        record.closed_at = time.monotonic()


async def _connected(port: int, give_up_at: float) -> Any:
    """A websocket to the page on ``port``, opened again and again until ``give_up_at``
    (monotonic seconds) as a browser's page reconnects: on a loaded machine an open can
    time out."""
    import websockets

    while True:
        try:
            return await websockets.connect(
                f"ws://127.0.0.1:{port}",
                subprotocols=[subprotocol()],  # type: ignore[list-item]
                max_size=None,
            )
        except (OSError, TimeoutError, websockets.InvalidHandshake):
            if time.monotonic() >= give_up_at:
                raise
            await asyncio.sleep(CONNECT_RETRY_S)


def _received(
    raw: str | bytes, now: float, record: ClientRecord, timeline: _Timeline, client: int
) -> None:
    """Note one websocket message: the id the page gave (its first mention), and each copy
    update's arrival time and digest."""
    if not isinstance(raw, bytes):
        return
    window = decode(raw)
    for m in window.messages:
        if not record.pid:
            if pid := given_id(m):
                record.pid = pid
                timeline.join(client)
        update = (m.get("updates") or {}).get("batched_positions")
        if m.get("name") == "/copy" and update is not None:
            record.arrived.append(now)
            record.digests.append(copy_digest(window.buffers[update["__binary_index"]]))


async def _close_when_done(ws: Any, timeline: _Timeline, client: int) -> None:
    while time.monotonic() < timeline.until(client):
        await asyncio.sleep(WATCH_S)
    await ws.close()


async def _look_around(ws: Any, hz: float) -> None:
    """Report a camera ``hz`` times a second, each a little moved, until the socket closes."""
    k = 0
    while True:
        await asyncio.sleep(1.0 / hz)
        k += 1
        try:
            await ws.send(camera_message((0.01 * (k % 100), 1.6, 3.0)))
        except Exception:  # closed
            return


def _run_clients(
    plan: ClientsPlan,
    first: int,
    count: int,
    joined: Any,
    start: Any,
    closer: Any,
    report: Connection,
) -> None:
    """Clients ``first`` ... ``first + count - 1`` of ``plan``; their records go to ``report``
    once all are done."""
    records = [ClientRecord() for _ in range(count)]
    timeline = _Timeline(plan, joined, start, closer)

    async def everyone() -> None:
        loop = asyncio.get_running_loop()
        loop.call_later(plan.join_s, timeline.open)  # whoever joined by then
        ended = await asyncio.gather(
            *(_client(plan.port, r, timeline, first + k) for k, r in enumerate(records)),
            return_exceptions=True,
        )
        for record, end in zip(records, ended, strict=True):
            if isinstance(end, BaseException):
                record.error = f"{type(end).__name__}: {end}"

    asyncio.run(everyone())
    report.send(records)


class Clients:
    """The clients' processes of one run (see :func:`run_clients`)."""

    def __init__(self, processes: list[Any], *shared: Any) -> None:
        self.processes = processes
        self._shared = shared  # the processes' shared values live while the run does

    def join(self, timeout: float | None = None) -> None:
        end = None if timeout is None else time.monotonic() + timeout
        for process in self.processes:
            process.join(None if end is None else max(0.0, end - time.monotonic()))

    def cpu_seconds(self) -> float:
        """User + system CPU seconds of all the clients' processes so far."""
        return sum(cpu_seconds(p.pid) for p in self.processes)


def run_clients(plan: ClientsPlan) -> tuple[Clients, Connection]:
    """Start the clients, :data:`CLIENTS_PER_PROCESS` to a process; once every client is
    done, ``((window start, end), [ClientRecord] in client order)`` arrives on the
    connection."""
    context = multiprocessing.get_context("spawn")
    joined, start = context.Value("i", 0), context.Value("d", float("inf"))
    closer = context.Value("i", -1)
    processes, reports = [], []
    for first in range(0, plan.n, CLIENTS_PER_PROCESS):
        count = min(CLIENTS_PER_PROCESS, plan.n - first)
        receive, send = context.Pipe(duplex=False)
        args = (plan, first, count, joined, start, closer, send)
        process = context.Process(target=_run_clients, args=args, name="fanfive-clients")
        process.start()
        send.close()
        processes.append(process)
        reports.append(receive)
    receive, send = multiprocessing.Pipe(duplex=False)

    def gather() -> None:
        try:
            records = [r for report in reports for r in report.recv()]
        except EOFError:  # a process died: the connection ends with nothing on it
            send.close()
            return
        a = float(start.value)
        send.send(((a, a + plan.window_s), records))

    threading.Thread(target=gather, name="clients-report", daemon=True).start()
    return Clients(processes, joined, start, closer), receive


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux ``/proc``; NaN elsewhere)."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    import os

    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _send_osc(port: int, n: int, hz: float, seconds: float) -> None:
    """``n`` OSC participants each sending head and right hand ``hz`` times a second."""
    import socket

    from pythonosc.osc_message_builder import OscMessageBuilder

    from fanfive.control.participants.osc import ADDRESS_HEAD, ADDRESS_RIGHT_HAND

    datagrams = []
    for k in range(n):
        for address, y in ((ADDRESS_HEAD, 1.6), (ADDRESS_RIGHT_HAND, 1.3)):
            b = OscMessageBuilder(address)
            for value in (f"osc-{k}", 2.0 * k, y, 1.5):
                b.add_arg(value)
            datagrams.append(b.build().dgram)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        end, tick = time.monotonic() + seconds, time.monotonic()
        while tick < end:
            for d in datagrams:
                sock.sendto(d, ("127.0.0.1", port))
            tick += 1.0 / hz
            time.sleep(max(0.0, tick - time.monotonic()))


def run_osc_senders(port: int, n: int, hz: float, seconds: float) -> Any:
    """Start :func:`_send_osc` in a process of its own (returned, started)."""
    context = multiprocessing.get_context("spawn")
    process = context.Process(target=_send_osc, args=(port, n, hz, seconds), name="fanfive-osc")
    process.start()
    return process
