"""``kill -9`` of one edge mid-show, a new edge started, participants driven by a process of
their own (not the killed edge's crowd): they reconnect to another edge, their copies come back
at the same booths, none missing for more than 1 s, and no two copies share a spot."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fanfive.control.edge.broker import Broker, Deployment
from fanfive.control.edge.replay import PointsReplay
from fanfive.fixtures import DEMO_RECORDING

from edge_processes import AvatarRoots, StatusWatch, finish, start_edge, summary_of

pytestmark = pytest.mark.slow

DRIVEN = 8
DRIVER = Path(__file__).resolve().parents[2] / "osc_participants_driver.py"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_killed_edge_participants_resume_at_their_booths(
    deployment: Deployment, broker: Broker, tmp_path: Path
) -> None:
    replay = PointsReplay(DEMO_RECORDING / "truth.csv")
    roots = AvatarRoots()
    watch = StatusWatch(deployment)
    ports = [_free_udp_port(), _free_udp_port()]
    avatars = f"127.0.0.1:{roots.port}"
    a, b = (
        start_edge(deployment, f"edge-{k + 1}", tmp_path / f"e{k + 1}.json",
                   "--listen", f"127.0.0.1:{ports[k]}", "--avatars", avatars, "--booths", "400")
        for k in range(2)
    )  # fmt: skip
    stop = threading.Event()
    publisher = threading.Thread(
        target=replay.publish,
        args=(deployment.url, deployment.credentials("capture"), 120.0, stop),
        daemon=True,
    )
    driver = c = None
    try:
        watch.wait(["edge-1", "edge-2"])
        publisher.start()
        driver = subprocess.Popen(
            [sys.executable, str(DRIVER), "60", str(DRIVEN), ",".join(map(str, ports))],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        pids = [f"drv{k:02d}" for k in range(DRIVEN)]
        deadline = time.monotonic() + 60
        while not all(len(roots.of(p)) > 30 for p in pids):
            assert time.monotonic() < deadline, "copies did not all appear"
            time.sleep(0.2)
        before = {p: roots.of(p)[-1, 1:] for p in pids}
        killed_at = time.monotonic()
        a.send_signal(signal.SIGKILL)  # kill -9, mid-show
        a.wait()
        c = start_edge(deployment, "edge-3", tmp_path / "e3.json", "--crowd", "30",
                       "--avatars", avatars)  # fmt: skip
        watch.wait(["edge-3"])
        time.sleep(3.0)
        end = time.monotonic()
    finally:
        stop.set()
        for p in (driver, b, c):
            if p is not None and p.poll() is None:
                p.terminate()
        logs = [finish(p) for p in (b, c) if p is not None]
        if driver is not None:
            moves = driver.communicate(timeout=10)[0]
        publisher.join(timeout=10)
        watch.close()
        roots.close()
    moved = [line.split()[1] for line in moves.splitlines() if line.startswith("moved")]
    on_a = [p for k, p in enumerate(pids) if k % 2 == 0]
    assert sorted(moved) == on_a, moves  # the killed edge's participants moved, no one else
    for p in pids:
        track = roots.of(p)
        window = track[track[:, 0] > killed_at - 2.0]
        gaps = np.diff(np.concatenate([window[:, 0], [end]]))
        assert gaps.max() <= 1.0, f"{p} missing for {gaps.max():.2f} s"
        after = track[track[:, 0] > killed_at + 1.5, 1:]
        assert len(after) > 10
        np.testing.assert_allclose(after, np.broadcast_to(before[p], after.shape), atol=1e-4)
        print(f"{p}: longest gap around the kill {gaps.max():.2f} s")
    # No two copies on one spot: the driven participants and the new edge's crowd.
    latest: dict[str, tuple[float, float]] = {}
    for t, p, x, z in roots.seen:
        if t > end - 1.0:
            latest[p] = (round(x, 4), round(z, 4))
    assert len(latest) == DRIVEN + 30, sorted(latest)
    assert len(set(latest.values())) == len(latest)
    resumed = summary_of(tmp_path / "e2.json")["booths_resumed"]
    assert resumed == len(on_a), logs[0][-3000:]  # the booths came back from the bucket
