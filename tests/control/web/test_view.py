"""``fanfive view`` on the demo's output: the stage at t = 5 s shows the 40 copies, and the
participant picker shows one participant's own view. What the page draws is checked twice,
independently of the viewer's code: the copies in the screenshot (orange blobs) and the copies
in the websocket frames the tab received, both against ``avatars.csv`` read here."""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from browser import (
    dismiss_notices,
    free_port,
    launch,
    recorded_frames,
    require_browser,
    screenshot_dir,
)

from fanfive.control.commands.cli import main
from fanfive.control.web.body import BONES
from fanfive.control.web.wire import decode

pytestmark = pytest.mark.slow
WAIT_MS = 120_000
SEEK_S = 5.0


def _copies_at(avatars: Path, t: float) -> dict[str, np.ndarray]:
    """Each copy's root at the last frame at or before ``t``, from the file itself."""
    with avatars.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if float(r["t"]) <= t + 1e-9]
    last = max(float(r["t"]) for r in rows)
    return {
        r["participant"]: np.array([float(r["root_x"]), float(r["root_z"])])
        for r in rows
        if float(r["t"]) == last
    }


def _drawn_copies(frames: list[bytes]) -> np.ndarray:
    """The bone positions (C, B, 3), three.js frame, of the last copies the tab was sent."""
    for raw in reversed(frames):
        window = decode(raw)
        for m in reversed(window.messages):
            update = (m.get("updates") or {}).get("batched_positions")
            if m.get("name") == "/copies" and update is not None:
                xyz = np.frombuffer(window.buffers[update["__binary_index"]], "<f4")
                return xyz.reshape(-1, len(BONES), 3)
    raise AssertionError("no copies in the tab's websocket frames")


def _orange_blobs(path: Path) -> int:
    """Copies in a screenshot: blobs of the copies' lit orange (the floor is grey, the hands
    blue, the performer purple), gaps within a copy closed, specks under a fifth of the
    median blob left out."""
    import cv2

    bgr = cv2.imread(str(path))
    assert bgr is not None, path
    image = bgr[:, :, ::-1].astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    mask = ((r > g) & (g > b) & (r - b > 25)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    area = cv2.connectedComponentsWithStats(mask)[2][1:, cv2.CC_STAT_AREA]
    return int(np.count_nonzero(area >= 0.2 * np.median(area))) if area.size else 0


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    from fanfive.control.commands.demo import run_demo

    out = tmp_path_factory.mktemp("view") / "demo"
    run_demo(out, crowd=40, progress=False)
    return out


@contextmanager
def _served(demo: Path, *options: str) -> Iterator[str]:
    """``fanfive view DEMO`` on a free port with ``options``: its URL, once up."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "fanfive.control", "view", str(demo), "--web", f"127.0.0.1:{port}",
         *options],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()  # type: ignore[arg-type]
    end = time.monotonic() + 120
    while not any("the view is at" in x for x in lines) and time.monotonic() < end:
        assert proc.poll() is None, "fanfive view stopped"
        time.sleep(0.2)
    url = re.search(r"the view is at (\S+)", "".join(lines))
    assert url, lines
    try:
        yield url[1]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture(scope="module")
def view(demo):
    require_browser()
    with _served(demo) as url:
        yield url


@pytest.fixture(scope="module")
def tab(view):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = launch(playwright)
        page = browser.new_page(viewport={"width": 1100, "height": 700})  # the panel clear
        page.set_default_timeout(WAIT_MS)
        frames = recorded_frames(page)
        page.goto(view)
        page.get_by_role("button", name="Play").wait_for(timeout=WAIT_MS)
        dismiss_notices(page)
        yield page, frames
        browser.close()


def test_a_bad_directory_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "csv"
    bad.mkdir()
    (bad / "avatars.csv").write_text("t,participant\n0.0,a\n")
    for given, says in (
        (tmp_path / "missing", "not a directory"),
        (tmp_path, "no avatars.csv"),
        (bad, "missing column 'root_x'"),
    ):
        assert main(["view", str(given), "--web", f"127.0.0.1:{free_port()}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err


def test_the_stage_at_5_s_shows_the_demos_40_copies(tab, demo):
    page, frames = tab
    expected = _copies_at(demo / "highfive" / "avatars.csv", SEEK_S)
    assert len(expected) == 40
    seek = page.locator("input[type=text]").first
    seek.click(force=True)  # a loaded machine's page is never still long enough to be "stable"
    seek.press("Control+a")
    seek.press_sequentially(f"{SEEK_S:g}")
    seek.press("Enter")
    page.get_by_text(re.compile(r"t = 5\.0 s\*?\*?, 40 copies")).wait_for(timeout=WAIT_MS)
    drawn = _drawn_copies(frames)
    assert len(drawn) == 40
    # each drawn copy's lowest bone midpoint stands over a root the file gives for t = 5 s
    feet = drawn[:, :, [0, 2]] * [1.0, -1.0]  # three.js z is fanfive's -z
    roots = np.array(list(expected.values()))
    nearest = np.linalg.norm(feet.mean(axis=1)[:, None] - roots[None], axis=-1).min(axis=1)
    assert nearest.max() < 0.5, nearest
    shot = screenshot_dir(demo) / "stage.png"
    page.wait_for_timeout(2000)
    page.screenshot(path=str(shot), timeout=WAIT_MS)
    # The websocket frames above are the exact count; the picture only shows the copies drawn
    # (two overlapping copies merge into one blob and a copy cut by the panel splits: 37-41
    # seen in runs of this test on a loaded machine).
    assert abs(_orange_blobs(shot) - 40) <= 3


def _pick_view(page, pid: str) -> None:
    """Choose ``pid`` in the page's View picker. The option gets its click as a DOM event, not
    from the mouse: under CI's load the picker's list was twice placed outside the viewport
    (Playwright: "element is outside of the viewport" for 120 s), where no mouse reaches it;
    what these tests check is the view the choice gives."""
    page.get_by_role("combobox", name="View").click()
    option = page.get_by_role("option", name=pid, exact=True)
    option.wait_for(state="visible")
    option.dispatch_event("click")


def test_the_picker_shows_one_participants_own_view(tab, demo):
    page, frames = tab
    pid = "p000003"
    root = _copies_at(demo / "highfive" / "avatars.csv", SEEK_S)[pid]
    _pick_view(page, pid)
    page.get_by_text(f"{pid}'s own view").wait_for(timeout=WAIT_MS)
    drawn = _drawn_copies(frames)
    assert len(drawn) == 1
    at = drawn[0, :, [0, 2]].T.mean(axis=0) * [1.0, -1.0]
    assert np.linalg.norm(at - root) < 0.5
    shot = screenshot_dir(demo) / "view_participant.png"
    page.wait_for_timeout(2000)
    page.screenshot(path=str(shot), timeout=WAIT_MS)
    assert 0 < _orange_blobs(shot) <= 2  # their copy only (an arm may part from the body)


def test_with_an_avatar_a_participants_own_view_shows_their_copy_as_it(tab, demo, tmp_path):
    """``fanfive view DIR --avatar``: the participant's view draws the avatar (a VRM 1.0 file
    pygltflib writes) with its hips over the participant's copy, and no capsules."""
    pytest.importorskip("pygltflib", reason="pygltflib writes the test's VRM file")
    from humanoid_files import write_humanoid

    avatar = write_humanoid(tmp_path / "me.vrm", "1")
    pid = "p000003"
    with _served(demo, "--avatar", str(avatar.path)) as url:
        page = tab[0].context.browser.new_page(viewport={"width": 1100, "height": 700})
        page.set_default_timeout(WAIT_MS)
        frames = recorded_frames(page)
        page.goto(url)
        page.get_by_role("button", name="Play").wait_for(timeout=WAIT_MS)
        _pick_view(page, pid)
        page.get_by_text(f"{pid}'s own view").wait_for(timeout=WAIT_MS)
        page.wait_for_timeout(2000)
        page.close()
    hips, hidden, meshes = None, False, 0
    for raw in frames:
        for m in decode(raw).messages:
            meshes += m.get("type") == "SkinnedMeshMessage" and m.get("name") == "/avatar"
            if m.get("type") == "SetBonePositionMessage" and m.get("bone_index") == 0:
                hips = np.array(m["position"])  # bone 0 is the hips (BONE_NAMES order)
            if m.get("type") == "SetSceneNodeVisibilityMessage" and m.get("name") == "/copies":
                hidden = not m["visible"]  # the last word counts
    assert meshes == 1 and hips is not None and hidden
    root = _copies_at(demo / "highfive" / "avatars.csv", SEEK_S)[pid]  # the copy keeps its booth
    assert np.hypot(hips[0] - root[0], -hips[2] - root[1]) < 0.5
