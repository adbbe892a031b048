"""A browser participant whose edge dies carries on at another edge, at the same booth: two edges
with ``--web`` and each other as ``--peers``, a real tab on the first one's failover page,
which keeps the second edge's client loaded and connected in a hidden frame, not joined (the
second edge has no participant meanwhile); ``kill -9`` of the first edge mid-show; the page
joins the standby and shows it, under the same identity, and the copy (as both edges send it
with ``--avatars``) is back at the same booth, missing for no more than the issue's 1 s. The
figures: how long the copy was missing, and when the page's frame flipped (the page's main
thread, which software WebGL on a loaded machine stalls for seconds)."""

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
                tab.goto(pages[0])

                def copy_seen() -> str | None:
                    ids = {p for _, p, _, _ in list(roots.seen) if p.startswith("web-")}
                    return next((p for p in ids if len(roots.of(p)) > 60), None)

                pid = until(tab, copy_seen, "the tab's copy from the first edge", 300)
                token = tab.evaluate("window.fanfiveFailover.token")
                assert participant_id(token) == pid  # the page's identity names the participant
                assert re.fullmatch(r"web-[0-9a-f]{16}", pid)
                until(
                    tab,
                    lambda: tab.evaluate("window.fanfiveFailover.standby") == pages[1],
                    "the second edge's client standing by",
                )
                until(tab, lambda: frame_of(tab, pages[1]), "the standby's frame", 60)
                frame_of(tab, pages[1]).wait_for_load_state()
                # Its client connected and told its identity; loading it stalls the page's
                # main thread (tens of seconds in software WebGL at load 8): wait till it
                # answers, as a page would long before its edge dies.
                until(tab, lambda: answers_within(tab, 0.1), "the page answering again", 120)
                stood_by = watch.status["edge-2"][-1]
                before = roots.of(pid)[-1, 1:]
                killed_at, killed_epoch = time.monotonic(), time.time()
                edges[0].send_signal(signal.SIGKILL)  # kill -9, mid-show
                edges[0].wait()
                try:
                    until(
                        tab,
                        lambda: len(roots.of(pid)[roots.of(pid)[:, 0] > killed_at]) > 60,
                        "the tab's copy from the other edge",
                        120,
                    )
                except AssertionError as missing:  # what the page and the other edge knew
                    state = tab.evaluate("JSON.stringify(window.fanfiveFailover)")
                    rows = len(roots.of(pid)[roots.of(pid)[:, 0] > killed_at])
                    raise AssertionError(
                        f"{missing}: {rows} rows since the kill; the page's failover state "
                        f"{state}; edge-2's last status {watch.status['edge-2'][-1]}"
                    ) from None

                def said() -> bool:
                    frame = frame_of(tab, pages[1])
                    return frame is not None and frame.get_by_text(f"You are {pid}.").count() > 0

                until(tab, said, "the page naming the same participant", 120)
                end = time.monotonic()
                shown = tab.evaluate("window.fanfiveFailover.shown")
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
    assert (stood_by["participants"], stood_by["booths_resumed"]) == (0, 0), stood_by
    track = roots.of(pid)
    window = track[track[:, 0] > killed_at - 2.0]
    gaps = np.diff(np.concatenate([window[:, 0], [end]]))
    # The kill's gap: from the copy's last row before the kill to its first after it.
    at_kill = int(np.searchsorted(window[:, 0], killed_at, side="right")) - 1
    assert at_kill >= 0, "no copy of the tab in the 2 s before the kill"
    back = window[at_kill + 1, 0] - killed_at
    flip = shown[-1]
    assert flip["edge"] == pages[1], shown
    gap = (f"{pid} missing around the kill for {gaps[at_kill]:.2f} s (kill -9 -> the page chose "
           f"the standby {flip['decided'] / 1e3 - killed_epoch:.2f} s -> its copy back "
           f"{back:.2f} s; the page's frame flipped {flip['shown'] / 1e3 - killed_epoch:.2f} "
           f"s; longest gap anywhere {gaps.max():.2f} s)")  # fmt: skip
    figure(gap)
    assert gaps[at_kill] <= 1.0, gap  # the limit, at the kill ...
    assert gaps.max() <= 1.0, gap  # ... and anywhere else (a loaded machine stalls an edge)
    after = window[at_kill + 1 :, 1:]
    assert len(after) > 60
    np.testing.assert_allclose(after, np.broadcast_to(before, after.shape), atol=1e-4)
    final = summary_of(tmp_path / "e2.json")
    assert (final["booths_resumed"], final["booths_claimed"]) == (1, 0), logs[1][-3000:]


def answers_within(tab, seconds: float) -> bool:
    """Whether the page's main thread runs a script within ``seconds`` now."""
    start = time.monotonic()
    tab.evaluate("1")
    return time.monotonic() - start < seconds


def frame_of(tab, page: str):
    """The tab's frame of the edge whose page is ``page``, or None."""
    return next((f for f in tab.frames if f.url.startswith(page + "client")), None)
