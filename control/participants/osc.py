"""Participants in: an OSC listener taking each participant's head and right hand, and the
thread-safe participant table the per-frame loop reads.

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

Life of a participant: it joins with its first accepted message; it leaves on
``/fanfive/participant/leave`` or when no message of it was accepted for ``timeout_s`` (2 s).
The per-frame loop reads :meth:`ParticipantsListener.snapshot`, a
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
"""

from __future__ import annotations

import logging
import math
import re
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import numpy as np
from pythonosc import dispatcher, osc_packet, osc_server
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.parsing import osc_types

from fanfive.capture.errors import InputError

from .table import INTERACTION_KINDS, ParticipantsSample

DEFAULT_LISTEN_HOST = "127.0.0.1"
DEFAULT_LISTEN_PORT = 39600
ADDRESS_HEAD = "/fanfive/participant/head"
ADDRESS_RIGHT_HAND = "/fanfive/participant/right_hand"
ADDRESS_LEAVE = "/fanfive/participant/leave"
ADDRESS_LEFT_SHOULDER = "/fanfive/participant/left_shoulder"
ADDRESS_RIGHT_SHOULDER = "/fanfive/participant/right_shoulder"
ADDRESS_INTERACTION = "/fanfive/participant/interaction"
PARTICIPANT_ID = re.compile(r"[A-Za-z0-9_.\-]{1,64}", re.ASCII)
DEFAULT_MAX_PARTICIPANTS = 64
DEFAULT_MAX_RATE_HZ = 240.0
DEFAULT_TIMEOUT_S = 2.0
DEFAULT_MAX_ABS_M = 100.0
BURST_S = 0.25
RECEIVE_BUFFER_BYTES = 1 << 20
"""Socket receive buffer asked for (the kernel may grant less), to ride out bursts."""
HEAD, RIGHT_HAND, LEFT_SHOULDER, RIGHT_SHOULDER, INTERACTION = 0, 1, 2, 3, 4
KIND_NAMES = ("head", "right_hand", "left_shoulder", "right_shoulder", "interaction")
"""What each kind of message carries, by kind index (as the recording names it)."""
_KINDS = {
    ADDRESS_HEAD: HEAD,
    ADDRESS_RIGHT_HAND: RIGHT_HAND,
    ADDRESS_LEFT_SHOULDER: LEFT_SHOULDER,
    ADDRESS_RIGHT_SHOULDER: RIGHT_SHOULDER,
}
_POINTS = 4  # head, right hand, left and right shoulder
_SHOULDERS = (LEFT_SHOULDER, RIGHT_SHOULDER)


@dataclass
class ListenerStats:
    """Counts of what the listener received. Every ignored input lands in exactly one of the
    counters from ``not_osc`` on; :attr:`ignored` is their sum."""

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


class LiveParticipants:
    """Participants' latest head and right-hand positions, bounded and thread-safe.

    State is one array per quantity over ``max_participants`` slots. Times are seconds on one
    clock, given by the caller. :attr:`timed_out` counts participants removed for silence.
    """

    def __init__(
        self,
        max_participants: int = DEFAULT_MAX_PARTICIPANTS,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
    ) -> None:
        if max_participants < 1 or not timeout_s > 0 or not max_rate_hz > 0:
            raise InputError("participants: max, timeout and rate must be positive")
        self.max_participants = max_participants
        self.timeout_s = timeout_s
        self.max_rate_hz = max_rate_hz
        self.burst = max(1.0, max_rate_hz * BURST_S)
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        """Forget every participant."""
        m = self.max_participants
        with self._lock:
            self._ids: list[str | None] = [None] * m
            self._slot: dict[str, int] = {}
            self._points = np.full((m, _POINTS, 3), np.nan)
            self._head_rotation = np.full((m, 4), np.nan)
            self._interaction = np.full(m, -1, dtype=np.int8)
            self._last = np.full(m, np.inf)
            self._tokens = np.zeros(m)
            self._refill_t = np.zeros(m)
            self._join_seq = np.zeros(m, dtype=np.int64)
            self._seq = 0
            self._last_ids: tuple[str, ...] = ()
            self.timed_out = 0

    def update(self, kind: int, pid: str, xyz: Sequence[float], now: float) -> str:
        """Record ``kind`` (:data:`HEAD`, :data:`RIGHT_HAND`, :data:`LEFT_SHOULDER`,
        :data:`RIGHT_SHOULDER`: x, y, z metres, the head optionally followed by a unit
        quaternion x, y, z, w; :data:`INTERACTION`: one index into
        :data:`~fanfive.control.participants.table.INTERACTION_KINDS`) of participant ``pid``
        at time ``now``. Returns ``"accepted"``, ``"joined"``, ``"rate_limited"`` or
        ``"table_full"``."""
        with self._lock:
            self._expire(now)
            slot = self._slot.get(pid)
            outcome = "accepted"
            if slot is None:
                free = [i for i, v in enumerate(self._ids) if v is None]
                if not free:
                    return "table_full"
                slot = free[0]
                self._ids[slot] = pid
                self._slot[pid] = slot
                self._points[slot] = np.nan
                self._head_rotation[slot] = np.nan
                self._interaction[slot] = -1
                self._tokens[slot] = self.burst
                self._refill_t[slot] = now
                self._seq += 1
                self._join_seq[slot] = self._seq
                outcome = "joined"
            tokens = min(
                self.burst, self._tokens[slot] + (now - self._refill_t[slot]) * self.max_rate_hz
            )
            self._refill_t[slot] = now
            if tokens < 1.0:
                self._tokens[slot] = tokens
                return "rate_limited"
            self._tokens[slot] = tokens - 1.0
            if kind == INTERACTION:
                self._interaction[slot] = int(xyz[0])
            else:
                self._points[slot, kind] = xyz[:3]
                if kind == HEAD:
                    self._head_rotation[slot] = xyz[3:] if len(xyz) == 7 else np.nan
            self._last[slot] = now
            return outcome

    def leave(self, pid: str) -> bool:
        """Remove ``pid``; False if it was not present."""
        with self._lock:
            slot = self._slot.pop(pid, None)
            if slot is None:
                return False
            self._free(slot)
            return True

    def expire(self, now: float) -> int:
        """Remove participants silent for more than ``timeout_s``; returns how many."""
        with self._lock:
            return self._expire(now)

    def snapshot(self, now: float) -> ParticipantsSample:
        """The participants present at ``now`` whose head and right hand have both arrived, in
        the order they joined (after removing those timed out)."""
        with self._lock:
            self._expire(now)
            complete = np.all(np.isfinite(self._points[:, [HEAD, RIGHT_HAND]]), axis=(1, 2))
            slots = np.flatnonzero(complete)
            slots = slots[np.argsort(self._join_seq[slots], kind="stable")]
            ids = tuple(str(self._ids[i]) for i in slots)
            if ids == self._last_ids:
                ids = self._last_ids
            self._last_ids = ids
            p = self._points[slots]
            rotation = self._head_rotation[slots]
            codes = self._interaction[slots]
            shoulders = [p[:, k] if np.isfinite(p[:, k]).any() else None for k in _SHOULDERS]
            return ParticipantsSample(
                now,
                ids,
                p[:, HEAD],
                p[:, RIGHT_HAND],
                head_rotation=rotation if np.isfinite(rotation).any() else None,
                left_shoulder=shoulders[0],
                right_shoulder=shoulders[1],
                interaction=codes if np.any(codes >= 0) else None,
            )

    def present(self) -> int:
        """How many participants are in the table (complete or not)."""
        with self._lock:
            return len(self._slot)

    def _expire(self, now: float) -> int:
        gone = 0
        for slot in np.flatnonzero(now - self._last > self.timeout_s).tolist():
            pid = self._ids[slot]
            if pid is not None:
                del self._slot[pid]
                gone += 1
            self._free(slot)
        self.timed_out += gone
        return gone

    def _free(self, slot: int) -> None:
        self._ids[slot] = None
        self._points[slot] = np.nan
        self._head_rotation[slot] = np.nan
        self._interaction[slot] = -1
        self._last[slot] = np.inf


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


class ParticipantsListener:
    """Receives participants over OSC into a :class:`LiveParticipants` (see the module
    docstring), on a background thread.

    Args:
        host, port: where to listen; port 0 picks a free port (see :attr:`address`).
        table: the table to fill; a new default one if ``None``.
        max_abs_m: largest accepted |coordinate|, metres.
        clock: seconds, the time stamped on each message and used by :meth:`snapshot`.
    """

    def __init__(
        self,
        host: str = DEFAULT_LISTEN_HOST,
        port: int = DEFAULT_LISTEN_PORT,
        table: LiveParticipants | None = None,
        max_abs_m: float = DEFAULT_MAX_ABS_M,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.table = LiveParticipants() if table is None else table
        self.max_abs_m = max_abs_m
        self.clock = clock
        self.stats = ListenerStats()
        root = logging.getLogger()
        if not any(isinstance(f, _QuietPythonOsc) for f in root.filters):
            root.addFilter(_QuietPythonOsc())
        disp = _Dispatcher(self._on_packet)
        try:
            self._server = _Server((host, port), disp, self._on_not_osc)
        except OSError as exc:
            raise InputError(f"--listen: cannot listen on {host}:{port} ({exc})") from None
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) actually bound."""
        host, port = self._server.server_address[:2]
        return str(host), int(port)

    def start(self) -> ParticipantsListener:
        """Start receiving on a daemon thread."""
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
            name="fanfive-participants", daemon=True,
        )  # fmt: skip
        self._thread.start()
        return self

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def snapshot(self, now: float | None = None) -> ParticipantsSample:
        """The complete participants present now (or at ``now``, seconds on :attr:`clock`);
        see :meth:`LiveParticipants.snapshot`."""
        return self.table.snapshot(self.clock() if now is None else now)

    def close(self) -> None:
        """Stop the thread and release the port."""
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join()
            self._thread = None
        self._server.server_close()

    def __enter__(self) -> ParticipantsListener:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _on_not_osc(self) -> None:
        self.stats.packets += 1
        self.stats.not_osc += 1

    def _on_packet(self, data: bytes) -> None:
        self.stats.packets += 1
        try:
            messages = [
                (m.message.address, m.message.params, m.message.dgram)
                for m in osc_packet.OscPacket(data).messages
            ]
        except Exception:  # any undecodable input is counted, never raised
            self.stats.parse_errors += 1
            return
        if not messages:
            self.stats.empty += 1
            return
        now = self.clock()
        for address, params, dgram in messages:
            counter = self._on_message(address, list(params), dgram, now)
            setattr(self.stats, counter, getattr(self.stats, counter) + 1)

    def _on_message(self, address: str, args: list[object], dgram: bytes, now: float) -> str:
        """Apply one message; returns the name of the stats counter it lands in."""
        if address == ADDRESS_LEAVE:
            if len(args) != 1 or not isinstance(args[0], str):
                return "bad_arguments"
            if not PARTICIPANT_ID.fullmatch(args[0]):
                return "bad_id"
            if not _encodes_exactly(dgram, args):
                return "parse_errors"
            return "leaves" if self.table.leave(args[0]) else "unknown_leave"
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
            return self._apply(INTERACTION, pid, [INTERACTION_KINDS.index(kind_name)], now)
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
        xyz = [float(v) for v in args[1:]]  # type: ignore[arg-type]
        if not all(math.isfinite(v) for v in xyz) or max(map(abs, xyz[:3])) > self.max_abs_m:
            return "out_of_range"
        if len(xyz) == 7:
            norm = math.sqrt(sum(v * v for v in xyz[3:]))
            if not 0.5 <= norm <= 2.0:  # not a rotation (a sender's unit quaternion is ~1)
                return "out_of_range"
            xyz[3:] = [v / norm for v in xyz[3:]]
        if not _encodes_exactly(dgram, args):
            return "parse_errors"
        return self._apply(kind, pid, xyz, now)

    def _apply(self, kind: int, pid: str, values: list[float], now: float) -> str:
        outcome = self.table.update(kind, pid, values, now)
        if outcome == "joined":
            self.stats.joins += 1
        return "accepted" if outcome in ("accepted", "joined") else outcome


class _Dispatcher(dispatcher.Dispatcher):
    """Hands every datagram to the listener, which parses and dispatches it itself."""

    def __init__(self, on_packet: Callable[[bytes], None]) -> None:
        super().__init__(strict_timing=False)
        self._on_packet = on_packet

    def call_handlers_for_packet(self, data: bytes, client_address: tuple[str, int]) -> list:
        self._on_packet(data)
        return []


class _Server(osc_server.BlockingOSCUDPServer):
    """python-osc's UDP server, counting the datagrams it drops as not OSC."""

    max_packet_size = 65535

    def __init__(
        self, address: tuple[str, int], disp: dispatcher.Dispatcher, on_not_osc: Callable[[], None]
    ) -> None:
        super().__init__(address, disp)
        self._on_not_osc = on_not_osc
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)

    def verify_request(self, request, client_address) -> bool:  # type: ignore[no-untyped-def,unused-ignore]
        if super().verify_request(request, client_address):
            return True
        self._on_not_osc()
        return False
