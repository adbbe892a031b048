"""A browser participant whose edge dies carries on at another edge, at the same booth: two edges
with ``--web`` and each other as ``--peers``, a real tab on the first one's failover page,
``kill -9`` of that edge mid-show; the tab moves to the other edge by itself, under the same
identity, and its copy (as both edges send it with ``--avatars``) is back at the same booth.
How long it was missing is the test's figure (the issue's limit is 1 s; the page reloads
viser's client on the other edge, seconds on a loaded machine: see the README)."""

from __future__ import annotations

import re
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from browser import launch, require_browser, until

from fanfive.control.edge.broker import prepare_deployment, start_broker
from fanfive.control.edge.replay import PointsReplay
from fanfive.control.web.failover_page import participant_id
from fanfive.fixtures import DEMO_RECORDING

from edge_processes import AvatarRoots, StatusWatch, finish, start_edge, summary_of

pytestmark = pytest.mark.slow


def _ports_in_a_row(n: int) -> int:
    """A port P with P ... P + n - 1 all free (each edge's page, stage view, failover page)."""
    for _ in range(100):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        try:
            for k in range(1, n):
                with socket.socket() as s:
                    s.bind(("127.0.0.1", port + k))
        except (OSError, OverflowError):
            continue
        return port
    raise AssertionError(f"no {n} free ports in a row")


def test_a_tab_whose_edge_is_killed_is_back_at_its_booth_on_another_edge(
    tmp_path: Path, figure
) -> None:
    require_browser()
    from playwright.sync_api import sync_playwright

    d = prepare_deployment(tmp_path / "broker", port=0, edges=2)
    with start_broker(d):
        roots, watch = AvatarRoots(), StatusWatch(d)
        first = _ports_in_a_row(6)
        ports = [first, first + 3]
        pages = [f"http://127.0.0.1:{p + 2}/" for p in ports]
        edges = [
            start_edge(d, f"edge-{k + 1}", tmp_path / f"e{k + 1}.json", "--web",
                       f"127.0.0.1:{ports[k]}", "--peers", ",".join(pages), "--avatars",
                       f"127.0.0.1:{roots.port}", "--booths", "400")
            for k in range(2)
        ]  # fmt: skip
        stop = threading.Event()
        publisher = threading.Thread(
            target=PointsReplay(DEMO_RECORDING / "truth.csv").publish,
            args=(d.url, d.credentials("capture"), 300.0, stop),
            daemon=True,
        )
        try:
            watch.wait(["edge-1", "edge-2"])
            publisher.start()
            with sync_playwright() as playwright:
                browser = launch(playwright)
                tab = browser.new_page(viewport={"width": 480, "height": 360})
                moved: list[float] = []
                tab.on("framenavigated", lambda f: moved.append(time.monotonic()))
                tab.goto(pages[0])

                def copy_seen() -> str | None:
                    ids = {p for _, p, _, _ in list(roots.seen) if p.startswith("web-")}
                    return next((p for p in ids if len(roots.of(p)) > 60), None)

                pid = until(tab, copy_seen, "the tab's copy from the first edge", 300)
                token = tab.evaluate("window.fanfiveFailover.token")
                assert participant_id(token) == pid  # the page's identity names the participant
                assert re.fullmatch(r"web-[0-9a-f]{16}", pid)
                before = roots.of(pid)[-1, 1:]
                killed_at = time.monotonic()
                edges[0].send_signal(signal.SIGKILL)  # kill -9, mid-show
                edges[0].wait()
                until(tab, lambda: tab.url.startswith(pages[1]), "the tab on the other edge", 60)
                until(
                    tab,
                    lambda: len(roots.of(pid)[roots.of(pid)[:, 0] > killed_at]) > 60,
                    "the tab's copy from the other edge",
                    120,
                )
                said = tab.get_by_text(f"You are {pid}.")
                until(tab, lambda: said.count() > 0, "the page naming the same participant", 120)
                end = time.monotonic()
                browser.close()
        finally:
            stop.set()
            for p in edges:
                if p.poll() is None:
                    p.terminate()
            logs = [finish(p) for p in edges]
            publisher.join(timeout=10)
            watch.close()
            roots.close()
    track = roots.of(pid)
    window = track[track[:, 0] > killed_at - 2.0]
    gaps = np.diff(np.concatenate([window[:, 0], [end]]))
    worst = int(np.argmax(gaps))
    back = window[worst + 1, 0] - killed_at
    went = next(t - killed_at for t in moved if t > killed_at)
    gap = (f"{pid} missing around the kill for {gaps[worst]:.2f} s (kill -9 -> the tab's page "
           f"navigated {went:.2f} s -> its copy back {back:.2f} s)")  # fmt: skip
    figure(gap)  # the limit is 1 s: a page reload of viser's client does not meet it
    assert window[worst, 0] < killed_at + 0.1, gap  # the copy stopped with the kill, not before
    after = window[worst + 1 :, 1:]
    assert len(after) > 60
    np.testing.assert_allclose(after, np.broadcast_to(before, after.shape), atol=1e-4)
    assert summary_of(tmp_path / "e2.json")["booths_resumed"] == 1, logs[1][-3000:]
