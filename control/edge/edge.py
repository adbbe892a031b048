"""``fanfive edge``: one edge process. It serves its own participants (OSC, browser, simulated:
:mod:`fanfive.control.serving.transport`, the live show's code) and runs the copies'
controller for them from the performer's stream, with booths shared by every edge
(:mod:`~.booths`).

Per performer frame (the newest, when the loop falls behind): the participants now, cut to
those seated; the controller's update with the frame's six points and pose (joint positions by
forward kinematics on the stage's skeleton); the result to the outputs (``--avatars``, the
browser tabs). With no frame for :data:`HOLD_AFTER_S` (the broker lost, the capture stopped)
the edge holds the last performer frame: it says so once, keeps running the controller on it
at :data:`HOLD_RATE_HZ` (participants' copies still answer their hands), and says when frames
are back; the NATS client reconnects by itself.

Once a second it logs a status line and publishes the same as JSON on its own subject
(:func:`~.subjects.edge_status_subject`, from the NATS thread: it goes out even during a long
frame); it stops on ``--seconds``, Ctrl-C or SIGTERM and
publishes its final figures (:class:`EdgeSummary`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.crowd.simulated import SimulatedCrowd, crowd_ids
from fanfive.control.live.outputs import AvatarCopiesOutput, send_each
from fanfive.control.live.pipeline import LiveResult
from fanfive.control.live.session import parse_endpoint
from fanfive.control.live.stop_signals import restore_signals, stop_on_signals
from fanfive.control.live.thread_priority import lower_thread_priority
from fanfive.control.outputs.avatar_copies import AvatarCopiesSender
from fanfive.control.participants.live_table import DEFAULT_MAX_PARTICIPANTS
from fanfive.control.serving.transport import ParticipantServing, serve_participants
from fanfive.control.web.failover_page import parse_peers

from .booths import (
    DEFAULT_BOOTH_SPACING_M,
    DEFAULT_BOOTHS,
    BoothBook,
    BoothLayout,
    SharedBooths,
    stage_layout,
)
from .credentials import read_credentials
from .nats_thread import NatsThread
from .performer_feed import PerformerFeed
from .subjects import BOOTHS_BUCKET, edge_status_subject
from .wire import PerformerMessage

log = logging.getLogger(__name__)

HOLD_AFTER_S = 0.25
"""No performer frame for this long: hold the last one (a 30 fps camera sends one every 33 ms,
a dropped frame or two stays well under it)."""
HOLD_RATE_HZ = 60.0
"""Controller updates per second while holding."""
SWITCH_INTERVAL_S = 0.0005
FRAME_LOOP_NICE = 5
"""How much lower the frame loop thread's CPU priority is than the edge's NATS thread (Linux
nice levels, :func:`~fanfive.control.live.thread_priority.lower_thread_priority`): with edges
sharing the cores, a frame's arrival is stamped and queued when it comes, not when the busy
loops of other edges give up a core. With it, the NATS threads (and the broker's) ask for short
time slices (:func:`~fanfive.control.live.thread_priority.shorten_time_slice`). 4 edges x 25,000
on 2 quiet cores of an EPYC host, 20 s, one run each (the four edges' hop p95): 2.4-4.1 ms at 5,
3.5-4.7 ms at 0; before the slices, 4.7-5.9 ms at 5 (the worst edge: 12.7 ms at 0, 7.2 at 10,
7.3 at 19). On a Xeon VM (the four): 5.6-6.4 ms at 5, 5.7-6.1 at 10, 7.3-7.9 at 2."""
SEAT_CROWD_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class EdgeSettings:
    """Everything ``fanfive edge`` needs (the command's options)."""

    nats: str
    credentials: str
    listen: str = ""
    web: str = ""
    crowd: int = 0
    avatars: str = ""
    booths: int = DEFAULT_BOOTHS
    spacing: float = DEFAULT_BOOTH_SPACING_M
    seconds: float = 0.0
    max_participants: int = DEFAULT_MAX_PARTICIPANTS
    join_key: str = ""
    peers: str = ""
    status_interval: float = 1.0

    def __post_init__(self) -> None:
        if not self.nats.startswith("nats://"):
            raise InputError(f"--nats {self.nats!r}: expected nats://HOST:PORT")
        parse_endpoint(self.nats.removeprefix("nats://"), "--nats")
        if self.crowd < 0 or self.seconds < 0:
            raise InputError("--crowd and --seconds must be >= 0")
        if self.crowd and (self.listen or self.web):
            raise InputError("--crowd: a simulated crowd takes no other participants")
        for name in ("listen", "web", "avatars"):
            if getattr(self, name):
                parse_endpoint(getattr(self, name), f"--{name}")
        if self.peers and not self.web:
            raise InputError("--peers: the browser page's failover edges, only with --web")
        parse_peers(self.peers)


@dataclass
class EdgeSummary:
    """An edge's figures for the current publisher's stream (also its status messages, as
    JSON): frames as :class:`~.performer_feed.FeedStats`; ``processed`` and ``held`` frames run
    through the controller, ``control_*`` the controller's update alone, ``frame_*`` the whole
    frame (participants, booths, update, outputs), milliseconds (wall time: on a busy machine
    it includes the time other processes had the core); ``cpu_s`` the process's CPU seconds
    (every thread) and ``seconds`` the wall time, since the stream began. (No CPU clock is read
    per frame: that clock is a system call, and a thread preempted in it holds the GIL the NATS
    thread needs to stamp an arrival; 25,000 a frame: a third of the GIL's held time.)"""

    user: str
    received: int = 0
    restarts: int = 0
    lost: int = 0
    out_of_order: int = 0
    malformed: int = 0
    first_seq: int = -1
    last_seq: int = -1
    processed: int = 0
    held: int = 0
    failed: int = 0
    participants: int = 0
    seated: int = 0
    booths_claimed: int = 0
    booths_resumed: int = 0
    booth_conflicts: int = 0
    hop_p50_ms: float = float("nan")
    hop_p95_ms: float = float("nan")
    hop_max_ms: float = float("nan")
    control_p50_ms: float = float("nan")
    control_p95_ms: float = float("nan")
    frame_p50_ms: float = float("nan")
    frame_p95_ms: float = float("nan")
    cpu_s: float = 0.0
    seconds: float = 0.0
    connected: bool = True
    final: bool = False

    def line(self) -> str:
        return (
            f"{self.user}: {self.received} performer frames received ({self.lost} lost, "
            f"{self.out_of_order} out of order, {self.malformed} malformed), {self.processed} "
            f"processed, {self.held} held; {self.seated}/{self.participants} participants "
            f"seated; hop p50 {self.hop_p50_ms:.2f} ms p95 {self.hop_p95_ms:.2f} ms; control "
            f"p50 {self.control_p50_ms:.2f} ms"
        )

    def to_json(self) -> bytes:
        return json.dumps(asdict(self)).encode()


def _endpoint(text: str, option: str) -> tuple[str, int] | None:
    if not text:
        return None
    e = parse_endpoint(text, option)
    return e.host, e.port


class Edge:
    """One edge (see the module docstring); :meth:`run` until stopped."""

    def __init__(self, settings: EdgeSettings) -> None:
        self.settings = settings
        credentials = read_credentials(settings.credentials)
        self.user = credentials.user
        self.lost_since: float | None = None
        self.nats = NatsThread(
            settings.nats, credentials, f"fanfive-{self.user}", self._lost, self._back
        )
        try:
            self.feed = PerformerFeed(self.nats)
            kv = self.nats.call(self._booths_bucket())
            wanted = BoothLayout(settings.booths, settings.spacing)
            layout = self.nats.call(stage_layout(kv, wanted))
            if layout != wanted:
                log.info(
                    "booths: the stage's layout (%d, %g m apart)", layout.count, layout.spacing
                )
            self.book = BoothBook(kv, self.nats.client, self.nats.loop, layout)
            crowd = self._seated_crowd(settings.crowd) if settings.crowd else None
            self.serving: ParticipantServing | None = serve_participants(
                crowd=crowd,
                crowd_prefix=f"{self.user}-",
                listen=_endpoint(settings.listen, "--listen"),
                web=_endpoint(settings.web, "--web"),
                max_participants=settings.max_participants,
                join_key=settings.join_key,
                peers=parse_peers(settings.peers) if settings.web else None,
            )
        except BaseException:
            self.nats.close()
            raise
        self.outputs: list[Any] = []
        if (avatars := _endpoint(settings.avatars, "--avatars")) is not None:
            self.outputs.append(AvatarCopiesOutput(AvatarCopiesSender(*avatars)))
        if self.serving is not None:
            self.outputs.append(self.serving)
        self.controller: CopiesController | None = None
        self.processed = self.held = self.failed = 0
        self.control_ms: list[float] = []
        self.frame_ms: list[float] = []
        self._participants = self._seated = 0
        self._last_t = -np.inf
        self._stream: int | None = None
        self._offset = 0.0
        self._stop = threading.Event()
        self._errors_seen: set[str] = set()
        self._start = time.monotonic()
        self._count_afresh()

    def _seated_crowd(self, n: int) -> SimulatedCrowd:
        """A simulated crowd of ``n``, all present from the start: seated before serving, each
        member standing before the booth the stage gave them (as a participant in VR stands
        before their copy: the copies' hands have arm's-length moves to plan, not metres)."""
        ids = tuple(f"{self.user}-{pid}" for pid in crowd_ids(n))
        took = self.book.seat_now(ids, SEAT_CROWD_TIMEOUT_S)
        log.info("booths: the crowd of %d seated in %.1f s", n, took)
        booths = np.fromiter((self.book.booth_of[p] for p in ids), dtype=np.intp, count=n)
        return SimulatedCrowd(n, booths=self.book.layout.slots()[booths])

    async def _booths_bucket(self) -> Any:
        return await self.nats.client.jetstream().key_value(BOOTHS_BUCKET)

    def lines(self) -> list[str]:
        out = [f"edge {self.user}: performer stream from {self.settings.nats}"]
        if self.serving is not None:
            out += self.serving.lines()
        else:
            out.append("participants: none (--listen, --web or --crowd N)")
        if self.settings.avatars:
            out.append(f"outputs: avatar copies to {self.settings.avatars}")
        return out

    # ---- the broker's comings and goings (on the NATS thread) ----------------------------------
    def _lost(self) -> None:
        self.lost_since = time.monotonic()
        log.warning(
            "broker %s lost: holding the last performer frame; reconnecting", self.settings.nats
        )

    def _back(self) -> None:
        gone = time.monotonic() - (self.lost_since or time.monotonic())
        self.lost_since = None
        log.info("broker %s back after %.1f s", self.settings.nats, gone)

    # ---- one frame ---------------------------------------------------------------------------
    def _process(self, frame: PerformerMessage, t: float, now: float) -> bool:
        skeleton = self.feed.skeleton
        if skeleton is None or self.serving is None:
            return False
        if self.controller is None or self.controller.skeleton is not skeleton:
            self.controller = CopiesController(SharedBooths(self.book), skeleton)
        t0 = time.perf_counter()
        sample = self.serving.snapshot(now)
        seated = self.book.seated(sample)
        self._participants, self._seated = len(sample.ids), len(seated.ids)
        if frame.stream != self._stream:  # a new publisher: its time goes on from the last one's
            self._stream = frame.stream
            self._offset = 0.0 if self._last_t == -np.inf else self._last_t + 1 / HOLD_RATE_HZ - t
        t = max(t + self._offset, self._last_t)
        self._last_t = t
        if t != frame.t:
            frame = frame.at(t)
        pose = frame.pose(skeleton)
        t1 = time.perf_counter()
        try:
            out = self.controller.update(t, frame.points, seated, pose)
        except PerformerUnseen:
            return False
        t2 = time.perf_counter()
        hands = self.controller.table.in_row_order(seated.right_hand)
        result = LiveResult(
            t, frame.points, frame.points, pose, out.copies, out.events, hands,
            {"control": t2 - t1},
        )  # fmt: skip
        send_each(self.outputs, result, self._errors_seen)
        self.control_ms.append(1e3 * (t2 - t1))
        self.frame_ms.append(1e3 * (time.perf_counter() - t0))
        return True

    def _count_afresh(self) -> None:
        """A new publisher's stream: this edge's own counts start again with the feed's."""
        self._stats = self.feed.stats
        self.processed = self.held = self.failed = 0
        self.control_ms, self.frame_ms = [], []
        self._cpu0, self._wall0 = time.process_time(), time.monotonic()

    def _step(
        self, last: tuple[PerformerMessage, float] | None, holding: bool
    ) -> tuple[tuple[PerformerMessage, float] | None, bool]:
        item = self.feed.slot.take(timeout=1.0 / HOLD_RATE_HZ)
        if self.feed.stats is not self._stats:
            self._count_afresh()
        now = time.monotonic()
        if item is not None:
            if holding:
                log.info("performer stream back: frame %d", item[0].seq)
            frame, _ = item
            try:
                self.processed += self._process(frame, frame.t, now)
            except Exception as exc:  # a bad frame must not end the edge
                self._failed(exc)
            return item, False
        if last is None or now - last[1] < HOLD_AFTER_S:
            return last, holding
        if not holding:
            log.warning(
                "performer stream: no frame for %.2f s: holding the last performer frame "
                "(frame %d, t=%.3f s)",
                now - last[1],
                last[0].seq,
                last[0].t,
            )
        frame, arrived = last
        try:
            self.held += self._process(frame, frame.t + now - arrived, now)
        except Exception as exc:
            self._failed(exc)
        return last, True

    def _failed(self, exc: Exception) -> None:
        self.failed += 1
        kind = type(exc).__name__
        if kind not in self._errors_seen:
            self._errors_seen.add(kind)
            log.warning("a performer frame failed (%s: %s); further ones are counted", kind, exc)

    # ---- the run -----------------------------------------------------------------------------
    def summary(self, final: bool = False) -> EdgeSummary:
        """The figures now (any thread: it only reads). A new stream the frame loop has not
        begun counting yet has run no frame here."""
        s = self.feed.stats
        b = self.book
        ran = s is self._stats
        control, frames = (self.control_ms, self.frame_ms) if ran else ([], [])

        def pct(values: Sequence[float], q: float) -> float:
            return float(np.percentile(values, q)) if len(values) else float("nan")

        return EdgeSummary(
            self.user, s.received, s.restarts, s.lost, s.out_of_order, s.malformed, s.first_seq,
            s.last_seq, self.processed * ran, self.held * ran, self.failed * ran,
            self._participants, self._seated, b.claimed, b.resumed, b.conflicts,
            s.hop_percentile(50), s.hop_percentile(95), max(s.hop_ms, default=float("nan")),
            pct(control, 50), pct(control, 95), pct(frames, 50), pct(frames, 95),
            (time.process_time() - self._cpu0) * ran, (time.monotonic() - self._wall0) * ran,
            self.nats.connected, final,
        )  # fmt: skip

    def _publish_status(self, final: bool = False) -> None:
        if self.nats.connected:
            self.nats.publish(edge_status_subject(self.user), self.summary(final).to_json())

    async def _statuses(self) -> None:
        """The status once a second from the NATS thread, so it goes out even while the frame
        loop is inside a long frame (thousands joining on a loaded machine)."""
        while True:
            await asyncio.sleep(self.settings.status_interval)
            self._publish_status()

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> EdgeSummary:
        """Serve until ``--seconds``, :meth:`stop`, Ctrl-C or SIGTERM."""
        # The frame loop holds the GIL for up to the default 5 ms at a time, which the NATS
        # thread would add to every frame's measured hop; 0.5 ms keeps receipt prompt.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        lower_thread_priority(FRAME_LOOP_NICE)  # after the NATS thread started: it keeps its own
        previous = stop_on_signals(self._stop)
        seconds = self.settings.seconds or None
        next_status = time.monotonic() + self.settings.status_interval
        last: tuple[PerformerMessage, float] | None = None
        holding = False
        self._publish_status()  # "subscribed and serving": what a deployment waits for
        self.nats.submit(self._statuses())
        try:
            while not self._stop.is_set():
                last, holding = self._step(last, holding)
                now = time.monotonic()
                if now >= next_status:
                    log.info("%s", self.summary().line())
                    self.book.release_gone()
                    next_status = now + self.settings.status_interval
                if seconds is not None and now - self._start >= seconds:
                    break
        except KeyboardInterrupt:
            log.info("interrupted")
        finally:
            restore_signals(previous)
            if self.feed.stats is not self._stats:  # a new stream none of whose frames ran
                self._count_afresh()
            summary = self.summary(final=True)
            self._publish_status(final=True)
            self.close()
        return summary

    def close(self) -> None:
        for output in self.outputs:
            try:
                output.close()
            except Exception as exc:
                log.warning("closing %s: %s", type(output).__name__, exc)
        if self.serving is not None:
            self.serving.close()
        self.nats.close()


def run_edge(settings: EdgeSettings, summary_file: str | Path | None = None) -> EdgeSummary:
    """Start an edge, say what it opened, serve until stopped; its final figures (also
    written to ``summary_file`` as JSON when given)."""
    edge = Edge(settings)
    for line in edge.lines():
        log.info("%s", line)
    summary = edge.run()
    if summary_file:
        Path(summary_file).write_bytes(summary.to_json())
    return summary
