"""A real browser for the page's tests: Debian's chromium driven by Playwright, software
WebGL; the tests skip, saying why, when either is missing. Screenshots go where
``FANFIVE_SCREENSHOTS`` names (the README's come from ``docs/screenshots``), else beside the
test's files."""

from __future__ import annotations

import os
import shutil
import socket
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
    page.locator(".mantine-Notification-closeButton").first.click(force=True)
