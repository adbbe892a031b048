"""A browser tab joins a live show as a participant: the page works with nothing but loopback,
draws the tab's own copy, and the copy turns to face the tab when it walks sideways.

The show is ``fanfive live`` on the synthetic performer, recording, with ``--web``; what the
copy did is read from the recording's ``avatars.csv`` and where the tab's head was from its
``participants.csv``."""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from browser import (
    dismiss_notices,
    free_port,
    launch,
    recorded_frames,
    require_browser,
    screenshot_dir,
    until,
    wait,
)

pytestmark = pytest.mark.slow

SOURCE = "synthetic:seconds=400,fps=20,size=640x360,script=session,mjpeg=85"
"""The synthetic performer as an MJPEG webcam sends it (so recording it costs next to nothing)."""
STAGE: tuple[str, str] = ("", "")  # the stage view's URL and operator token, from the show
SHOW: subprocess.Popen[str] | None = None  # the show's process
LOG: list[str] = []  # what the show wrote to stderr so far
TAB_FRAMES: list[bytes] = []  # every binary websocket frame the participant's tab received


def _rows(path: Path, participant: str) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("participant") == participant]


@pytest.fixture(scope="module")
def show(tmp_path_factory, request):
    """The show, its page's URL and its recording directory."""
    require_browser()
    rec = tmp_path_factory.mktemp("web") / "rec"
    port = free_port()
    command = [sys.executable, "-m", "fanfive.control", "live", SOURCE, "--record", str(rec),
               "--web", f"127.0.0.1:{port}", "--seconds", "300"]  # fmt: skip
    proc = subprocess.Popen(
        command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True).start()
    try:
        wait(lambda: any("the page is at" in line for line in lines), "the page")
        text = "".join(lines)
        url = re.search(r"the page is at (\S+)", text)[1]
        stage = re.search(r"stage view: (\S+) \(operator token (\S+)\)", text)
        request.module.STAGE = stage[1], stage[2]
        request.module.SHOW = proc
        request.module.LOG = lines
        yield url, rec
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def tab(show, request):
    """One tab on the page, joined, with every request it made (and every websocket frame it
    received: ``TAB_FRAMES``)."""
    from playwright.sync_api import sync_playwright

    url, rec = show
    with sync_playwright() as playwright:
        browser = launch(playwright)
        page = browser.new_page(viewport={"width": 640, "height": 720})
        requests: list[str] = []
        page.on("request", lambda r: requests.append(r.url))
        request.module.TAB_FRAMES = recorded_frames(page)
        page.goto(url)
        wait(lambda: _rows(rec / "avatars.csv", "web-0"), "the tab's copy in avatars.csv")
        page.wait_for_timeout(3000)  # the copy reaches the page and is drawn
        yield page, requests, rec
        browser.close()


def test_the_page_needs_nothing_but_loopback_and_draws_the_copy(tab, tmp_path):
    page, requests, _ = tab

    def local(url: str) -> bool:  # blob: and data: URLs are made inside the page
        parsed = urlparse(url)
        return parsed.scheme in ("blob", "data") or parsed.hostname == "127.0.0.1"

    assert requests and all(local(u) for u in requests), requests
    dismiss_notices(page)
    page.wait_for_timeout(1000)  # the notice slides away
    shot = screenshot_dir(tmp_path) / "participant.png"
    page.screenshot(path=str(shot), timeout=120_000)
    import cv2

    image = cv2.imread(str(shot))[:, :, ::-1].astype(int)  # RGB
    # the copy's orange, lit: red over green over blue (the floor and the panels are grey, the
    # hand's handle red over blue or green over red)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    copy = (r > g) & (g > b) & (r - b > 25)
    assert copy.sum() > 3000, copy.sum()
    xs = np.nonzero(copy)[1]
    assert 160 < xs.mean() < 480  # the camera starts facing its copy


def test_walking_a_metre_sideways_turns_the_copy_to_face_the_tab_within_a_second(tab):
    page, _, rec = tab
    heads = rec / "participants.csv"

    def head() -> np.ndarray:
        last = _rows(heads, "web-0")[-1]
        return np.array([float(last[k]) for k in ("head_x", "head_y", "head_z")])

    start = head()
    began = float(_rows(heads, "web-0")[-1]["t"])
    page.mouse.move(320, 240)
    page.keyboard.down("d")
    try:
        wait(lambda: np.hypot(*(head() - start)[[0, 2]]) >= 1.0, "the head to move 1 m", 60)
    finally:
        page.keyboard.up("d")

    def settled() -> bool:  # the head has not moved for 2 s (a camera may coast)
        rows = _rows(heads, "web-0")
        t = float(rows[-1]["t"])
        recent = [r for r in rows if float(r["t"]) >= t - 2.0]
        if float(recent[0]["t"]) > t - 1.9:
            return False
        xs = np.array([[float(r[k]) for k in ("head_x", "head_y", "head_z")] for r in recent])
        return bool(np.ptp(xs, axis=0).max() < 0.01)

    wait(settled, "the head to stand still", 60)
    walked = _rows(heads, "web-0")
    at = np.array([[float(r[k]) for k in ("t", "head_x", "head_y", "head_z")] for r in walked])
    final = at[-1, 1:]
    assert abs(final[1] - start[1]) < 0.05  # sideways, not up or down
    # the tab stood still from here on: its copy must face it from a second later
    still = at[np.flatnonzero(np.linalg.norm(at[:, 1:] - final, axis=1) > 0.01)[-1] + 1, 0]
    rows = [r for r in _rows(rec / "avatars.csv", "web-0") if float(r["t"]) >= still + 1.0]
    assert rows, "no copy rows a second after the tab stopped"
    for r in rows:
        root = np.array([float(r["root_x"]), float(r["root_z"])])
        facing = math.atan2(final[0] - root[0], final[2] - root[1])
        error = (float(r["body_yaw"]) - facing + math.pi) % (2 * math.pi) - math.pi
        assert abs(math.degrees(error)) < 10, (r["t"], math.degrees(error))
    before = [r for r in _rows(rec / "avatars.csv", "web-0") if float(r["t"]) <= began]
    turned = float(rows[-1]["body_yaw"]) - float(before[-1]["body_yaw"])
    assert abs(math.degrees((turned + math.pi) % (2 * math.pi) - math.pi)) > 20  # it did turn


def test_a_hand_held_out_meets_the_copys_and_the_page_counts_it(tab):
    page, _, rec = tab
    page.get_by_role("button", name="High-five!").click()
    events = rec / "events.csv"
    wait(lambda: _rows(events, "web-0"), "a high-five of the tab in events.csv", 90)

    def counted() -> int | None:
        shown = re.search(r"High-fives: (\d+)", page.inner_text("body"))
        return int(shown[1]) if shown else None

    # the page shows what events.csv holds (both go on counting while the performer pushes)
    wait(lambda: counted() == len(_rows(events, "web-0")), "the counter to match", 30)
    assert counted() >= 1


def test_the_stage_view_shows_nothing_without_the_operator_token_and_every_copy_with_it(tab):
    page, _, _ = tab
    stage_url, token = STAGE
    stage = page.context.browser.new_page(viewport={"width": 640, "height": 720})
    stage.goto(stage_url)
    stage.get_by_role("button", name="Enter").wait_for(timeout=60_000)
    assert "copies" not in stage.inner_text("body")
    stage.get_by_role("textbox").first.fill(token[::-1] + "x")
    stage.get_by_role("button", name="Enter").click()
    stage.get_by_text("Wrong token").wait_for(timeout=30_000)
    assert "copies" not in stage.inner_text("body")
    stage.get_by_role("textbox").first.fill(token)
    stage.get_by_role("button", name="Enter").click()
    stage.get_by_text(re.compile(r"t = [\d.]+ s\*?\*?, 1 copies")).wait_for(timeout=60_000)
    stage.close()


STATUS = re.compile(
    r"t = ([\d.]+) s\*?\*?, (\d+) copies\. fps in ([\d.]+), out ([\d.]+); latency p50 ([\d.]+) ms, "
    r"p95 ([\d.]+) ms \(last 5 s\); participants (\d+) \(OSC (\d+), browser (\d+)\); "
    r"high-fives so far (\d+)"
)
LOGGED = re.compile(r"capture->send p50 +([\d.]+) ms p95 +([\d.]+) ms \(last 5 s\)")
CAMERA_LABEL = re.compile(r"t = ([\d.]+) s, (\d)/6 points")


def _operator_tab(browser):
    """The stage view in a new tab, past the operator token, and every websocket frame it
    receives."""
    stage_url, token = STAGE
    stage = browser.new_page(viewport={"width": 800, "height": 720})
    frames = recorded_frames(stage)
    stage.goto(stage_url)
    stage.get_by_role("button", name="Enter").wait_for(timeout=60_000)
    stage.get_by_role("textbox").first.fill(token)
    stage.wait_for_timeout(1000)  # the field's value reaches the server
    stage.get_by_role("button", name="Enter").click()
    return stage, frames


def _camera_box(stage) -> dict[str, float] | None:
    """Where the camera image is on the page, once one is shown (wider than viser's
    placeholder), else None. Read without waiting: every new image replaces the element."""
    boxes = stage.evaluate(
        """() => [...document.querySelectorAll('img[src^="blob:"]')]
            .map(e => e.getBoundingClientRect().toJSON())"""
    )
    widest = max(boxes, key=lambda b: b["width"], default=None)
    return widest if widest is not None and widest["width"] > 200 else None


SCREENSHOT_ATTEMPTS = 5
"""Screenshots taken until one shows a sent image with at least :data:`POINTS_DRAWN` points
drawn: on a loaded machine the page may be caught between two images, or the image's place
read just before a layout change; and the image shown may be one in which the tracker saw
only a few markers (3 of 6 in one CI run: a frame of the performer turning)."""
POINTS_DRAWN = 4


def _screen_vs_sent(stage, frames, tmp_path, attempt: int):
    """A screenshot's camera image (as on screen, and resized to the images' size; RGB), every
    image the stage was sent, and the screenshot's mean difference from each (grey levels).
    The image's place is read before and after the screenshot; a move between them is a
    difference of 255."""
    import cv2

    shot_path = screenshot_dir(tmp_path) / f"stage-live-{attempt}.png"
    box = until(stage, lambda: _camera_box(stage), "the camera image", 60)
    stage.screenshot(path=str(shot_path), timeout=120_000)
    after = _camera_box(stage)
    stage.wait_for_timeout(1000)  # the frames that came meanwhile are handed over
    shot = cv2.imread(str(shot_path))[:, :, ::-1]
    x0, y0 = round(box["x"]), round(box["y"])
    crop = shot[y0 : y0 + round(box["height"]), x0 : x0 + round(box["width"])]
    images = _camera_images(frames)
    assert len(images) >= 5, len(images)
    # The one on screen is among them: usually the last or one just after (10 a second), but on
    # a loaded machine the page can draw seconds behind what it was sent, so all are compared.
    w, h = cv2.imdecode(np.frombuffer(images[0][2], np.uint8), cv2.IMREAD_COLOR).shape[1::-1]
    assert (w, h) == (480, 270)
    shown = cv2.resize(crop, (w, h), interpolation=cv2.INTER_AREA).astype(int)
    if after != box:
        return crop, shown, images, [255.0] * len(images)
    differences = [
        np.abs(
            shown - cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        ).mean()
        for _, _, j in images
    ]
    return crop, shown, images, differences


def _camera_images(frames: list[bytes]) -> list[tuple[float, int, bytes]]:
    """Every camera image a stage tab was sent: its frame time, points drawn and JPEG."""
    from fanfive.control.web.wire import decode

    out = []
    for raw in list(frames):
        window = decode(raw)
        jpeg, label = None, None
        for m in window.of_type("GuiUpdateMessage"):
            updates = m.get("updates") or {}
            data = updates.get("_data")
            if isinstance(data, dict) and "__binary_index" in data:
                data = window.buffers[data["__binary_index"]]
            jpeg = data if isinstance(data, bytes) else jpeg
            label = updates.get("label", label)
        found = CAMERA_LABEL.fullmatch(str(label))
        if jpeg is not None and found:
            out.append((float(found[1]), int(found[2]), jpeg))
    return out


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _recorded_rates(rec: Path, t: float) -> tuple[float, float]:
    """Frames in and out a second over the 5 s before the frame at ``t`` was processed, from
    the recording alone: ``processed.csv``'s times the pipeline took each frame (session
    clock) and each one's number in the video, which counts every frame captured."""
    rows = [r for r in _csv(rec / "processed.csv") if r["frame"] != "-1"]
    taken = np.array([float(r["taken"]) for r in rows])
    number = np.array([int(r["frame"]) for r in rows])
    at = np.flatnonzero(np.array([float(r["t"]) for r in rows]) <= t + 0.051)[-1]
    window = np.flatnonzero((taken >= taken[at] - 5.0) & (taken <= taken[at]))
    span = taken[window[-1]] - taken[window[0]]
    return (number[window[-1]] - number[window[0]]) / span, (len(window) - 1) / span


def test_the_stage_shows_the_camera_with_the_tracked_points_and_the_measured_status(
    tab, tmp_path, figure
):
    import cv2

    from fanfive.capture.camera_model import CameraModel
    from fanfive.capture.points import POINT_NAMES
    from fanfive.capture.sources.base import open_source
    from fanfive.control.web.camera_view import POINT_COLOURS

    page, _, rec = tab
    stage, frames = _operator_tab(page.context.browser)
    until(stage, lambda: _camera_box(stage), "the camera image", 180)
    dismiss_notices(stage)
    stage.wait_for_timeout(1000)  # the notice slides away
    for attempt in range(1, SCREENSHOT_ATTEMPTS + 1):
        crop, shown, images, differences = _screen_vs_sent(stage, frames, tmp_path, attempt)
        best = int(np.argmin(differences))
        if differences[best] < 10 and images[best][1] >= POINTS_DRAWN:
            break
    figure(
        f"stage camera image vs the one sent: mean |difference| {differences[best]:.1f} grey "
        f"levels (screenshot {attempt} of at most {SCREENSHOT_ATTEMPTS})"
    )
    assert differences[best] < 10 and shown.std() > 20, (differences[best], shown.std())
    # each drawn point's colour is where the synthetic performer's truth point is: in the image
    # sent (its label names its frame's time exactly) and on screen (the image best matching
    # the screenshot may be a neighbour, 0.1 s away, when the hands move fast)
    t, drawn, jpeg = images[best]
    sent = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    truth = open_source(SOURCE).truth_at(t)
    camera = CameraModel.load(rec / "camera.yaml")
    palette = np.array([POINT_COLOURS[n] for n in POINT_NAMES], float)

    def at_truth(rgb: np.ndarray, within: int) -> int:
        px = camera.project(truth.positions) * (rgb.shape[1] / camera.image_size[0])
        found = 0
        for k, (x, y) in enumerate(px):
            x, y = round(x), round(y)
            near = rgb[max(y - within, 0) : y + within + 1, max(x - within, 0) : x + within + 1]
            distance = np.linalg.norm(near.reshape(-1, 1, 3).astype(float) - palette, axis=2)
            found += int(np.any((np.argmin(distance, axis=1) == k) & (distance[:, k] < 80)))
        return found

    in_image, on_screen = at_truth(sent, 2), at_truth(crop, 3)
    figure(f"stage camera: of {drawn} points drawn, {in_image} at their truth in the image sent, "
           f"{on_screen} on screen")  # fmt: skip
    assert drawn >= POINTS_DRAWN and in_image == drawn, (in_image, drawn)
    assert on_screen >= 4, on_screen

    # the status line against the recording's own times and the show's log
    # Read until whole: the page re-renders the line each second, and a read in between
    # finds it part-drawn.
    figures = until(stage, lambda: STATUS.search(stage.inner_text("body")), "the status line", 30)
    logged = [tuple(map(float, m)) for m in LOGGED.findall("".join(LOG[-40:]))][-5:]
    stage.get_by_role("checkbox").first.check()  # the plain background (OBS) hides the camera
    until(stage, lambda: _camera_box(stage) is None, "the camera to hide", 60)
    stage.close()
    t_shown, copies, fps_in, fps_out, p50, p95 = map(float, figures.groups()[:6])
    participants, osc, browser, high_fives = map(int, figures.groups()[6:])
    recorded_in, recorded_out = _recorded_rates(rec, t_shown)
    figure(f"stage fps in {fps_in}, recorded {recorded_in:.1f}; out {fps_out}, {recorded_out:.1f}")
    assert abs(fps_in - recorded_in) <= 0.1 * recorded_in, (fps_in, recorded_in)
    assert abs(fps_out - recorded_out) <= 0.1 * recorded_out, (fps_out, recorded_out)
    figure(f"stage latency p50 {p50} p95 {p95} ms vs the log's {logged}")
    assert 0 < p50 <= p95 < 1000
    assert min(m[0] for m in logged) / 2 - 5 <= p50 <= 2 * max(m[0] for m in logged) + 5
    assert (copies, participants, osc, browser) == (1, 1, 0, 1)
    events = [float(r["t"]) for r in _rows(rec / "events.csv", "web-0")]
    assert (
        sum(e <= t_shown - 0.05 for e in events)
        <= high_fives
        <= sum(e <= t_shown + 1 for e in events)
    )


def test_a_participants_page_never_receives_the_camera_image(tab):
    """After the stage has been sent camera images (the test before), the participant's tab,
    recording since it opened, has had none: no image element, no image bytes."""
    from fanfive.control.web.wire import decode

    assert TAB_FRAMES

    def jpegs(value) -> int:
        if isinstance(value, bytes):
            return int(value[:3] == b"\xff\xd8\xff")
        if isinstance(value, dict):
            return sum(jpegs(v) for v in value.values())
        if isinstance(value, list | tuple):
            return sum(jpegs(v) for v in value)
        return 0

    assert _camera_images(TAB_FRAMES) == []  # what found the stage's images finds none here
    windows = [decode(raw) for raw in TAB_FRAMES]
    assert not any(w.of_type("GuiImageMessage") for w in windows)
    assert sum(jpegs(w.messages) + jpegs(w.buffers) for w in windows) == 0
    assert not any("_data" in (m.get("updates") or {}) for w in windows for m in w.messages)


def test_a_port_in_use_is_one_line_and_exit_2():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = subprocess.run(
            [sys.executable, "-m", "fanfive.control", "live", "synthetic:seconds=2",
             "--web", f"127.0.0.1:{port}"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if not line.startswith("INFO")]
    assert errors == [
        f"fanfive live: error: --web 127.0.0.1:{port}: cannot serve there (Address already in use)"
    ], errors


def test_the_shows_browser_participant_replays_exactly(tab, tmp_path):
    """Last in this module: stops the show, then replays its recording."""
    _, _, rec = tab
    assert SHOW is not None
    SHOW.send_signal(signal.SIGTERM)
    assert SHOW.wait(timeout=60) == 0
    done = subprocess.run(
        [sys.executable, "-m", "fanfive.control", "-q", "replay", str(rec), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    # Exact up to the first frame the show processed but could not record (a loaded machine's
    # encoder falls behind; replay says so and goes on without it).
    with (rec / "processed.csv").open() as f:
        unrecorded = [float(r["t"]) for r in csv.DictReader(f) if r["frame"] == "-1"]
    until = min(unrecorded, default=math.inf)

    def before(path: Path) -> list[str]:
        lines = path.read_text().splitlines()
        return [lines[0], *(x for x in lines[1:] if float(x.split(",")[0]) < until)]

    recorded = before(rec / "avatars.csv")
    assert sum("web-0" in x for x in recorded) > 100
    assert before(tmp_path / "avatars.csv") == recorded
    assert before(tmp_path / "events.csv") == before(rec / "events.csv")
