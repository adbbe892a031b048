"""viser's websocket protocol, as a client without a browser speaks it (for ``fanfive bench
web`` and the tests that read what a tab was sent).

Server to client, one websocket binary message per window of messages: 8 bytes of the msgpack
payload's size, 8 bytes of its zstd-compressed size, the compressed msgpack
(``{"messages": [...], "timestampSec": ..., "binaryBufferLengths": [...]}``), then the numpy
buffers each message refers to, uncompressed, each 8-byte aligned. The tab paces what it
receives by ``timestampSec`` (seconds on the server's ``time.perf_counter``). Client to server: one
msgpack message per websocket message; viser counts a client as connected once its first
``ViewerCameraMessage`` has arrived.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
import zstandard

SUBPROTOCOL_PREFIX = "viser-v"
_ALIGN = 8


def subprotocol() -> str:
    """The websocket subprotocol the installed viser speaks (``viser-v<version>``)."""
    import viser

    return SUBPROTOCOL_PREFIX + viser.__version__


@dataclass(frozen=True)
class Window:
    """One decoded server message: its viser messages (dicts with a ``"type"``) and the raw
    buffers they refer to, in order."""

    messages: list[dict[str, Any]]
    buffers: list[bytes]

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [m for m in self.messages if m.get("type") == kind]


def decode(raw: bytes) -> Window:
    """A server websocket message as a :class:`Window`."""
    size, compressed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], size)
    payload = msgspec.msgpack.decode(inner)
    buffers, at = [], 16 + compressed
    for length in payload.get("binaryBufferLengths", ()):
        at += -at % _ALIGN
        buffers.append(bytes(raw[at : at + length]))
        at += length
    return Window(list(payload["messages"]), buffers)


def encode(
    messages: list[dict[str, Any]],
    buffers: list[np.ndarray],
    timestamp: float,
    compressor: zstandard.ZstdCompressor,
) -> bytes:
    """A server websocket message of ``messages`` (viser's serialised form, binary props as
    placeholders indexing ``buffers``, arrays of any layout) sent at ``timestamp``;
    ``compressor`` is one thread's own (zstd's are not safe to share between threads)."""
    buffers = [np.ascontiguousarray(b) for b in buffers]
    lengths = [b.nbytes for b in buffers]
    inner = msgspec.msgpack.encode(
        {"messages": messages, "timestampSec": timestamp, "binaryBufferLengths": lengths}
    )
    compressed = compressor.compress(inner)
    parts: list[Any] = [len(inner).to_bytes(8, "little"), len(compressed).to_bytes(8, "little")]
    parts.append(compressed)
    at = 16 + len(compressed)
    for b in buffers:
        pad = -at % _ALIGN
        parts.append(bytes(pad))
        parts.append(b.data)
        at += pad + b.nbytes
    return b"".join(parts)


def markdown_text(message: dict[str, Any]) -> str:
    """The text a viser message gives a markdown element: in its creation's props, or (viser
    sends some as an empty element, then the text) in an update; empty for any other message."""
    for part in ("props", "updates"):
        text = (message.get(part) or {}).get("_markdown")
        if text:
            return str(text)
    return ""


def given_id(message: dict[str, Any]) -> str | None:
    """The participant id a page's message tells its tab ("You are web-N." in its text), or
    None."""
    found = re.search(r"You are (web-\d+)", markdown_text(message))
    return found[1] if found else None


def camera_message(position: tuple[float, float, float] = (0.0, 1.6, 3.0)) -> bytes:
    """A client's camera report (three.js frame, looking at the origin), which also joins it."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": (1.0, 0.0, 0.0, 0.0),
            "position": position,
            "fov": 1.0,
            "near": 0.01,
            "far": 1000.0,
            "image_height": 480,
            "image_width": 640,
            "look_at": (0.0, 0.0, 0.0),
            "up_direction": (0.0, 1.0, 0.0),
        }
    )
