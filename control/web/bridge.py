"""The show's side of the browser participants: starts the page's process, feeds what the tabs
send into the participant table, and sends each tab's copy back.

:class:`WebParticipants` is a participant transport beside the OSC listener and the simulated
crowd: it writes into the same :class:`~fanfive.control.participants.osc.LiveParticipants` table
(so browser participants are rate-limited, timed out, recorded and replayed exactly as OSC
ones), and it is an output of the live loop (``send(result)`` each processed frame). Nothing it
does waits on the page: frames go through a one-slot mailbox to a sender thread (a newer frame
replaces one not yet sent), and the tabs' inputs arrive on a reader thread.
"""

from __future__ import annotations

import ipaddress
import logging
import multiprocessing
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.osc import HEAD, RIGHT_HAND, LiveParticipants

from .body import copy_joints
from .page import serve

WEB_PREFIX = "web-"
"""Ids the page gives its participants; OSC ids with it are the page's to give (the listener
refuses none today, so the page's numbering starts where no OSC sender would guess it)."""
DEFAULT_WEB_PORT = 8080
START_TIMEOUT_S = 60.0
"""How long the page's process may take to start (importing viser, binding the port)."""

log = logging.getLogger(__name__)


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


class WebParticipants:
    """Browser participants of a live show (see the module docstring).

    Args:
        table: the participant table they join (shared with an OSC listener, if any).
        host, port: where the page is served; port 0 picks a free one (:attr:`port`).
        max_participants: tabs that may join at once; later ones are told the show is full.
        clock: the session clock the table's times are on.
    """

    def __init__(
        self,
        table: LiveParticipants,
        host: str = "127.0.0.1",
        port: int = DEFAULT_WEB_PORT,
        max_participants: int = 64,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.table, self.clock = table, clock
        self.contacts: dict[str, int] = {}
        context = multiprocessing.get_context("spawn")
        self._to_page, page_inbox = context.Pipe(duplex=False)[::-1]
        from_page, page_outbox = context.Pipe(duplex=False)
        self._from_page = from_page
        self._process = context.Process(
            target=serve,
            args=(page_inbox, page_outbox, host, port, max_participants),
            name="fanfive-web",
            daemon=True,
        )
        self._process.start()
        page_inbox.close()
        page_outbox.close()
        if not from_page.poll(START_TIMEOUT_S):
            self._process.kill()
            raise InputError(f"--web {host}:{port}: the page did not start")
        kind, value = from_page.recv()
        if kind == "error":
            self._process.join(timeout=5)
            raise InputError(value)
        self.host, self.port = host, int(value)
        if not is_loopback(host):
            log.warning("--web %s: the page is reachable from other machines", host)
        self._mailbox: tuple[Any, ...] | None = None
        self._mail = threading.Condition()
        self._closed = False
        self._reader = threading.Thread(target=self._read, name="web-in", daemon=True)
        self._sender = threading.Thread(target=self._send_frames, name="web-out", daemon=True)
        self._reader.start()
        self._sender.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    # ---- participants in --------------------------------------------------------------------
    def _read(self) -> None:
        while True:
            try:
                message = self._from_page.recv()
            except (EOFError, OSError):
                return
            now = self.clock()
            if message[0] == "inputs":
                for pid, head, hand in message[1]:
                    self.table.update(HEAD, pid, head, now)
                    self.table.update(RIGHT_HAND, pid, hand, now)
            elif message[0] == "leave":
                self.table.leave(message[1])

    # ---- copies out (an output of the live loop) ---------------------------------------------
    def send(self, result: Any) -> None:
        """Queue this frame's copies of the browser participants for their tabs."""
        copies = result.copies
        if copies is None or not len(copies):
            return
        if result.events is not None:
            for pid in result.events.participant:
                self.contacts[pid] = self.contacts.get(pid, 0) + 1
        ids = np.array(copies.ids, dtype=str)
        rows = np.flatnonzero(np.char.startswith(ids, WEB_PREFIX))
        if not len(rows):
            return
        joints = copy_joints(copies, rows).astype(np.float32)
        mine = tuple(ids[rows].tolist())
        contacts = np.array([self.contacts.get(pid, 0) for pid in mine])
        with self._mail:
            self._mailbox = ("frame", result.t, mine, joints, contacts)
            self._mail.notify()

    def _send_frames(self) -> None:
        while True:
            with self._mail:
                self._mail.wait_for(lambda: self._mailbox is not None or self._closed)
                if self._closed:
                    return
                message, self._mailbox = self._mailbox, None
            try:
                self._to_page.send(message)
            except OSError:
                return

    def close(self) -> None:
        with self._mail:
            self._closed = True
            self._mail.notify()
        self._sender.join(timeout=5)
        try:
            self._to_page.send(("stop",))
        except OSError:
            pass
        self._process.join(timeout=10)
        if self._process.is_alive():
            self._process.kill()
        self._to_page.close()
        self._from_page.close()
