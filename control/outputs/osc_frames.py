"""OSC over UDP for every fanfive output: messages encoded with python-osc, one frame of them
sent as size-limited bundles, at a capped rate, never raising on a network error.

A *frame* is the list of OSC messages one pipeline step produces (one VMC pose, one set of
VRChat trackers). :class:`OscFrameSender` sends it as OSC bundles with the time tag
"immediately" (OSC 1.0; a VMC Marionette or VRChat applies it on arrival). Every datagram is a
bundle; a frame too large for one datagram of ``max_packet_bytes`` is split into several
bundles at message boundaries, in order.

Packet size: :data:`DEFAULT_MAX_PACKET_BYTES` = 1400 bytes of UDP payload, so that a datagram
fits one Ethernet frame (MTU 1500 minus the IPv4/IPv6 and UDP headers) and is never fragmented:
a lost datagram then costs only the messages in it, not the whole frame. A 55-bone VMC pose
(about 4.5 kB) goes out as 4 bundles.

Rate: ``rate_hz`` caps frames per second on the frames' own timestamps (seconds, any clock),
so a replay sends exactly what the live run sent. A frame is sent when its time has reached the
schedule minus a fifth of a period (so a jittery 60 fps source still yields 60 Hz at a 60 Hz
cap); the schedule then advances one period, so the long-run rate never exceeds ``rate_hz``.

Network errors (no route, buffer full, port unreachable) are counted in
:attr:`SenderStats.send_errors` and logged once per sender; a live show never stops for them.

Message encoding: python-osc's ``OscMessageBuilder`` builds each distinct address and leading
arguments once; the float32 arguments of every message are then written by numpy in one step
(OSC floats are big-endian IEEE 754 single precision), so a frame of many messages costs one
array conversion plus a byte join.
"""

from __future__ import annotations

import logging
import math
import socket
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from fanfive.capture.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_MAX_PACKET_BYTES = 1400
"""UDP payload limit per datagram: one unfragmented Ethernet frame (MTU 1500)."""

Arg = str | int | float
"""A leading OSC argument: ``str`` -> 's', ``int`` -> 'i', ``float`` -> 'f'."""

_BUNDLE_HEADER = OscBundleBuilder(IMMEDIATELY).build().dgram
_SIZE = struct.Struct(">i")


def osc_message(address: str, *args: Arg) -> bytes:
    """One OSC message, typed by Python type (``str`` 's', ``int`` 'i', ``float`` 'f')."""
    builder = OscMessageBuilder(address)
    for a in args:
        builder.add_arg(a, _type_of(a))
    return bytes(builder.build().dgram)


def _type_of(a: Arg) -> str:
    if isinstance(a, str):
        return OscMessageBuilder.ARG_TYPE_STRING
    if isinstance(a, bool) or not isinstance(a, (int, float)):
        raise TypeError(f"unsupported OSC argument {a!r}")
    return (
        OscMessageBuilder.ARG_TYPE_INT if isinstance(a, int) else OscMessageBuilder.ARG_TYPE_FLOAT
    )


class MessageTemplates:
    """Encodes messages made of an address, fixed leading arguments, then K float32 values.

    The bytes before the floats are built once per distinct (address, leading arguments) by
    python-osc and kept (at most ``max_entries``; the cache is cleared when it is full, so a
    stream of ever-new participant ids cannot grow it without bound).
    """

    def __init__(self, max_entries: int = 4096) -> None:
        self.max_entries = max_entries
        self._prefix: dict[tuple[str, tuple[Arg, ...], int], bytes] = {}

    def encode(
        self, keys: Sequence[tuple[str, tuple[Arg, ...]]], values: np.ndarray
    ) -> list[bytes]:
        """Messages ``keys[i]`` followed by the floats ``values[i]``.

        Args:
            keys: M (address, leading arguments) pairs.
            values: (M, K) numbers, sent as float32.
        """
        vals = np.ascontiguousarray(values, dtype=">f4")
        if vals.ndim != 2 or vals.shape[0] != len(keys):
            raise ValueError(f"values must be ({len(keys)}, K), got {vals.shape}")
        k = vals.shape[1]
        raw = vals.tobytes()
        row = 4 * k
        out = []
        for i, (address, lead) in enumerate(keys):
            out.append(self._prefix_of(address, lead, k) + raw[i * row : (i + 1) * row])
        return out

    def _prefix_of(self, address: str, lead: tuple[Arg, ...], k: int) -> bytes:
        key = (address, lead, k)
        prefix = self._prefix.get(key)
        if prefix is None:
            if len(self._prefix) >= self.max_entries:
                self._prefix.clear()
            full = osc_message(address, *lead, *([0.0] * k))
            prefix = full[: len(full) - 4 * k]
            self._prefix[key] = prefix
        return prefix


def pack_bundles(messages: Sequence[bytes], max_bytes: int) -> list[bytes]:
    """OSC bundles (time tag "immediately") holding ``messages`` in order, each at most
    ``max_bytes`` long unless a single message alone is longer (it then has its own bundle)."""
    bundles: list[bytes] = []
    parts: list[bytes] = [_BUNDLE_HEADER]
    size = len(_BUNDLE_HEADER)
    for m in messages:
        element = 4 + len(m)
        if size + element > max_bytes and len(parts) > 1:
            bundles.append(b"".join(parts))
            parts, size = [_BUNDLE_HEADER], len(_BUNDLE_HEADER)
        parts.append(_SIZE.pack(len(m)))
        parts.append(m)
        size += element
    if len(parts) > 1:
        bundles.append(b"".join(parts))
    return bundles


@dataclass
class SenderStats:
    """What a sender did: frames sent and skipped by the rate cap, datagrams, bytes, errors."""

    frames_sent: int = 0
    frames_skipped: int = 0
    datagrams_sent: int = 0
    bytes_sent: int = 0
    send_errors: int = 0


class FrameRate:
    """The rate cap on frame timestamps (see the module docstring); ``None`` sends every frame."""

    def __init__(self, rate_hz: float | None) -> None:
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"rate must be a positive number of Hz, got {rate_hz}")
        self.period = 0.0 if rate_hz is None else 1.0 / rate_hz
        self.reset()

    def reset(self) -> None:
        self._next: float | None = None

    def take(self, t: float) -> bool:
        """True if a frame at time ``t`` (seconds) is due; the schedule then advances."""
        if self._next is not None and t < self._next - 0.2 * self.period:
            return False
        if self._next is None or t > self._next + self.period:
            self._next = t + self.period
        else:
            self._next += self.period
        return True


class OscFrameSender:
    """Sends frames of OSC messages to one UDP endpoint (see the module docstring).

    Args:
        host, port: the receiver; the host is resolved once here (an unknown host is an
            :class:`InputError` naming ``label``).
        rate_hz: frame rate cap on frame timestamps; ``None`` sends every frame.
        max_packet_bytes: UDP payload limit per datagram.
        label: names the output in errors and logs (``"--vmc"``).

    Set :attr:`bundled` to False to send each message as its own datagram instead, for a
    receiver that does not read bundles.
    """

    def __init__(
        self,
        host: str,
        port: int,
        rate_hz: float | None = None,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
        label: str = "osc",
    ) -> None:
        if max_packet_bytes < 64:
            raise InputError(f"{label}: max packet size must be at least 64 bytes")
        try:
            family, _, _, _, sockaddr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except (socket.gaierror, UnicodeError) as exc:
            raise InputError(f"{label}: cannot resolve host {host!r} ({exc})") from None
        self.label = label
        self.address = (host, port)
        self.max_packet_bytes = max_packet_bytes
        self.bundled = True
        self.rate = FrameRate(rate_hz)
        self.stats = SenderStats()
        self._sockaddr = sockaddr
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._logged_error = False

    def due(self, t: float) -> bool:
        """Whether a frame at ``t`` passes the rate cap; a skipped frame is counted. Callers
        that build costly messages ask this first and then call :meth:`send_due`."""
        if self.rate.take(t):
            return True
        self.stats.frames_skipped += 1
        return False

    def send_due(self, messages: Sequence[bytes]) -> None:
        """Send a frame that :meth:`due` admitted, as bundles; errors are counted, not raised."""
        self.stats.frames_sent += 1
        datagrams = pack_bundles(messages, self.max_packet_bytes) if self.bundled else messages
        for dgram in datagrams:
            try:
                self._sock.sendto(dgram, self._sockaddr)
            except OSError as exc:
                self.stats.send_errors += 1
                if not self._logged_error:
                    self._logged_error = True
                    log.warning(
                        "%s: sending to %s:%d failed (%s); counting further errors",
                        self.label,
                        *self.address,
                        exc,
                    )
                continue
            self.stats.datagrams_sent += 1
            self.stats.bytes_sent += len(dgram)

    def send_frame(self, t: float, messages: Sequence[bytes]) -> bool:
        """Send ``messages`` as the frame at time ``t`` if the rate cap admits it."""
        if not self.due(t):
            return False
        self.send_due(messages)
        return True

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> OscFrameSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


DEFAULT_HOST = "127.0.0.1"
DEFAULT_RATE_HZ = 60.0


class OscOutput:
    """Base of fanfive's OSC outputs (VMC, VRChat trackers, VMT, avatar copies): one
    :class:`OscFrameSender` to the receiver plus the message templates. A subclass names its
    ``label`` (the command-line option) and ``default_port``, and adds its ``send``.

    Args:
        host, port: the receiver; ``port`` ``None`` means the output's ``default_port``.
        rate_hz: frame cap on frame timestamps, Hz (``None``: every frame).
        max_packet_bytes: UDP payload limit per datagram.
    """

    label = "osc"
    default_port = 0

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int | None = None,
        rate_hz: float | None = DEFAULT_RATE_HZ,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
    ) -> None:
        port = self.default_port if port is None else port
        self.sender = OscFrameSender(host, port, rate_hz, max_packet_bytes, label=self.label)
        self._templates = MessageTemplates()

    @property
    def stats(self) -> SenderStats:
        """What was sent (for the live status line)."""
        return self.sender.stats

    def close(self) -> None:
        self.sender.close()

    def __enter__(self) -> OscOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


Pose = tuple[ArrayLike, ArrayLike]
"""One pose: position (3,) metres and rotation quaternion (4,) (x, y, z, w), world frame."""


def stack_poses(poses: Mapping[str, Pose], what: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, (K, 3) positions and (K, 4) rotations of a mapping ``name -> (position, rotation)``;
    a wrong shape is an :class:`InputError` naming ``what`` and the entry."""
    items = list(poses.items())
    names = [str(n) for n, _ in items]
    p = np.full((len(items), 3), np.nan)
    q = np.full((len(items), 4), np.nan)
    for i, (name, pose) in enumerate(items):
        try:
            position, rotation = pose
            p[i] = np.asarray(position, dtype=float).reshape(3)
            q[i] = np.asarray(rotation, dtype=float).reshape(4)
        except (TypeError, ValueError):
            raise InputError(f"{what}[{name!r}] must be (position (3,), rotation (4,))") from None
    return names, p, q


def pose_fields(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(K, 7) ``p.x, p.y, p.z, q.x, q.y, q.z, q.w`` of world-frame poses, for a receiver in
    Unity's frame (y up, left-handed, metres): the numbers are the world frame's own, with each
    quaternion normalised and its sign chosen so that w >= 0. Rows with a NaN stay NaN."""
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    q = np.asarray(rotations, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(q[:, 3:4] < 0, -q, q)
    return np.concatenate([p, q], axis=1)


def seen_rows(fields: np.ndarray) -> np.ndarray:
    """(K,) bool: rows whose every value is finite (a point not seen has NaN)."""
    return np.all(np.isfinite(fields), axis=1)
