"""How the page sends a tab its copy, read off the tab's websocket (no browser): each frame is
one update carrying the bones' positions and rotations (the lengths only when they change),
the bone positions are those of the joints it was given, and a page that falls behind draws
the newest frame, never a queue of stale ones."""

from __future__ import annotations

import asyncio
import threading
import time

import numpy as np
import pytest
from protocol_client import first, joining

from fanfive.control.web.body import bone_instances
from fanfive.control.web.page import NewestFrame, ParticipantsPage
from fanfive.control.web.wire import decode, given_id
from fanfive.pose.body.skeleton import BONE_NAMES


def test_a_frame_that_comes_before_the_last_was_drawn_replaces_it_on_the_loops_thread():
    loop = asyncio.new_event_loop()
    runner = threading.Thread(target=loop.run_forever, daemon=True)
    runner.start()
    busy, drawn = threading.Event(), []
    loop.call_soon_threadsafe(busy.wait)  # the loop is busy sending, say
    frames = NewestFrame(loop, lambda frame: drawn.append((frame, threading.get_ident())))
    for k in range(5):
        frames.put(k)
    busy.set()
    end = time.monotonic() + 10
    while not drawn and time.monotonic() < end:
        time.sleep(0.01)
    frames.put(5)
    while len(drawn) < 2 and time.monotonic() < end:
        time.sleep(0.01)
    loop.call_soon_threadsafe(loop.stop)
    runner.join(timeout=5)
    assert drawn == [(4, runner.ident), (5, runner.ident)]


def _copy_updates(ws, count: int, timeout: float = 30.0) -> list[tuple[dict, list[bytes]]]:
    """The next ``count`` updates of ``/copy``'s bones the tab receives, each with its
    window's buffers."""
    found: list[tuple[dict, list[bytes]]] = []
    end = time.monotonic() + timeout
    while len(found) < count and time.monotonic() < end:
        try:
            raw = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(raw, bytes):
            window = decode(raw)
            for m in window.messages:
                if m.get("name") == "/copy" and "batched_positions" in (m.get("updates") or {}):
                    found.append((m["updates"], window.buffers))
    return found


def _array(update: dict, name: str, buffers: list[bytes], columns: int) -> np.ndarray:
    return np.frombuffer(buffers[update[name]["__binary_index"]], np.float32).reshape(-1, columns)


@pytest.mark.slow
def test_each_frame_is_one_update_with_the_bones_of_the_joints_it_was_given():
    sent: list[tuple] = []
    page = ParticipantsPage("127.0.0.1", 0, sent.append, max_participants=4)
    frames = NewestFrame(page.server.get_event_loop(), lambda frame: page.show(*frame))
    try:
        with joining(page.port) as ws:
            pid = first(ws, given_id, "the tab's id")
            assert pid == "web-0"
            rng = np.random.default_rng(3)
            stand = rng.normal(size=(len(BONE_NAMES), 3)).astype(np.float32)
            moved = stand.copy()
            moved[:, 0] += 0.5  # the copy steps sideways: same bone lengths
            ids = ("web-9", pid)  # another's copy rides along in the frame: not sent
            for joints in (stand, moved):
                frames.put((ids, np.stack([-joints, joints]), np.zeros(2, int)))
                [(update, buffers)] = _copy_updates(ws, 1)
                positions, wxyzs, _ = bone_instances(joints[None])
                bones = len(positions[0])
                got = _array(update, "batched_positions", buffers, 3)
                np.testing.assert_allclose(got, positions[0], atol=1e-6)
                np.testing.assert_allclose(
                    _array(update, "batched_wxyzs", buffers, 4), wxyzs[0], atol=1e-6
                )
                assert got.shape == (bones, 3)
                if joints is stand:
                    assert "batched_scales" in update
                else:
                    assert "batched_scales" not in update
    finally:
        page.stop()


@pytest.mark.slow
def test_load_clients_in_several_processes_each_get_an_id_and_their_own_copies():
    from fanfive.control.web.load import CLIENTS_PER_PROCESS, ClientsPlan, copy_digests, run_clients

    n = CLIENTS_PER_PROCESS + 2  # two processes
    page = ParticipantsPage("127.0.0.1", 0, lambda message: None, max_participants=n)
    frames = NewestFrame(page.server.get_event_loop(), lambda frame: page.show(*frame))
    digests: dict[str, set[bytes]] = {}
    try:
        clients, report = run_clients(ClientsPlan(page.port, n, 1.0, 0.5, 1.0, join_s=120))
        rng = np.random.default_rng(5)
        while not report.poll(0.05):
            ids = tuple(page.ids)
            if ids:
                joints = rng.normal(size=(len(ids), len(BONE_NAMES), 3)).astype(np.float32)
                for pid, digest in zip(ids, copy_digests(joints), strict=True):
                    digests.setdefault(pid, set()).add(digest)
                frames.put((ids, joints, np.zeros(len(ids), int)))
        (a, b), records = report.recv()
        clients.join(timeout=10)
    finally:
        page.stop()
    assert len(clients.processes) == 2 and b - a == pytest.approx(1.0)
    errors = [r.error for r in records if r.error]
    assert sorted(r.pid for r in records) == sorted(f"web-{k}" for k in range(n)), errors
    for r in records:  # every update a client got was one of its own copies
        assert r.digests and set(r.digests) <= digests[r.pid]
    # One client closes at the window's end, the first given its id; the rest linger.
    closed = [r for r in records if not np.isnan(r.closed_at)]
    assert len(closed) == 1 and closed[0].closed_at >= b
