"""The participants' page: a viser server, run in a process of its own by
:class:`~fanfive.control.web.bridge.WebParticipants`.

Every browser tab that connects is a participant with an id the server gives it
(``web-<n>``, or, for a tab that came through an edge's failover page, the id of the token its
page keeps: :mod:`~.failover_page`, which joins once its page asks: until then it stands by,
holding no participant): it cannot choose one or move another's. Its scene is its
own (viser's per-client scene, never the shared one): the floor, its own copy of the avatar
(a capsule per bone, or the user's own avatar, ``--avatar``, as a skinned mesh:
:mod:`fanfive.control.web.avatar`), and a ball it drags as its right hand. Its camera is its
head. The page starts the camera 1.2 m in front of its copy at eye height 1.6 m, looking at the
copy's chest, with the hand ball 0.3 m ahead of the face, a little low and to the right, where
a raised hand is.

How a person moves (documented in the README): drag the view to look around; W A S D (or the
arrow keys) walk; the "High-five!" button holds the hand out to the copy (and back), or the
ball's arrows drag it anywhere. On a touch screen the same: one finger looks, a tap on the
button reaches out, the arrows drag.

Messages with the show (over two pipes, tuples):

* from the show: ``("frame", t, ids, joints, events, stage)`` -- the browser participants' ids
  (N), their copies' joints (N, J, 3) float32 in fanfive's world, each one's contact count so
  far, and the stage view's :class:`~fanfive.control.web.stage.StageFrame`;
  ``("camera", image)`` -- the stage view's
  :class:`~fanfive.control.web.camera_view.CameraImage`; ``("stop",)``.
* to the show: ``("ready", port, stage port, failover page port or None)`` or
  ``("error", line)`` once; then ``("inputs", ids, heads, hands)`` at :data:`INPUT_RATE_HZ`:
  the participants' ids (N) and their heads and right hands (N, 3), world frame, metres;
  ``("leave", id)`` when a tab closes.

A frame is drawn on the viser server's own event loop, the newest one only
(:class:`NewestFrame`), and reaches each tab as one small update of its copy's bones, written
straight to the tab's socket when nothing else of its scene changed
(:class:`~fanfive.control.web.node_updates.DirectUpdates`: 0.13-0.15 ms of the page's CPU an
update delivered to 64 tabs in ``bench web``, against 0.52-1.26 ms through viser's buffer).
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from fanfive.pose.body.skeleton import BONE

from .avatar.model import AvatarModel
from .avatar.skinned import AvatarCopies, SkinnedCopy
from .body import bone_instances, instance_rgb, unit_cylinder
from .failover_page import TOKEN_KEY, FailoverPage, participant_id
from .node_updates import DirectUpdates, update_node
from .server import ask_secret, port_refused, viser_server
from .stage import StagePage
from .three_frame import from_three, to_three

INPUT_RATE_HZ = 30.0
"""How often every participant's head and hand go to the show (well under the participant
table's rate limit, and often enough that the table's 2 s silence timeout never fires)."""
EYE_HEIGHT_M = 1.6
VIEWING_DISTANCE_M = 1.2
"""Where a participant's camera starts: this far in front of their copy, at eye height."""
CHEST_HEIGHT_M = 1.3
"""Where on the copy the camera starts looking."""
UP = np.array([0.0, 1.0, 0.0])
HAND_OFFSET = np.array([0.15, -0.35, 0.30])
"""Where the hand ball starts relative to the head, in the head's facing frame (x right,
y up, z forward), metres."""
REACH_M = 0.30
"""How far before the copy's chest the "High-five!" button holds the hand (at the copy's
shoulder height, on the line to the participant's head): where the copy's hand meets it at
the top of the performer's push."""
_CHEST, _SHOULDER = BONE["UpperChest"], BONE["RightUpperArm"]
START_SPACING_M = 4.0
"""Start heads of successive tabs, along x before their copies are known (the show places a
copy at the free booth nearest to the head)."""
MAX_COORDINATE_M = 1000.0
"""Positions beyond this from the origin are ignored (a garbled client)."""
COPY_COLOUR = (235, 130, 70)
FLASH_COLOUR = (255, 240, 90)
FLASH_S = 0.3
IDENTITY_TIMEOUT_S = 60.0
"""How long a joining tab may take to tell its identity: one round trip, but answered on the
tab's main thread, which loading the scene in software WebGL on a loaded machine stalls for tens
of seconds (CI's edge failover test, at 5 s: a standby client timed out, joined at once as a new
participant and its page's ask to join found nobody standing by)."""
JOIN_KEPT_S = 30.0
"""How long a failover page's ask to join waits for its client to connect (the page asks as
it loads the client; a client that never comes leaves no ask behind to join a later one)."""
SCALE_DECIMALS = 3
"""Bone radii and lengths go to a tab rounded to 1 mm: a copy's bones keep their lengths, so
after the first frame they are sent again only when one changes."""

log = logging.getLogger(__name__)


def _facing(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward and right unit vectors (world frame) of a facing yaw (radians)."""
    forward = np.array([math.sin(yaw), 0.0, math.cos(yaw)])
    return forward, np.array([forward[2], 0.0, -forward[0]])


@dataclass
class Participant:
    """One tab: its id, the viser client, its scene handles and its latest head and hand
    (world frame, metres)."""

    pid: str
    client: Any
    head: np.ndarray
    hand: np.ndarray
    body: Any = None
    hand_handle: Any = None
    counter: Any = None
    placed: bool = False
    contacts: int = 0
    flash_until: float = 0.0
    colour: tuple[int, int, int] | None = None
    scales: np.ndarray | None = None
    forward: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    right: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    reaching: bool = False
    joints: np.ndarray | None = None
    avatar: SkinnedCopy | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)

    def show(
        self,
        joints: np.ndarray,
        contacts: int,
        now: float,
        drawing: tuple[np.ndarray, ...],
    ) -> dict[str, np.ndarray] | None:
        """Draw the copy at ``joints`` (J, 3) and the contact count: ``drawing`` is, with the
        user's avatar, its bone positions and rotations (three.js frame), else the capsules
        (``bone_instances`` of them: positions, rotations, scales, each (B, k)). When only the
        capsules moved (the copy is placed, its colour, bone lengths and count as they were),
        returns their ``batched_positions`` and ``batched_wxyzs``, for the caller to send
        (:class:`~fanfive.control.web.node_updates.DirectUpdates`); else sends everything
        through viser at once and returns None."""
        self.joints = joints
        if not self.placed:
            self._place(joints)
        if contacts > self.contacts:
            self.contacts = contacts
            self.counter.content = _count_text(contacts)
            self.flash_until = now + FLASH_S
        colour = FLASH_COLOUR if now < self.flash_until else COPY_COLOUR
        if self.avatar is not None:
            bone_positions, bone_wxyzs = drawing
            with self.client.atomic():
                self.avatar.show(bone_positions, bone_wxyzs, colour)
            self.client.flush()  # else viser holds a window open for 1/60 s before sending
            return None
        positions, wxyzs, scales = drawing
        bones_now = {"batched_positions": positions, "batched_wxyzs": wxyzs}
        same_scales = self.scales is not None and np.array_equal(scales, self.scales)
        if same_scales and colour == self.colour and self.body.visible:
            return bones_now
        if not same_scales:
            self.scales = bones_now["batched_scales"] = scales
        with self.client.atomic():
            update_node(self.client, self.body, **bones_now)
            if colour != self.colour:
                self.colour = colour
                self.body.batched_colors = np.tile(instance_rgb(colour), (len(scales), 1))
            if not self.body.visible:
                self.body.visible = True
        self.client.flush()  # else viser holds a window open for 1/60 s before sending
        return None

    def moved(self, what: str, three_position: Any) -> None:
        """The tab moved its ``"head"`` or ``"hand"`` to ``three_position`` (three.js frame);
        a position not finite or absurdly far is ignored."""
        at = from_three(np.asarray(three_position, dtype=float))
        if _finite_near(at):
            with self.lock:
                setattr(self, what, at)

    def hand_at(self, offset: np.ndarray) -> np.ndarray:
        """The head plus ``offset`` in the head's facing frame (x right, y up, z forward)."""
        return self.head + offset[0] * self.right + offset[1] * UP + offset[2] * self.forward

    def toggle_reach(self) -> bool:
        """Hold the hand out to the copy for a high-five, or back before the face; True when
        it is out now."""
        with self.lock:
            self.reaching = not self.reaching and self.joints is not None
            if self.reaching and self.joints is not None:
                chest = self.joints[_CHEST]
                toward = self.head - chest
                toward[1] = 0.0
                toward /= max(float(np.linalg.norm(toward)), 1e-6)
                self.hand = chest + REACH_M * toward
                self.hand[1] = self.joints[_SHOULDER, 1]
            else:
                self.hand = self.hand_at(HAND_OFFSET)
            hand = self.hand
        self.hand_handle.position = to_three(hand)
        return self.reaching

    def _place(self, joints: np.ndarray) -> None:
        """Move the camera in front of the copy, facing it, and the hand ball before the face."""
        root = np.array([joints[0, 0], 0.0, joints[0, 2]])
        away = self.head - root
        away[1] = 0.0
        yaw = math.atan2(-away[0], -away[2]) if np.linalg.norm(away) > 1e-6 else math.pi
        forward, right = _facing(yaw)
        head = root - VIEWING_DISTANCE_M * forward + EYE_HEIGHT_M * UP
        hand = head + HAND_OFFSET[0] * right + HAND_OFFSET[1] * UP + HAND_OFFSET[2] * forward
        with self.lock:
            self.head, self.hand, self.placed = head, hand, True
            self.forward, self.right = forward, right
        self.client.camera.position = to_three(head)
        self.client.camera.look_at = to_three(root + CHEST_HEIGHT_M * UP)
        self.hand_handle.position = to_three(hand)


def _count_text(n: int) -> str:
    return f"### High-fives: {n}"


def _finite_near(p: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(p)) and np.all(np.abs(p) < MAX_COORDINATE_M))


class NewestFrame:
    """Hands frames to a viser server's event loop, to be drawn there, on the thread that
    sends the tabs their messages. viser's message buffers are not safe to write from another
    thread: drawing from the page's main thread raced with the loop (``deque mutated during
    iteration``, ``InvalidStateError`` in viser's buffer, a tab's frame half drawn; seen in
    ``bench web``). A frame that arrives before the last one was drawn replaces it: a page
    that falls behind drops stale frames, never queues them.

    Args:
        loop: the server's event loop (``ViserServer.get_event_loop()``).
        draw: called on that loop with each frame drawn.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, draw: Callable[[Any], None]) -> None:
        self._loop, self._draw = loop, draw
        self._frame: Any = None
        self._lock = threading.Lock()

    def put(self, frame: Any) -> None:
        with self._lock:
            waiting = self._frame is not None
            self._frame = frame
        if not waiting:
            self._loop.call_soon_threadsafe(self._run)

    def _run(self) -> None:
        with self._lock:
            frame, self._frame = self._frame, None
        try:
            self._draw(frame)
        except Exception:  # a frame that cannot be drawn must not stop the next
            log.exception("frame not drawn")


class ParticipantsPage:
    """The viser server and its participants (in the web process)."""

    def __init__(
        self,
        host: str,
        port: int,
        send: Callable[[tuple[Any, ...]], None],
        max_participants: int,
        join_key: str = "",
        avatar: AvatarModel | None = None,
        identities: bool = False,
    ) -> None:
        self._send, self.max_participants, self.join_key = send, max_participants, join_key
        self.identities = identities
        self.avatar = AvatarCopies(avatar) if avatar is not None else None
        self.server = viser_server(host, port)
        self._participants: dict[int, Participant] = {}
        self._standing_by: dict[str, list[Any]] = {}
        """Failover clients connected, not yet asked to join, by participant id."""
        self._asked: dict[str, float] = {}
        """Asks to join (:meth:`want`) whose client has not connected yet: when asked."""
        self._banned: set[int] = set()
        self._lock = threading.Lock()
        self._outbox = threading.Lock()
        """Held from reading who is present to sending it, and from a leave to its message: a
        batch of inputs read before a tab left never reaches the show after its leave (which
        would join it again)."""
        self._next = 0
        self.paused = False
        self._cylinder = unit_cylinder()
        self.updates = DirectUpdates(self.server)
        self.server.on_client_connect(self._arrive)
        self.server.on_client_disconnect(self._leave)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _arrive(self, client: Any) -> None:
        """A tab connected: it joins at once, or once it gives the join key; one that came
        through the failover page (:meth:`_identity`) joins under its page's identity when its
        page asks (:meth:`want`; it may have asked already), and stands by until then."""
        named = self._identity(client) if self.identities else None
        if named is not None:
            with self._lock:
                asked = time.monotonic() - self._asked.pop(named, -np.inf) < JOIN_KEPT_S
                if not asked and self._connected(client):
                    self._standing_by.setdefault(named, []).append(client)  # (else gone)
            if not asked:
                return
        self._admit(client, named)

    def want(self, pid: str) -> None:
        """The failover page of participant ``pid`` asks for them to join here (on the page's
        server thread): a client of theirs standing by joins now, else the next to connect
        within :data:`JOIN_KEPT_S`."""
        with self._lock:
            waiting = self._standing_by.get(pid, [])
            client = waiting.pop(0) if waiting else None
            if not waiting:
                self._standing_by.pop(pid, None)
            if client is None:
                self._asked[pid] = time.monotonic()
        if client is not None:
            self._admit(client, pid)

    def _admit(self, client: Any, named: str | None) -> None:
        """Join ``client`` now, or once it gives the join key."""

        def join(client: Any) -> None:
            self._join(client, named)

        if not self.join_key:
            join(client)
            return
        ask = "**fanfive.** Enter the join key you were given."
        ask_secret(client, ask, "Join key", "Join", self.join_key, join)

    def _identity(self, client: Any) -> str | None:
        """The participant id of the tab's token (:mod:`~.failover_page`), or None (a tab on
        the viser port itself has none; one that does not answer in
        :data:`IDENTITY_TIMEOUT_S` is taken as having none)."""
        try:
            token = client.local_storage.get_item(TOKEN_KEY, timeout=IDENTITY_TIMEOUT_S)
        except (RuntimeError, TimeoutError) as exc:
            log.info("a tab's identity not read (%s): joins as a new participant", exc)
            return None
        return participant_id(token)

    def _connected(self, client: Any) -> bool:
        """Whether ``client`` is still connected. Asked under ``_lock``: viser drops a client
        before its disconnect callback (:meth:`_leave`, which takes ``_lock``) runs, so a
        client seen connected here is removed by its leave afterwards."""
        return client.client_id in self.server.get_clients()

    def _join(self, client: Any, named: str | None = None) -> None:
        with self._lock:
            if client.client_id in self._banned or not self._connected(client):
                return
            full = len(self._participants) >= self.max_participants
            taken = any(p.pid == named for p in self._participants.values())
            k = self._next
            self._next += 1
        if full:
            client.gui.add_markdown("The show is full; try again later.")
            return
        pid = named if named is not None and not taken else f"web-{k}"
        head = np.array([START_SPACING_M * k, EYE_HEIGHT_M, -VIEWING_DISTANCE_M])
        hand = head + HAND_OFFSET  # facing +z: the facing frame is the world's
        p = Participant(pid, client, head, hand)
        scene = client.scene
        scene.add_grid("/floor", width=40, height=40, plane="xz", cell_size=0.5)
        vertices, faces = self._cylinder
        none = np.zeros((0, 3))
        p.body = scene.add_batched_meshes_simple(
            "/copy",
            vertices,
            faces,
            np.zeros((0, 4)),
            none,
            batched_colors=instance_rgb(COPY_COLOUR),
        )
        p.body.visible = False
        if self.avatar is not None:
            p.avatar = self.avatar.draw(scene, "/avatar")
        p.hand_handle = scene.add_transform_controls(
            "/hand", scale=0.25, disable_rotations=True, position=to_three(hand)
        )
        scene.add_icosphere("/hand/ball", radius=0.05, color=(60, 140, 255))
        client.gui.add_markdown(
            f"**You are {pid}.** Look: drag. Walk: W A S D. Hand: press High-five! to hold it "
            "out to the avatar, or drag the arrows of the ball."
        )
        p.counter = client.gui.add_markdown(_count_text(0))
        reach = client.gui.add_button("High-five!")

        @reach.on_click
        def _(_event: Any) -> None:
            reach.label = "Hand back" if p.toggle_reach() else "High-five!"

        client.camera.position = to_three(head)
        client.camera.look_at = to_three(head + np.array([0.0, -0.3, 1.0]))

        client.camera.on_update(lambda camera: p.moved("head", camera.position))
        p.hand_handle.on_update(lambda handle: p.moved("hand", handle.position))

        with self._lock:
            if not self._connected(client):
                return  # gone meanwhile, its leave maybe done: it must not stay as a ghost
            self._participants[client.client_id] = p
        log.info("%s joined", pid)

    def _leave(self, client: Any) -> None:
        with self._outbox:
            with self._lock:
                p = self._participants.pop(client.client_id, None)
                for pid, waiting in list(self._standing_by.items()):
                    if client in waiting:
                        waiting.remove(client)
                        if not waiting:
                            del self._standing_by[pid]
            if p is not None:
                self._send(("leave", p.pid))
        if p is not None:
            log.info("%s left", p.pid)

    @property
    def ids(self) -> list[str]:
        """The participants' ids, in the order they joined."""
        with self._lock:
            return [p.pid for p in self._participants.values()]

    def remove(self, pid: str, ban: bool = False) -> bool:
        """The operator removes ``pid``: it leaves the show at once and its tab says so; a
        kicked tab may join again (as a new participant), a banned one never on this
        connection. False if no such participant."""
        with self._outbox:
            with self._lock:
                key = next((k for k, p in self._participants.items() if p.pid == pid), None)
                p = self._participants.pop(key) if key is not None else None
                if p is not None and ban:
                    self._banned.add(key)  # type: ignore[arg-type]
            if p is None:
                return False
            self._send(("leave", pid))
        log.info("%s %s by the operator", pid, "banned" if ban else "kicked")
        client = p.client
        client.scene.reset()
        client.gui.reset()
        if ban:
            client.gui.add_markdown("**The operator removed you from the show.**")
            return True
        client.gui.add_markdown("**The operator removed you from the show.** You may join again.")
        again = client.gui.add_button("Join again")

        @again.on_click
        def _(_event: Any) -> None:
            client.gui.reset()
            self._admit(client, self._identity(client) if self.identities else None)

        return True

    def send_inputs(self) -> None:
        """Send the show every participant's id, and their heads and hands (N, 3), world frame,
        as one ``("inputs", ...)`` message (none while nobody is present)."""
        with self._outbox:
            with self._lock:
                participants = list(self._participants.values())
            if not participants:
                return
            heads, hands = np.empty((len(participants), 3)), np.empty((len(participants), 3))
            for k, p in enumerate(participants):
                with p.lock:
                    heads[k], hands[k] = p.head, p.hand
            # three objects to pickle, not three a participant
            self._send(("inputs", tuple(p.pid for p in participants), heads, hands))

    def show(self, ids: tuple[str, ...], joints: np.ndarray, contacts: np.ndarray) -> None:
        """Draw each participant's own copy (rows of ``joints`` follow ``ids``); nothing moves
        while the operator has paused the page. On viser's event loop (:class:`NewestFrame`)."""
        if self.paused:
            return
        with self._lock:
            by_id = {p.pid: p for p in self._participants.values()}
        rows = [k for k, pid in enumerate(ids) if pid in by_id]
        if not rows:
            return
        # Every tab's at once: the avatar's bones (each tab has the avatar) or the capsules.
        drawings: tuple[np.ndarray, ...]
        if self.avatar is not None:
            drawings = tuple(self.avatar.pose(joints[rows]))
        else:
            positions, wxyzs, scales = bone_instances(joints[rows])
            drawings = (
                positions.astype(np.float32),
                wxyzs.astype(np.float32),
                np.round(scales, SCALE_DECIMALS).astype(np.float32),
            )
        now = time.monotonic()
        direct = []
        for n, k in enumerate(rows):  # one websocket per tab: one message each
            p = by_id[ids[k]]
            try:
                bones = p.show(joints[k], int(contacts[k]), now, tuple(d[n] for d in drawings))
            except Exception:  # one tab's failure must not take the page down
                log.exception("%s: frame not shown", p.pid)
                continue
            if bones is not None:
                direct.append((p.client, p.body, bones))
        self.updates.send(direct)

    def stop(self) -> None:
        self.server.stop()


def serve(
    inbox: Connection,
    outbox: Connection,
    host: str,
    port: int,
    max_participants: int,
    operator_token: str,
    join_key: str = "",
    avatar: AvatarModel | None = None,
    peers: tuple[str, ...] | None = None,
) -> None:
    """The web process: serve the participants' page on ``port`` and the stage view on the next
    port until the show says stop or goes away; with ``peers`` (an edge's, maybe empty) also
    the failover page (:mod:`~.failover_page`) on the port after."""
    logging.basicConfig(level=logging.WARNING)
    sys.stdout = open(os.devnull, "w")  # viser's banner: the show says where the page is
    stage_port = port + 1 if port else 0
    failover_port = port + 2 if port else 0
    pages: list[Any] = []
    why = port_refused(host, port) or port_refused(host, stage_port)
    if why is None and peers is not None:
        why = port_refused(host, failover_port)
    if why is None:
        page = ParticipantsPage(
            host, port, outbox.send, max_participants, join_key, avatar, peers is not None
        )
        pages.append(page)
        stage = StagePage(host, stage_port, operator_token, page)
        pages.append(stage)
        if port and (page.port, stage.port) != (port, stage_port):
            why = "the port is in use"  # viser moves on to the next free port by itself
    if why is None and peers is not None:
        failover = FailoverPage(host, failover_port, page.port, peers, page.want)
        pages.insert(0, failover)  # stopped first: its tabs move on at once
    if why is not None:
        outbox.send(("error", f"--web {host}:{port}: cannot serve there ({why})"))
        for p in pages:
            p.stop()
        return
    outbox.send(("ready", page.port, stage.port, failover.port if peers is not None else None))
    stop = threading.Event()

    def send_inputs() -> None:
        while not stop.wait(1.0 / INPUT_RATE_HZ):
            try:
                page.send_inputs()
            except OSError:
                return

    copies = NewestFrame(page.server.get_event_loop(), lambda frame: page.show(*frame))
    staged = NewestFrame(stage.server.get_event_loop(), stage.show)
    camera = NewestFrame(stage.server.get_event_loop(), stage.show_camera)
    sender = threading.Thread(target=send_inputs, name="inputs", daemon=True)
    sender.start()
    try:
        while True:
            message = inbox.recv()
            if message[0] == "stop":
                break
            if message[0] == "frame":
                _, _t, ids, joints, contacts, stage_frame = message
                copies.put((ids, joints, contacts))
                if not page.paused:
                    staged.put(stage_frame)
            elif message[0] == "camera" and not page.paused:  # the stage's only, never a tab's
                camera.put(message[1])
    except (EOFError, OSError):
        pass  # the show went away
    finally:
        stop.set()
        for p in pages:
            p.stop()
