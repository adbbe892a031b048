"""One publisher and two edges through the test's own broker (a shorter show than the bench's):
every edge receives every performer frame in order, none lost; the hop is timed; malformed
messages are counted and ignored; a broker lost mid-show leaves the edges holding the last
frame, saying so, and they reconnect."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fanfive.control.edge.broker import Broker, Deployment, start_broker
from fanfive.control.edge.edge import FRAME_LOOP_NICE
from fanfive.control.edge.nats_thread import NatsThread
from fanfive.control.edge.replay import PointsReplay
from fanfive.control.edge.subjects import PERFORMER_FRAMES
from fanfive.control.live.thread_priority import LATENCY_SLICE_S, shorten_time_slice, time_slice
from fanfive.fixtures import DEMO_RECORDING

from edge_processes import StatusWatch, finish, start_edge, summary_of

pytestmark = pytest.mark.slow

SHOW_S = 6.0


def _kernel_grants_slices() -> bool:
    """This kernel grants a thread its own time slice (Linux 6.12 on): a thread of the test's
    asks (not the main one, whose slice the processes it starts would inherit)."""
    granted: list[bool] = []
    asker = threading.Thread(target=lambda: granted.append(shorten_time_slice()))
    asker.start()
    asker.join()
    return granted == [True]


CUSTOM_SLICES = _kernel_grants_slices()


@pytest.fixture(scope="module")
def replay() -> PointsReplay:
    return PointsReplay(DEMO_RECORDING / "truth.csv", rate_hz=60.0)


def _thread_slices(pid: int) -> dict[int, float | None]:
    """Each thread's time slice (seconds) of process ``pid``."""
    return {int(t.name): time_slice(int(t.name)) for t in Path(f"/proc/{pid}/task").iterdir()}


def _thread_nice_levels(pid: int) -> dict[int, int]:
    """Each thread's nice level of process ``pid`` (Linux's /proc: field 19 of ``stat``)."""
    levels = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        levels[int(task.name)] = int(fields[16])
    return levels


def test_every_edge_gets_every_frame_in_order(
    deployment: Deployment, broker: Broker, replay: PointsReplay, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    watch = StatusWatch(deployment)
    users = ["edge-1", "edge-2"]
    summaries = {u: tmp_path / f"{u}.json" for u in users}
    edges = [
        start_edge(deployment, u, summaries[u], "--crowd", "40", "--seconds", str(SHOW_S + 40))
        for u in users
    ]
    try:
        watch.wait(users)
        for e in edges:  # the frame loop yields the cores to the thread that stamps arrivals
            nice = _thread_nice_levels(e.pid)
            assert nice[e.pid] == min(19, os.nice(0) + FRAME_LOOP_NICE)
            assert os.nice(0) in nice.values()
            if CUSTOM_SLICES:  # the NATS thread takes a frame when it comes, the broker too
                slices = _thread_slices(e.pid)
                assert slices[e.pid] != LATENCY_SLICE_S
                assert LATENCY_SLICE_S in slices.values()
        if CUSTOM_SLICES:
            assert set(_thread_slices(broker.process.pid).values()) == {LATENCY_SLICE_S}
        junk = NatsThread(deployment.url, deployment.credentials("capture"), "test-junk")
        stop = threading.Event()

        def malformed() -> None:  # three bad messages in the middle of the show
            time.sleep(SHOW_S / 2)
            for data in (b"", b"not a frame", b"F5PF" + bytes(228)):
                junk.publish(PERFORMER_FRAMES, data)

        threading.Thread(target=malformed, daemon=True).start()
        published = replay.publish(deployment.url, deployment.credentials("capture"), SHOW_S, stop)
        junk.close()
        time.sleep(1.0)
    finally:
        for e in edges:
            e.terminate()
        logs = [finish(e) for e in edges]
        watch.close()
    assert published == int(SHOW_S * 60)
    for u, log in zip(users, logs, strict=True):
        s = summary_of(summaries[u])
        assert (s["first_seq"], s["last_seq"]) == (0, published - 1), log[-2000:]
        assert (s["received"], s["lost"], s["out_of_order"]) == (published, 0, 0)
        assert s["malformed"] == 3
        assert s["processed"] > 0 and s["seated"] == 40 and s["failed"] == 0
        assert math.isfinite(s["hop_p95_ms"]) and 0 < s["hop_p50_ms"] <= s["hop_p95_ms"]
        print(f"{u}: hop p50 {s['hop_p50_ms']:.2f} ms p95 {s['hop_p95_ms']:.2f} ms, "
              f"{s['processed']} of {published} frames processed")  # fmt: skip


def test_broker_lost_mid_show_edges_hold_then_reconnect(
    deployment: Deployment, replay: PointsReplay, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    broker = start_broker(deployment)
    watch = StatusWatch(deployment)
    summary = tmp_path / "edge-1.json"
    edge = start_edge(deployment, "edge-1", summary, "--crowd", "5", "--seconds", "60")
    try:
        watch.wait(["edge-1"])
        watch.close()
        replay.publish(deployment.url, deployment.credentials("capture"), 2.0)
        broker.process.kill()  # the broker dies mid-show
        broker.process.wait()
        time.sleep(2.0)
        broker = start_broker(deployment)  # and comes back, same port, same credentials
        watch = StatusWatch(deployment)
        watch.wait(["edge-1"])  # the edge has reconnected (its status comes through again)
        watch.close()
        replay.publish(deployment.url, deployment.credentials("capture"), 3.0)
        time.sleep(0.5)
    finally:
        edge.terminate()
        log = finish(edge)
        broker.stop()
    s = summary_of(summary)
    lost = log.index("lost: holding the last performer frame; reconnecting")
    held = log.index("holding the last performer frame (frame")
    back = log.index("broker nats://")
    assert lost > 0 and held > 0 and back >= 0
    assert "back after" in log and "performer stream back" in log
    # The second publisher's frames arrived after the reconnect, as a new stream, and ran.
    assert s["restarts"] == 1 and s["first_seq"] == 0 and s["last_seq"] == 3 * 60 - 1, s
    assert s["processed"] > 0


def test_live_show_publishes_every_processed_frame_to_an_edge(
    deployment: Deployment, broker: Broker, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    """The user's path: ``fanfive live … --publish`` (calibrating from the synthetic
    performer's A-pose) and ``fanfive edge``: the edge gets every frame the show processed,
    the calibration from the stage bucket, and runs its crowd's copies on the poses."""
    watch = StatusWatch(deployment)
    summary = tmp_path / "edge-1.json"
    edge = start_edge(deployment, "edge-1", summary, "--crowd", "3", "--seconds", "120")
    try:
        watch.wait(["edge-1"])
        show = subprocess.run(
            [sys.executable, "-m", "fanfive.control", "-q", "live",
             "synthetic:seconds=5,fps=30,size=480x270,pitch=6,seed=2,script=session",
             "--publish", deployment.url, "--publish-credentials",
             str(deployment.credentials_file("capture"))],
            capture_output=True, text=True, timeout=180,
        )  # fmt: skip
        time.sleep(1.0)
    finally:
        edge.terminate()
        log = finish(edge)
        watch.close()
    assert show.returncode == 0, show.stderr
    processed = int(re.search(r"(\d+) processed", show.stdout)[1])  # type: ignore[index]
    s = summary_of(summary)
    assert (s["received"], s["lost"], s["out_of_order"]) == (processed, 0, 0), log[-2000:]
    assert "performer's calibration: revision" in log
    assert s["processed"] > 0 and s["seated"] == 3 and s["failed"] == 0
