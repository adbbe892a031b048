"""A real browser for the page's tests: Debian's chromium driven by Playwright, software
WebGL; the tests skip, saying why, when either is missing. Screenshots go where
``FANFIVE_SCREENSHOTS`` names (the README's come from ``docs/screenshots``), else beside the
test's files."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]


def launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)


def require_browser() -> None:
    if CHROMIUM is None:
        pytest.skip("no chromium on this machine (Debian: apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def screenshot_dir(default: Path) -> Path:
    """Where a test saves its screenshots."""
    out = Path(os.environ.get("FANFIVE_SCREENSHOTS", default))
    out.mkdir(parents=True, exist_ok=True)
    return out


def dismiss_notices(page) -> None:
    """Close viser's notice that WebGL runs in software (it would cover the screenshots)."""
    notice = page.get_by_text("Software WebGL rendering detected")
    try:
        notice.wait_for(timeout=10_000)
    except Exception:
        return  # none shown
    try:  # a loaded machine's page may never settle "after" the click: never wait for it
        page.locator(".mantine-Notification-closeButton").first.click(
            force=True, no_wait_after=True
        )
    except Exception:
        return  # left open it only covers a corner of a screenshot


def wait(check, what: str, timeout: float = 120.0, pause=lambda: time.sleep(0.2)):
    """``check()``'s first true value, polled (``pause()`` between tries); an AssertionError
    naming ``what`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if got := check():
            return got
        pause()
    raise AssertionError(f"waited {timeout:g} s for {what}")


def until(page, check, what: str, timeout_s: float = 600.0):
    """:func:`wait`, waiting in ``page`` (Playwright's sync API hands over websocket frames
    only while the test is inside one of its calls, never during a sleep)."""
    return wait(check, what, timeout_s, pause=lambda: page.wait_for_timeout(200))


def recorded_frames(page) -> list[bytes]:
    """Every binary websocket frame ``page`` receives from now on (grows as they come)."""
    frames: list[bytes] = []
    page.on(
        "websocket",
        lambda ws: ws.on(
            "framereceived", lambda p: frames.append(p) if isinstance(p, bytes) else None
        ),
    )
    return frames


PORT_TRIES = 3
"""Shows started on a fresh free port when the last one was taken meanwhile (another test's
server bound it between :func:`free_port` and the show's bind)."""


@contextmanager
def live_show(source: str, rec: Path, *options: str) -> Iterator[tuple[subprocess.Popen, str]]:
    """``fanfive live SOURCE --record REC --web`` on a free port with ``options``: the process
    and all it wrote to stderr so far (one string, growing), once the page is up. A show that
    ends before its page is up fails the test at once with what it said."""
    for attempt in range(1, PORT_TRIES + 1):
        proc, lines = _show_with_page(source, rec, free_port(), options)
        try:
            if proc.poll() is not None:
                said = "".join(lines)
                if "Address already in use" in said and attempt < PORT_TRIES:
                    shutil.rmtree(rec, ignore_errors=True)
                    continue
                raise AssertionError(f"the show ended (exit {proc.returncode}): {said[-2000:]}")
            yield proc, lines
            return
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


def _show_with_page(
    source: str, rec: Path, port: int, options: tuple[str, ...]
) -> tuple[subprocess.Popen, list[str]]:
    """The show started, once its page is up or it has ended (then with all it said)."""
    command = [sys.executable, "-m", "fanfive.control", "live", source, "--record", str(rec),
               "--web", f"127.0.0.1:{port}", *options]  # fmt: skip
    proc = subprocess.Popen(
        command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)  # type: ignore[arg-type]
    reader.start()
    try:
        wait(
            lambda: any("the page is at" in line for line in lines) or proc.poll() is not None,
            "the page",
        )
    except AssertionError:
        proc.kill()
        raise
    if proc.poll() is not None:
        reader.join(timeout=10)  # the rest of what it said
    return proc, lines


def page_url(lines: list[str]) -> str:
    found = re.search(r"the page is at (\S+)", "".join(lines))
    assert found, lines
    return found[1]
