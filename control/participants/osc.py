"""Participants in over OSC: a listener taking each participant's head and right hand into the
shared :class:`~fanfive.control.participants.live_table.LiveParticipants` table.

Default listen address 127.0.0.1:39600 (``--listen HOST:PORT``); binds 127.0.0.1 unless told.

Addresses (a participant's id is its first argument; messages may also come in bundles):

- ``/fanfive/participant/head        s:id f:x f:y f:z [f:qx f:qy f:qz f:qw]`` -- head position,
  metres, world frame (Unity's: y up, left-handed, floor y = 0), and optionally the head's
  orientation as a quaternion in the same frame (normalised on arrival; rest faces +z).
- ``/fanfive/participant/right_hand  s:id f:x f:y f:z`` -- right-hand position, same frame.
- ``/fanfive/participant/left_shoulder`` and ``/right_shoulder  s:id f:x f:y f:z`` -- optional
  shoulder positions, same frame (without them the controller estimates them from the head).
- ``/fanfive/participant/interaction s:id s:kind`` -- the interaction this participant wants
  (:data:`~fanfive.control.participants.table.INTERACTION_KINDS`), kept until the next one.
- ``/fanfive/participant/leave       s:id`` -- the participant leaves now.

Numbers may be OSC ``f``, ``d``, ``i`` or ``h`` (booleans are not numbers). An id is 1..64 ASCII
characters from ``A-Z a-z 0-9 _ . -`` (:data:`PARTICIPANT_ID`), so it can be part of an OSC
address (:mod:`fanfive.control.outputs.avatar_copies` puts it in one).

Life of a participant (the table's rules, :mod:`~fanfive.control.participants.live_table`): it
joins with its first accepted message; it leaves on ``/fanfive/participant/leave`` or when no
message of it was accepted for ``timeout_s`` (2 s). The per-frame loop reads
:meth:`ParticipantsListener.snapshot`, a
:class:`fanfive.control.participants.table.ParticipantsSample` of the participants whose head and
right hand have both arrived (the latest of each), in the order they joined; consecutive
snapshots with the same participants share one ``ids`` tuple (the controller's fast path).

Bounds: at most ``max_participants`` (64) at once (a new id beyond that is refused until one
leaves); at most ``max_rate_hz`` (240) messages per second per participant, with bursts of a
quarter second (a token bucket); coordinates finite and within ``max_abs_m`` (100 m) of the
origin. Every datagram that is not OSC, every packet that does not parse or holds no message
(an empty bundle), and every message with an unknown address, the wrong argument types or
count, a bad id, a value out of range, over the rate, or refused for a full table, is counted
in :class:`ListenerStats` and ignored; nothing a client sends stops the listener. python-osc's
own warnings about malformed datagrams are filtered out of the log (they are counted instead).
A message must re-encode to exactly its own bytes (python-osc would silently zero-pad a
truncated float). OSC time tags are ignored (a message applies on arrival; a far-future time
tag cannot stall the listener). Addresses match exactly (no OSC pattern matching, so
``/fanfive/participant/*`` matches nothing).

Where the work is done: receiving, decoding and validating run in the listener's own process
(started with ``spawn``), never on the show's interpreter, where each message's Python work
would compete with tracking (64 participants at 60 Hz took a show from 28 to 7.9 fps). That
process stamps each datagram on arrival with ``time.monotonic`` (one clock for every process
of a machine: the show's session clock) and sends the show an
:class:`~fanfive.control.participants.inputs.InputBatch` of the accepted messages at most every
:data:`BATCH_S`; a thread of the show applies each batch to the table in one call.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import re
import selectors
import socket
import struct
import threading
import time
from dataclasses import dataclass, fields
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

import numpy as np
from pythonosc import osc_bundle, osc_message, osc_packet
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.parsing import osc_types

from fanfive.capture.errors import InputError

from .inputs import (
    HEAD,
    INTERACTION,
    LEAVE,
    LEFT_SHOULDER,
    RIGHT_HAND,
    RIGHT_SHOULDER,
    VALUES,
    InputBatch,
)
from .table import INTERACTION_KINDS, ParticipantsSample

if TYPE_CHECKING:
    from .live_table import LiveParticipants

DEFAULT_LISTEN_HOST = "127.0.0.1"
DEFAULT_LISTEN_PORT = 39600
ADDRESS_HEAD = "/fanfive/participant/head"
ADDRESS_RIGHT_HAND = "/fanfive/participant/right_hand"
ADDRESS_LEAVE = "/fanfive/participant/leave"
ADDRESS_LEFT_SHOULDER = "/fanfive/participant/left_shoulder"
ADDRESS_RIGHT_SHOULDER = "/fanfive/participant/right_shoulder"
ADDRESS_INTERACTION = "/fanfive/participant/interaction"
PARTICIPANT_ID = re.compile(r"[A-Za-z0-9_.\-]{1,64}", re.ASCII)
DEFAULT_MAX_ABS_M = 100.0
RECEIVE_BUFFER_BYTES = 4 << 20
"""Socket receive buffer asked for (the kernel may grant less: Linux's net.core.rmem_max), to
ride out bursts and the moments the show's tracking has the cores (about 4,000 datagrams)."""
MAX_PACKET_BYTES = 65535
BATCH_S = 0.02
"""Longest a received message waits in the listener's process before it goes to the show: the
show applies at most 50 batches a second (one per 30 fps frame or more often), and a message
reaches the table at most 20 ms later than if it were applied on arrival."""
LISTENER_NICE = 5
"""How much lower the listener process's CPU priority is than the show's (Unix nice levels):
on busy cores tracking goes first, and messages wait in the socket's buffer meanwhile."""
_KINDS = {
    ADDRESS_HEAD: HEAD,
    ADDRESS_RIGHT_HAND: RIGHT_HAND,
    ADDRESS_LEFT_SHOULDER: LEFT_SHOULDER,
    ADDRESS_RIGHT_SHOULDER: RIGHT_SHOULDER,
}
_PARTICIPANT_ID_BYTES = re.compile(PARTICIPANT_ID.pattern.encode(), re.ASCII)


def _padded(text: str) -> bytes:
    """An OSC string: its bytes, a NUL, then NULs to a multiple of four."""
    raw = text.encode() + b"\0"
    return raw + b"\0" * (-len(raw) % 4)


_FAST_HEADERS = {
    _padded(address) + _padded("," + "s" + "f" * n): (kind, struct.Struct(f">{n}f"))
    for address, kind in _KINDS.items()
    for n in ((3, 7) if kind == HEAD else (3,))
}
"""The start of a plain message of position floats (how senders send nearly every message),
by its bytes: address and type tags, and what follows the id."""


@dataclass
class ListenerStats:
    """Counts of what the listener received. Every ignored input lands in exactly one of the
    counters from ``not_osc`` on; :attr:`ignored` is their sum. The listener's process counts
    ``packets`` and the malformed (:data:`DECODE_COUNTERS`); the table decides the rest."""

    packets: int = 0
    accepted: int = 0
    joins: int = 0
    leaves: int = 0
    not_osc: int = 0
    parse_errors: int = 0
    empty: int = 0
    bad_address: int = 0
    bad_arguments: int = 0
    bad_id: int = 0
    out_of_range: int = 0
    rate_limited: int = 0
    table_full: int = 0
    unknown_leave: int = 0

    @property
    def ignored(self) -> int:
        names = [f.name for f in fields(self)]
        return sum(getattr(self, n) for n in names[names.index("not_osc") :])


DECODE_COUNTERS = (
    "packets",
    "not_osc",
    "parse_errors",
    "empty",
    "bad_address",
    "bad_arguments",
    "bad_id",
    "out_of_range",
)
OUTCOME_COUNTERS = ("accepted", "joins", "rate_limited", "table_full", "leaves", "unknown_leave")
"""The counter of each table outcome, by outcome code
(:data:`~fanfive.control.participants.live_table.OUTCOMES`; a join is also accepted)."""


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _encodes_exactly(dgram: bytes, args: list[object]) -> bool:
    """Whether re-encoding ``args`` with the message's own type tags gives back ``dgram``
    byte for byte. python-osc pads a truncated float with zeros (for senders that drop trailing
    zero bytes); fanfive refuses such a message rather than read a number that was not sent."""
    try:
        address, index = osc_types.get_string(dgram, 0)
        tags, _ = osc_types.get_string(dgram, index)
        if len(tags) != len(args) + 1:
            return False
        builder = OscMessageBuilder(address)
        for value, tag in zip(args, tags[1:], strict=True):
            builder.add_arg(value, tag)  # type: ignore[arg-type]
        return bytes(builder.build().dgram) == bytes(dgram)
    except Exception:  # any failure to re-encode means it was not a clean message
        return False


class _QuietPythonOsc(logging.Filter):
    """Drops python-osc's own per-datagram warnings about malformed input (the listener counts
    those instead, so a flood of bad packets cannot flood the log)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "pythonosc" not in record.pathname.replace("\\", "/").split("/")


class _Decoder:
    """The listener process's work: datagrams to the accepted updates of one batch (stamped on
    arrival) and the counts of the rest."""

    def __init__(self, max_abs_m: float) -> None:
        self.max_abs_m = max_abs_m
        self.counts = dict.fromkeys(DECODE_COUNTERS, 0)
        self.changed = False
        self._clear()

    def _clear(self) -> None:
        self._names: dict[str, int] = {}
        self._who: list[int] = []
        self._kind: list[int] = []
        self._t: list[float] = []
        self._values: list[list[float]] = []

    def packet(self, data: bytes, now: float) -> None:
        """One datagram received at ``now`` (seconds, ``time.monotonic``)."""
        self.changed = True
        self.counts["packets"] += 1
        if self._fast(data, now):
            return
        if not (
            osc_bundle.OscBundle.dgram_is_bundle(data)
            or osc_message.OscMessage.dgram_is_message(data)
        ):
            self.counts["not_osc"] += 1
            return
        try:
            messages = [
                (m.message.address, m.message.params, m.message.dgram)
                for m in osc_packet.OscPacket(data).messages
            ]
        except Exception:  # any undecodable input is counted, never raised
            self.counts["parse_errors"] += 1
            return
        if not messages:
            self.counts["empty"] += 1
            return
        for address, params, dgram in messages:
            refused = self._message(address, list(params), dgram, now)
            if refused is not None:
                self.counts[refused] += 1

    def _fast(self, data: bytes, now: float) -> bool:
        """Take ``data`` if it is a plain, valid message of position floats, without
        python-osc (7-8 us a message against 70 us through python-osc and
        :func:`_encodes_exactly`): the message :meth:`_message` would accept, with the same
        values; False for anything else, left to :meth:`_message`."""
        tags = data.find(b",", 1)
        if tags < 0:
            return False
        id_start = data.find(b"\0", tags) + 4 & ~3
        form = _FAST_HEADERS.get(data[:id_start])
        if form is None:
            return False
        kind, numbers = form
        id_end = data.find(b"\0", id_start)
        floats = id_end + 4 & ~3
        if (
            id_end < 0
            or len(data) - floats != numbers.size
            or data[id_end:floats].strip(b"\0")
            or not _PARTICIPANT_ID_BYTES.fullmatch(data, id_start, id_end)
        ):
            return False
        values = self._in_range(list(numbers.unpack_from(data, floats)))
        if values is None:
            return False
        self._add(kind, data[id_start:id_end].decode(), values, now)
        return True

    def _in_range(self, values: list[float]) -> list[float] | None:
        """A position (x, y, z metres) and optionally a quaternion, the quaternion normalised;
        None if a number is not finite, a coordinate beyond ``max_abs_m`` or the quaternion
        not a rotation."""
        if not all(map(math.isfinite, values)) or max(map(abs, values[:3])) > self.max_abs_m:
            return None
        if len(values) == 7:
            norm = math.sqrt(sum(v * v for v in values[3:]))
            if not 0.5 <= norm <= 2.0:  # not a rotation (a sender's unit quaternion is ~1)
                return None
            values[3:] = [v / norm for v in values[3:]]
        return values

    def batch(self) -> InputBatch | None:
        """The updates accepted since the last call (None if none)."""
        self.changed = False
        if not self._who:
            return None
        values = np.full((len(self._values), VALUES), np.nan)
        for row, v in zip(values, self._values, strict=True):
            row[: len(v)] = v
        who, kind, t = np.array(self._who), np.array(self._kind), np.array(self._t)
        batch = InputBatch(tuple(self._names), who, kind, t, values)
        self._clear()
        return batch

    def _add(self, kind: int, pid: str, values: list[float], now: float) -> None:
        self._who.append(self._names.setdefault(pid, len(self._names)))
        self._kind.append(kind)
        self._t.append(now)
        self._values.append(values)

    def _message(self, address: str, args: list[object], dgram: bytes, now: float) -> str | None:
        """Take one message; the counter it lands in if it is refused, else None."""
        if address == ADDRESS_LEAVE:
            if len(args) != 1 or not isinstance(args[0], str):
                return "bad_arguments"
            if not PARTICIPANT_ID.fullmatch(args[0]):
                return "bad_id"
            if not _encodes_exactly(dgram, args):
                return "parse_errors"
            self._add(LEAVE, args[0], [], now)
            return None
        if address == ADDRESS_INTERACTION:
            if len(args) != 2 or not all(isinstance(a, str) for a in args):
                return "bad_arguments"
            pid, kind_name = str(args[0]), str(args[1])
            if not PARTICIPANT_ID.fullmatch(pid):
                return "bad_id"
            if kind_name not in INTERACTION_KINDS:
                return "out_of_range"
            if not _encodes_exactly(dgram, args):
                return "parse_errors"
            self._add(INTERACTION, pid, [INTERACTION_KINDS.index(kind_name)], now)
            return None
        kind = _KINDS.get(address)
        if kind is None:
            return "bad_address"
        counts = (4, 8) if kind == HEAD else (4,)
        if (
            len(args) not in counts
            or not isinstance(args[0], str)
            or not all(map(_is_number, args[1:]))
        ):
            return "bad_arguments"
        pid = args[0]
        if not PARTICIPANT_ID.fullmatch(pid):
            return "bad_id"
        xyz = self._in_range([float(v) for v in args[1:]])  # type: ignore[arg-type]
        if xyz is None:
            return "out_of_range"
        if not _encodes_exactly(dgram, args):
            return "parse_errors"
        self._add(kind, pid, xyz, now)
        return None


def _listen(
    sock: socket.socket, to_show: Connection, from_show: Connection, max_abs_m: float
) -> None:
    """The listener's process: receive on ``sock`` until the show says stop (or goes away),
    sending ``(decode counts, batch or None)`` at most every :data:`BATCH_S` while anything
    came, and once more at the end."""
    logging.getLogger().addFilter(_QuietPythonOsc())
    try:
        os.nice(LISTENER_NICE)
    except (AttributeError, OSError):  # no nice levels here (Windows)
        pass
    decoder = _Decoder(max_abs_m)
    sock.setblocking(False)
    selector = selectors.DefaultSelector()
    selector.register(sock, selectors.EVENT_READ)
    selector.register(from_show, selectors.EVENT_READ)
    due = math.inf  # when what came must go to the show
    running = True
    while running:
        timeout = None if due == math.inf else max(0.0, due - time.monotonic())
        ready = {key.fileobj for key, _ in selector.select(timeout)}
        if from_show in ready:
            running = False
        now = time.monotonic()
        while sock in ready and now < due:  # until nothing waits, or the batch is due
            try:
                data = sock.recv(MAX_PACKET_BYTES)
            except BlockingIOError:
                break
            now = time.monotonic()
            decoder.packet(data, now)
            due = min(due, now + BATCH_S)
        if decoder.changed and (time.monotonic() >= due or not running):
            to_show.send((tuple(decoder.counts.values()), decoder.batch()))
            due = math.inf
    selector.close()
    sock.close()
    to_show.close()


class ParticipantsListener:
    """Receives participants over OSC into a :class:`LiveParticipants` (see the module
    docstring): a process of its own decodes, a thread here applies its batches.

    Args:
        host, port: where to listen; port 0 picks a free port (see :attr:`address`).
        table: the table to fill; a new default one if ``None``.
        max_abs_m: largest accepted |coordinate|, metres.
    """

    def __init__(
        self,
        host: str = DEFAULT_LISTEN_HOST,
        port: int = DEFAULT_LISTEN_PORT,
        table: LiveParticipants | None = None,
        max_abs_m: float = DEFAULT_MAX_ABS_M,
    ) -> None:
        if table is None:
            from .live_table import LiveParticipants

            table = LiveParticipants()
        self.table = table
        self.max_abs_m = max_abs_m
        self.stats = ListenerStats()
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            self._socket.bind((host, port))
        except OSError as exc:
            self._socket.close()
            raise InputError(f"--listen: cannot listen on {host}:{port} ({exc})") from None
        host, port = self._socket.getsockname()[:2]
        self._address = (str(host), int(port))
        self._process: multiprocessing.process.BaseProcess | None = None
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) actually bound."""
        return self._address

    def start(self) -> ParticipantsListener:
        """Start the listener's process and the thread applying its batches."""
        context = multiprocessing.get_context("spawn")
        from_listener, to_show = context.Pipe(duplex=False)
        from_show, self._to_listener = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_listen, args=(self._socket, to_show, from_show, self.max_abs_m),
            name="fanfive-participants", daemon=True,
        )  # fmt: skip
        self._process.start()
        self._socket.close()  # the listener's process has its own
        to_show.close()
        from_show.close()
        self._thread = threading.Thread(
            target=self._apply, args=(from_listener,), name="fanfive-participants", daemon=True
        )
        self._thread.start()
        return self

    @property
    def pid(self) -> int | None:
        """The listener's process (None before :meth:`start`), for its CPU time."""
        return None if self._process is None else self._process.pid

    @property
    def running(self) -> bool:
        return (
            self._process is not None
            and self._process.is_alive()
            and self._thread is not None
            and self._thread.is_alive()
        )

    def snapshot(self, now: float | None = None) -> ParticipantsSample:
        """The complete participants present now (or at ``now``, seconds on
        ``time.monotonic``); see :meth:`LiveParticipants.snapshot`."""
        return self.table.snapshot(time.monotonic() if now is None else now)

    def close(self) -> None:
        """Stop the listener's process (its last batch applied) and release the port."""
        if self._process is None:
            self._socket.close()
            return
        try:
            self._to_listener.send("stop")
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout=10)
        self._process.join(timeout=10)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self._to_listener.close()
        self._process = self._thread = None

    def __enter__(self) -> ParticipantsListener:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _apply(self, from_listener: Connection) -> None:
        """The show's side: each batch into the table, then the counts (so that once a count
        shows a packet, its messages are in the table)."""
        stats = self.stats
        while True:
            try:
                counts, batch = from_listener.recv()
            except (EOFError, OSError):
                break
            if batch is not None:
                outcomes = np.bincount(self.table.apply(batch), minlength=len(OUTCOME_COUNTERS))
                outcomes = outcomes.tolist()
                for name, n in zip(OUTCOME_COUNTERS, outcomes, strict=True):
                    setattr(stats, name, getattr(stats, name) + n)
                stats.accepted += outcomes[1]  # a join is accepted too
            for name, n in zip(DECODE_COUNTERS, counts, strict=True):
                setattr(stats, name, n)
        from_listener.close()
