"""Edge processes for the edge tests: ``fanfive edge`` started as a user would, a watcher of the
edges' status subjects (the broker's admin user) to wait until each serves, and a receiver of
the copies the edges send (``--avatars``)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from pythonosc import osc_packet

from fanfive.control.edge.broker import Deployment
from fanfive.control.edge.nats_thread import NatsThread


def start_edge(d: Deployment, user: str, summary: Path, *args: str) -> subprocess.Popen[str]:
    """``fanfive edge`` as ``user`` (its stderr a pipe, read by :func:`finish`)."""
    credentials = str(d.credentials_file(user))
    command = [sys.executable, "-m", "fanfive.control.commands.cli", "edge", "--nats", d.url,
               "--credentials", credentials, "--summary", str(summary), *args]  # fmt: skip
    return subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def finish(p: subprocess.Popen[str], timeout: float = 60) -> str:
    """Wait for an edge to end; its log."""
    _, err = p.communicate(timeout=timeout)
    return err


class StatusWatch:
    """Every status message of every edge, as dicts, by user."""

    def __init__(self, d: Deployment) -> None:
        self.status: dict[str, list[dict[str, Any]]] = {}
        self._changed = threading.Condition()
        self.nats = NatsThread(d.url, d.credentials("admin"), "test-watch")

        async def on_status(msg: Any) -> None:
            doc = json.loads(msg.data)
            with self._changed:
                self.status.setdefault(doc["user"], []).append(doc)
                self._changed.notify_all()

        self.nats.call(self.nats.client.subscribe("fanfive.edge.*.status", cb=on_status))
        self.nats.call(self.nats.client.flush())

    def wait(self, users: list[str], timeout: float = 90.0) -> None:
        """Until each of ``users`` has said it serves."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not all(u in self.status for u in users):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"edges not serving: {set(users) - set(self.status)}")
                self._changed.wait(left)

    def close(self) -> None:
        self.nats.close()


def summary_of(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


class AvatarRoots:
    """Every ``/fanfive/avatar/{id}/Root/Pos`` received: (arrival, id, x, z)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.seen: list[tuple[float, str, float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            now = time.monotonic()
            for m in osc_packet.OscPacket(data).messages:
                address = m.message.address
                if address.endswith("/Root/Pos"):
                    pid = address.split("/")[3]
                    _, x, _, z = m.message.params[:4]
                    self.seen.append((now, pid, float(x), float(z)))

    def of(self, pid: str) -> np.ndarray:
        return np.array([(t, x, z) for t, p, x, z in list(self.seen) if p == pid])

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()
