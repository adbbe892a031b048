"""Eight tabs on one show at once (functional, never timed): each sees exactly one copy, its
own. Every websocket frame each tab received is recorded and decoded: none names a scene node
but the tab's own, every copy it was sent is one copy standing at the tab's own booth (from
``avatars.csv``), and no text it was sent names another participant."""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import numpy as np
import pytest
from browser import launch, live_show, page_url, require_browser, until, wait

from fanfive.control.web.body import BONES
from fanfive.control.web.wire import decode, given_id

pytestmark = pytest.mark.slow
TABS = int(os.environ.get("FANFIVE_TABS", "8"))
SOURCE = "synthetic:seconds=400,fps=15,size=480x270,script=session,mjpeg=85"
OWN_NODES = {"/floor", "/copy", "/hand", "/hand/ball"}
"""Everything a participant's scene holds."""
VISER_NODES = {None, "", "/WorldAxes"}
"""Messages naming no node, viser's scene root and its world axes."""
WAIT_MS = 120_000


def _roots(avatars: Path) -> dict[str, np.ndarray]:
    """Every copy's floor spot (x, z), the last the file gives."""
    out: dict[str, np.ndarray] = {}
    with avatars.open(newline="") as f:
        for r in csv.DictReader(f):
            out[r["participant"]] = np.array([float(r["root_x"]), float(r["root_z"])])
    return out


def _recorder(frames: list[bytes]):
    """A page's websocket handler appending every binary frame it receives to ``frames``."""

    def record(ws) -> None:
        ws.on("framereceived", lambda p: frames.append(p) if isinstance(p, bytes) else None)

    return record


def _copies(raw: bytes) -> list[np.ndarray]:
    """The bone positions (B, 3), three.js frame, of every ``/copy`` update in a frame."""
    window = decode(raw)
    out = []
    for m in window.messages:
        update = (m.get("updates") or {}).get("batched_positions")
        if m.get("name") == "/copy" and update is not None:
            xyz = np.frombuffer(window.buffers[update["__binary_index"]], "<f4")
            out.append(xyz.reshape(-1, 3))
    return out


def _given_id(frames: list[bytes]) -> str | None:
    """The id the page gave a tab, from the text it was sent."""
    for raw in list(frames):
        for m in decode(raw).messages:
            if pid := given_id(m):
                return pid
    return None


@pytest.mark.skipif(
    os.environ.get("FANFIVE_HEAVY_BROWSER") != "1",
    reason="8 chromium tabs rendering in software on 2 cores: in CI (load ~4) no tab got its id "
    "in 600 s; run with FANFIVE_HEAVY_BROWSER=1 (passed alone in 5 min 39 s)",
)
def test_eight_tabs_each_see_only_their_own_copy(tmp_path):
    require_browser()
    from playwright.sync_api import sync_playwright

    rec = tmp_path / "rec"
    with live_show(SOURCE, rec, "--seconds", "300") as (_, lines), sync_playwright() as pw:
        url = page_url(lines)
        browser = launch(pw)
        context = browser.new_context(viewport={"width": 160, "height": 120})  # one cache
        context.set_default_timeout(WAIT_MS)
        tabs = []
        for _ in range(TABS):
            page = context.new_page()
            frames: list[bytes] = []
            page.on("websocket", _recorder(frames))
            page.goto(url)
            tabs.append((page, frames))
        ids = [until(page, lambda fr=fr: _given_id(fr), "a tab's id") for page, fr in tabs]
        assert len(set(ids)) == TABS
        avatars = rec / "avatars.csv"
        wait(lambda: avatars.is_file() and set(ids) <= set(_roots(avatars)), "all eight copies")
        # every tab has been sent its copy a few times since
        sent = [0] * TABS

        def copies_sent() -> bool:
            for k, (_, fr) in enumerate(tabs):
                sent[k] = sum(len(_copies(raw)) for raw in fr)
            return min(sent) > 5

        until(tabs[0][0], copies_sent, "every tab's copy sent a few times")
        roots = _roots(avatars)
        for (page, frames), pid in zip(tabs, ids, strict=True):
            page.close()
            others = [p for p in ids if p != pid]
            copies = 0
            for raw in frames:
                window = decode(raw)
                for m in window.messages:
                    name = m.get("name")
                    assert name in OWN_NODES | VISER_NODES, (pid, name)
                    text = str({k: v for k, v in m.items() if "__binary_index" not in str(v)})
                    assert not any(re.search(rf"\b{o}\b", text) for o in others), (pid, text)
                    update = (m.get("updates") or {}).get("batched_positions")
                    if name == "/copy" and update is not None:
                        xyz = np.frombuffer(window.buffers[update["__binary_index"]], "<f4")
                        bones = xyz.reshape(-1, 3)
                        assert len(bones) == len(BONES), (pid, len(bones))  # one copy
                        at = bones[:, [0, 2]].mean(axis=0) * [1.0, -1.0]  # three.js z is -z
                        distance = {p: np.linalg.norm(at - r) for p, r in roots.items()}
                        assert min(distance, key=distance.get) == pid, (pid, distance)
                        copies += 1
            assert copies > 5, pid
        browser.close()
