"""The show's side of the browser participants: starts the page's process, feeds what the tabs
send into the participant table, and sends each tab's copy back.

:class:`WebParticipants` is a participant transport beside the OSC listener and the simulated
crowd: it writes into the same :class:`~fanfive.control.participants.osc.LiveParticipants` table
(so browser participants are rate-limited, timed out, recorded and replayed exactly as OSC
ones), and it is an output of the live loop (``send(result)`` each processed frame). Nothing it
does waits on the page: frames go through a one-slot mailbox to a sender thread (a newer frame
replaces one not yet sent), and the tabs' inputs arrive on a reader thread. The sender thread
also makes the stage view's camera image (:mod:`~fanfive.control.web.camera_view`, at most
10 a second) and its live status line (:mod:`~fanfive.control.web.live_status`, from the live
loop's ``stats``); both go to the stage view only, never to a participant's page.
"""

from __future__ import annotations

import logging
import multiprocessing
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.inputs import InputBatch
from fanfive.control.participants.live_table import DEFAULT_MAX_PARTICIPANTS, LiveParticipants
from fanfive.pose.body.skeleton import N_BONES

from .avatar.model import AvatarModel
from .body import copy_joints, performer_joints
from .camera_view import CameraFeed, CameraImage
from .live_status import WEB_PREFIX, MeasuredRates, status_line
from .page import serve
from .server import is_loopback
from .stage import StageFrame

DEFAULT_WEB_PORT = 8080
START_TIMEOUT_S = 60.0
"""How long the page's process may take to start (importing viser, binding the port)."""

log = logging.getLogger(__name__)


class WebParticipants:
    """Browser participants of a live show (see the module docstring), and the stage view on
    the next port, which asks for :attr:`operator_token`.

    Args:
        table: the participant table they join (shared with an OSC listener, if any).
        host, port: where the page is served; port 0 picks a free one (:attr:`port`).
        max_participants: tabs that may join at once; later ones are told the show is full.
        join_key: when given, a tab joins only once it has entered it on the page.
        avatar: the user's avatar each tab sees its copy as (default: a capsule per bone).
        clock: the session clock the table's times are on.
        stats: the live loop's measured rates and latencies, for the stage's status line
            (None: the line has no rates).
        peers: an edge's: the other edges' failover pages (:mod:`~.failover_page`, maybe
            none); the page then served on the port after the stage view's, and :attr:`url`.
            None: no failover page (the live show).
    """

    def __init__(
        self,
        table: LiveParticipants,
        host: str = "127.0.0.1",
        port: int = DEFAULT_WEB_PORT,
        max_participants: int = DEFAULT_MAX_PARTICIPANTS,
        join_key: str = "",
        clock: Callable[[], float] = time.monotonic,
        avatar: AvatarModel | None = None,
        stats: MeasuredRates | None = None,
        peers: tuple[str, ...] | None = None,
    ) -> None:
        if max_participants < 1:
            raise InputError(f"--max-participants: must be at least 1, got {max_participants}")
        self.table, self.clock, self.stats = table, clock, stats
        self.camera = CameraFeed()
        self.contacts: dict[str, int] = {}
        self.events = 0
        self.operator_token = secrets.token_urlsafe(9)
        context = multiprocessing.get_context("spawn")
        self._to_page, page_inbox = context.Pipe(duplex=False)[::-1]
        from_page, page_outbox = context.Pipe(duplex=False)
        self._from_page = from_page
        self._process = context.Process(
            target=serve,
            args=(
                page_inbox,
                page_outbox,
                host,
                port,
                max_participants,
                self.operator_token,
                join_key,
                avatar,
                peers,
            ),
            name="fanfive-web",
            daemon=True,
        )
        self._process.start()
        page_inbox.close()
        page_outbox.close()
        if not from_page.poll(START_TIMEOUT_S):
            self._process.kill()
            raise InputError(f"--web {host}:{port}: the page did not start")
        kind, *value = from_page.recv()
        if kind == "error":
            self._process.join(timeout=5)
            raise InputError(value[0])
        self.host, self.port, self.stage_port = host, int(value[0]), int(value[1])
        self.failover_port: int | None = value[2]
        self.peers = peers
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
        """The participants' page (an edge's: its failover page)."""
        return f"http://{self.host}:{self.failover_port or self.port}/"

    @property
    def stage_url(self) -> str:
        """The stage view (it asks for :attr:`operator_token`)."""
        return f"http://{self.host}:{self.stage_port}/"

    # ---- participants in --------------------------------------------------------------------
    def _read(self) -> None:
        while True:
            try:
                message = self._from_page.recv()
            except (EOFError, OSError):
                return
            now = self.clock()
            if message[0] == "inputs":  # one batch: no work per participant on the show's side
                _, ids, heads, hands = message
                self.table.apply(InputBatch.heads_and_hands(ids, now, heads, hands))
            elif message[0] == "leave":
                self.table.leave(message[1])

    # ---- copies out (an output of the live loop) ---------------------------------------------
    def send(self, result: Any) -> None:
        """Queue this frame's copies of the browser participants for their tabs (and the stage:
        every frame goes, before the first copies too)."""
        if result.events is not None:
            for pid in result.events.participant:
                self.contacts[pid] = self.contacts.get(pid, 0) + 1
            self.events += len(result.events.participant)
        with self._mail:
            self._mailbox = result
            self._mail.notify()

    def _status_line(self, ids: tuple[str, ...]) -> str:
        """The stage's status line now (0.15 ms, load 7: made for every frame sent)."""
        rates = self.stats.recent(self.clock()) if self.stats is not None else None
        waiting = 0 if ids else self.table.present()
        return status_line(rates, ids, self.events, waiting)

    def _message(self, result: Any) -> tuple[Any, ...]:
        """The page's frame message for ``result`` (on the sender thread, off the show's)."""
        copies = result.copies
        performer: np.ndarray | None
        if copies is not None and len(copies):
            joints = copy_joints(copies).astype(np.float32)
            ids_all = tuple(copies.ids)
            performer = performer_joints(copies.performer)
        else:  # nobody yet: the performer's own solved pose, if any
            joints, ids_all = np.zeros((0, N_BONES, 3), np.float32), ()
            performer = None if result.pose is None else result.pose.joint_positions
        ids = np.array(ids_all, dtype=str)
        rows = np.flatnonzero(np.char.startswith(ids, WEB_PREFIX))
        mine = tuple(ids[rows].tolist())
        contacts = np.array([self.contacts.get(pid, 0) for pid in mine])
        hands = result.participant_hands
        if hands is None:
            hands = np.full((len(ids), 3), np.nan)
        flashing = None
        if result.events is not None:
            flashing = np.isin(ids, np.array(result.events.participant, dtype=str))
        hands = np.asarray(hands, float)
        status = self._status_line(ids_all)
        stage = StageFrame(result.t, ids_all, joints, hands, status, flashing, performer)
        return ("frame", result.t, mine, joints[rows], contacts, stage)

    def _send_frames(self) -> None:
        while True:
            with self._mail:
                self._mail.wait_for(lambda: self._mailbox is not None or self._closed)
                if self._closed:
                    return
                result, self._mailbox = self._mailbox, None
            try:
                self._to_page.send(self._message(result))
                image = self._camera_image(result)
                if image is not None:
                    self._to_page.send(("camera", image))
            except OSError:
                return

    def _camera_image(self, result: Any) -> CameraImage | None:
        """The stage's camera image of ``result``'s frame when one is due (an edge's results
        have no frame); a frame that cannot be drawn is skipped, never the sender's end."""
        frame = getattr(result, "frame", None)
        if frame is None:
            return None
        try:
            return self.camera.image(frame, result.raw)
        except Exception:
            log.exception("stage: camera image of frame %d not made", frame.index)
            return None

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
