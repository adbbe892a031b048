"""Edge processes for the edge tests: ``fanfive edge`` started as a user would, and a watcher
of the edges' status subjects (the broker's admin user) to wait until each serves."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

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
