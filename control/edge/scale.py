"""``fanfive bench scale``: a whole deployment on this machine, measured through the user's path:
a broker (:func:`~.broker.start_broker`), ``fanfive edge`` processes with simulated crowds, and
a recorded points file replayed through the live show's publisher (:mod:`~.replay`, so no
capture competes for the cores).

One run (:func:`run_deployment`): the edges start, seat their crowds (booths through the
key-value bucket) and subscribe; a warm-up publisher runs until every edge has run
:data:`WARM_FRAMES` frames with its whole crowd (at most :data:`WARM_TIMEOUT_S`); then the
measured publisher (a new stream: the edges count afresh) runs for the show's seconds; the
edges are stopped and their final figures read (:class:`~.edge.EdgeSummary`). Everything on
loopback.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fanfive.capture.errors import InputError

from .broker import prepare_deployment, start_broker
from .nats_thread import NatsThread
from .replay import PointsReplay
from .subjects import ADMIN_USER, CAPTURE_USER, edge_user

log = logging.getLogger(__name__)

SEAT_TIMEOUT_S = 900.0
"""Longest wait for the edges to start and seat their crowds."""
WARM_FRAMES = 60
"""Frames each edge runs with its whole crowd before the measured show: the first frames after
thousands join plan every hand at once (seconds each on a loaded machine), not the show's
steady state."""
WARM_TIMEOUT_S = 60.0
"""The longest warm-up: a machine that cannot run that many frames shows so in the show."""
STOP_TIMEOUT_S = 180.0
"""Longest wait for an edge to stop (it finishes the frame it is in: seconds, for a frame in
which thousands join on a loaded machine)."""


@dataclass(frozen=True)
class DeploymentRun:
    """What one run measured: ``published`` frames of the measured show, each edge's final
    figures, seconds spent seating the crowds, the run's wall time and the load average (1
    minute) at its end."""

    edges: int
    crowd: int
    seconds: float
    published: int
    summaries: list[dict[str, Any]]
    seat_s: float
    wall_s: float
    load: float

    @property
    def all_received(self) -> bool:
        """Every edge got every frame of the show, in order, none lost."""
        return all(
            s["received"] == self.published
            and s["lost"] == 0
            and s["out_of_order"] == 0
            and (s["first_seq"], s["last_seq"]) == (0, self.published - 1)
            for s in self.summaries
        )

    @property
    def kept_up(self) -> float:
        """The smallest fraction of the show's frames an edge ran its controller on."""
        return min(s["processed"] / max(1, self.published) for s in self.summaries)

    def worst(self, key: str) -> float:
        return max(float(s[key]) for s in self.summaries)


class _Statuses:
    """The edges' status messages (as the broker's admin sees them), latest by user."""

    def __init__(self, nats: NatsThread) -> None:
        self.latest: dict[str, dict[str, Any]] = {}

        async def on_status(msg: Any) -> None:
            doc = json.loads(msg.data)
            if not self.latest.get(doc["user"], {}).get("final"):
                self.latest[doc["user"]] = doc

        nats.call(nats.client.subscribe("fanfive.edge.*.status", cb=on_status))

    def wait(self, users: list[str], done: Any, what: str, procs: list[Any]) -> None:
        deadline = time.monotonic() + SEAT_TIMEOUT_S
        while not all(u in self.latest and done(self.latest[u]) for u in users):
            if any(p.poll() is not None for p in procs):
                raise InputError(f"bench scale: an edge stopped while {what}")
            if time.monotonic() > deadline:
                raise InputError(f"bench scale: the edges were not {what} in {SEAT_TIMEOUT_S} s")
            time.sleep(0.2)


def run_deployment(
    edges: int, crowd: int, seconds: float, points: Path, rate_hz: float = 60.0
) -> DeploymentRun:
    """One publisher and ``edges`` edges of ``crowd`` simulated participants each, for a show
    of ``seconds`` at ``rate_hz`` replaying ``points`` (see the module docstring)."""
    start = time.monotonic()
    log.info("bench scale: %d edges x %d participants, %g s at %g Hz", edges, crowd, seconds,
             rate_hz)  # fmt: skip
    replay = PointsReplay(points, rate_hz)
    with tempfile.TemporaryDirectory(prefix="fanfive-scale-") as tmp:
        d = prepare_deployment(Path(tmp) / "broker", port=0, edges=edges)
        with start_broker(d):
            admin = NatsThread(d.url, d.credentials(ADMIN_USER), "fanfive-bench")
            statuses = _Statuses(admin)
            users = [edge_user(k) for k in range(1, edges + 1)]
            procs = [_edge(d.url, d.credentials_file(u), crowd, Path(tmp) / f"{u}.json")
                     for u in users]  # fmt: skip
            try:
                statuses.wait(users, lambda s: True, "serving", procs)
                seat0 = time.monotonic()
                warm = threading.Event()
                warmup = threading.Thread(
                    target=replay.publish,
                    args=(d.url, d.credentials(CAPTURE_USER), SEAT_TIMEOUT_S, warm),
                    daemon=True,
                )
                warmup.start()
                statuses.wait(users, lambda s: s["seated"] >= crowd, "seated", procs)
                warm_until = time.monotonic() + WARM_TIMEOUT_S
                while time.monotonic() < warm_until and not all(
                    statuses.latest[u]["processed"] >= WARM_FRAMES for u in users
                ):
                    time.sleep(0.2)
                warm.set()
                warmup.join()
                seat_s = time.monotonic() - seat0
                log.info("bench scale: every crowd seated in %.0f s; the show starts", seat_s)
                published = replay.publish(d.url, d.credentials(CAPTURE_USER), seconds)
                time.sleep(1.0)  # the last frames through every edge
            finally:
                for p in procs:
                    p.terminate()
                for p in procs:
                    try:
                        p.wait(timeout=STOP_TIMEOUT_S)
                    except subprocess.TimeoutExpired:
                        p.kill()
                admin.close()
            summaries = []
            for u in users:
                path = Path(tmp) / f"{u}.json"
                if path.is_file():
                    summaries.append(json.loads(path.read_text()))
                else:  # killed inside a long frame: its last status (final false) stands
                    log.warning("bench scale: %s did not stop in %g s", u, STOP_TIMEOUT_S)
                    summaries.append(statuses.latest[u])
    run = DeploymentRun(
        edges, crowd, seconds, published, summaries, seat_s, time.monotonic() - start,
        os.getloadavg()[0],
    )  # fmt: skip
    for s in summaries:
        log.info("bench scale: %s; CPU %.1f s in %.1f s", _line(s), s["cpu_s"], s["seconds"])
    return run


def _line(s: dict[str, Any]) -> str:
    """An edge's summary line from its figures."""
    from .edge import EdgeSummary

    return EdgeSummary(**s).line()


def _edge(url: str, credentials: Path, crowd: int, summary: Path) -> subprocess.Popen[bytes]:
    """``fanfive edge`` with a simulated crowd, quiet but for warnings."""
    command = [sys.executable, "-m", "fanfive.control.commands.cli", "-q", "edge", "--nats", url,
               "--credentials", str(credentials), "--crowd", str(crowd), "--summary",
               str(summary)]  # fmt: skip
    return subprocess.Popen(command, stdout=subprocess.DEVNULL)
