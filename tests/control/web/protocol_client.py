"""A participant's tab as a bare protocol client for the page tests: connect and join (the
first camera report), then wait for what the page sends it."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

from websockets.sync.client import ClientConnection, connect

from fanfive.control.web.wire import camera_message, decode, subprotocol

T = TypeVar("T")


def joining(port: int) -> ClientConnection:
    """A websocket to the page on ``port`` that has sent its first camera report (and so joins)."""
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[subprotocol()])
    ws.send(camera_message())
    return ws


def first(ws: ClientConnection, pick: Callable[[dict[str, Any]], T | None], what: str) -> T:
    """The first non-empty ``pick`` of a viser message the page sends within 30 s; an
    AssertionError naming ``what`` if none comes."""
    end = time.monotonic() + 30
    while time.monotonic() < end:
        try:
            raw = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        for m in decode(raw).messages if isinstance(raw, bytes) else ():
            if found := pick(m):
                return found
    raise AssertionError(f"the page never sent {what}")
