"""The stage view's operator controls, without a show behind the page: without the operator
token a client gets neither the stage nor a control (what it was sent is decoded); with it the
operator kicks and bans participants, who leave the table at once."""

from __future__ import annotations

import time

import pytest
from browser import launch, require_browser, wait
from websockets.sync.client import connect

from fanfive.control.participants.live_table import LiveParticipants
from fanfive.control.web.bridge import WebParticipants
from fanfive.control.web.wire import camera_message, decode, subprotocol

pytestmark = pytest.mark.slow
WAIT_MS = 120_000
CONTROLS = ("Pause show", "Kick", "Ban", "Plain background (OBS)")


def _received(ws, seconds: float) -> list[dict]:
    """Every viser message ``ws`` receives in ``seconds``."""
    messages: list[dict] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            raw = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(raw, bytes):
            messages += decode(raw).messages
    return messages


@pytest.fixture()
def web():
    table = LiveParticipants()
    page = WebParticipants(table, "127.0.0.1", 0)
    yield page, table
    page.close()


def test_without_the_token_the_stage_and_its_controls_refuse(web):
    page, _ = web
    with connect(f"ws://127.0.0.1:{page.stage_port}", subprotocols=[subprotocol()]) as ws:
        ws.send(camera_message())
        messages = _received(ws, 3.0)
        labels = [str((m.get("props") or {}).get("label")) for m in messages]
        assert "Enter" in labels  # asked for the token ...
        assert not any(label in CONTROLS for label in labels)  # ... and shown no control
        assert not any(m.get("name") in ("/copies", "/hands", "/performer") for m in messages)
        # a click on a control it was never shown (a guessed id) does nothing
        forged = {"type": "GuiUpdateMessage", "uuid": "pause", "updates": {"value": True}}
        import msgspec

        ws.send(msgspec.msgpack.encode(forged))
        assert not any(m.get("name") == "/copies" for m in _received(ws, 1.0))
    assert page._process.is_alive()


def test_the_operator_kicks_and_bans_participants(web):
    require_browser()
    from playwright.sync_api import sync_playwright

    page, table = web
    url = f"ws://127.0.0.1:{page.port}"
    with (
        connect(url, subprotocols=[subprotocol()]) as kicked,
        connect(url, subprotocols=[subprotocol()]) as banned,
        sync_playwright() as pw,
    ):
        for ws in (kicked, banned):
            ws.send(camera_message())
        wait(lambda: table.present() == 2, "two participants")  # heads and hands arrive
        browser = launch(pw)
        stage = browser.new_page(viewport={"width": 800, "height": 600})
        stage.set_default_timeout(WAIT_MS)
        stage.goto(page.stage_url)
        stage.get_by_role("button", name="Enter").wait_for()
        stage.get_by_role("textbox").first.fill(page.operator_token)
        stage.wait_for_timeout(1000)  # the field's value reaches the server
        stage.get_by_role("button", name="Enter").click()
        stage.get_by_role("button", name="Kick").wait_for()
        for pid, button in (("web-0", "Kick"), ("web-1", "Ban")):
            present = table.present()
            field = stage.get_by_role("textbox").first
            field.fill(pid)
            stage.wait_for_timeout(1000)
            stage.get_by_role("button", name=button).click()
            stage.get_by_text(f"{pid} {'kicked' if button == 'Kick' else 'banned'}.").wait_for()
            wait(lambda present=present: table.present() == present - 1, f"{pid} to leave", 10)
        told = [str((m.get("props") or {}).get("_markdown")) for m in _received(kicked, 2.0)]
        assert any("removed you" in t for t in told)
        labels = [str((m.get("props") or {}).get("label")) for m in _received(banned, 2.0)]
        assert "Join again" not in labels  # banned: no way back on this connection
        browser.close()
