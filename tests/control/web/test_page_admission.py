"""Who may join the page, without a show behind it: the page's own process and a participant
table. With a join key a tab joins only after entering it; past the cap a tab is told the show
is full; a client sending garbage on the websocket is dropped and the page serves on."""

from __future__ import annotations

import asyncio
import os
import time

import pytest
from browser import launch, require_browser
from protocol_client import first, joining

from fanfive.control.participants.live_table import LiveParticipants
from fanfive.control.web.bridge import WebParticipants
from fanfive.control.web.wire import given_id

pytestmark = pytest.mark.slow
WAIT_MS = 60_000


def _present(table: LiveParticipants, ids: tuple[str, ...], timeout: float = 60.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if table.snapshot(time.monotonic()).ids == ids:
            return True
        time.sleep(0.1)
    return False


@pytest.fixture()
def page_with_key():
    table = LiveParticipants()
    web = WebParticipants(table, "127.0.0.1", 0, max_participants=1, join_key="open sesame")
    yield web, table
    web.close()


def test_a_join_key_keeps_others_out_and_a_full_page_says_so(page_with_key):
    require_browser()
    from playwright.sync_api import sync_playwright

    web, table = page_with_key
    with sync_playwright() as playwright:
        browser = launch(playwright)
        first = browser.new_page(viewport={"width": 640, "height": 720})
        first.goto(web.url)
        first.get_by_role("button", name="Join").wait_for(timeout=WAIT_MS)
        assert not _present(table, ("web-0",), timeout=3) and table.present() == 0
        first.get_by_role("textbox").first.fill("open says me")
        first.get_by_role("button", name="Join").click()
        first.get_by_text("Wrong key").wait_for(timeout=WAIT_MS)
        assert table.present() == 0
        first.get_by_role("textbox").first.fill("open sesame")
        first.get_by_role("button", name="Join").click()
        first.get_by_text("You are web-").wait_for(timeout=WAIT_MS)
        assert _present(table, ("web-0",)) and table.present() == 1
        second = browser.new_page(viewport={"width": 640, "height": 720})
        second.goto(web.url)
        second.get_by_role("button", name="Join").wait_for(timeout=WAIT_MS)
        second.get_by_role("textbox").first.fill("open sesame")
        second.get_by_role("button", name="Join").click()
        second.get_by_text("The show is full").wait_for(timeout=WAIT_MS)
        assert table.present() == 1
        first.close()  # a closed tab leaves at once (its websocket closes)
        end = time.monotonic() + 10
        while table.present() and time.monotonic() < end:
            time.sleep(0.1)
        assert table.present() == 0
        browser.close()


def test_garbage_on_the_websocket_is_dropped_and_the_page_serves_on():
    import websockets

    table = LiveParticipants()
    web = WebParticipants(table, "127.0.0.1", 0)
    try:

        async def hammer() -> None:
            uri = f"ws://127.0.0.1:{web.port}"
            for payload in (
                os.urandom(64),
                b"\x00" * 100_000,
                "not msgpack",
                os.urandom(2_000_000),
            ):
                try:
                    async with websockets.connect(uri, subprotocols=["viser-v1.1.1"]) as ws:
                        await ws.send(payload)
                        await asyncio.wait_for(ws.recv(), timeout=2)
                except Exception:
                    pass  # dropped: what a garbled client deserves

        asyncio.run(hammer())
        assert web._process.is_alive()
        # the page still serves: a well-formed client still gets its scene
        import urllib.request

        with urllib.request.urlopen(web.url, timeout=10) as response:
            assert response.status == 200
    finally:
        web.close()


def test_inputs_read_before_a_tab_left_never_reach_the_show_after_its_leave():
    """The page's input batches and a tab's leave go out in the order they happened: a batch
    being sent when the tab closes (here sending is slowed to 0.3 s so the close lands in it)
    goes before the leave, and no later batch holds the tab (one after it would join it again
    in the show's table, where it would stay until timed out)."""
    import threading

    from fanfive.control.web.page import ParticipantsPage

    sent: list[tuple] = []
    in_send = threading.Event()

    def slow_send(message: tuple) -> None:
        if message[0] == "inputs":
            in_send.set()
            time.sleep(0.3)
        sent.append(message)

    page = ParticipantsPage("127.0.0.1", 0, slow_send, max_participants=4)
    stop = threading.Event()

    def send_batches() -> None:  # as the page's process does, at 50 Hz
        while not stop.wait(0.02):
            page.send_inputs()

    sender = threading.Thread(target=send_batches)
    try:
        with joining(page.port) as ws:
            pid = first(ws, given_id, "the tab's id")
            sender.start()
            assert in_send.wait(10)
            in_send.clear()
            assert in_send.wait(10)  # closed while a batch holding the tab is being sent
        end = time.monotonic() + 10
        while ("leave", pid) not in sent and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.7)  # batches after the leave would have come by now
    finally:
        stop.set()
        if sender.is_alive():
            sender.join()
        page.stop()
    assert ("leave", pid) in sent
    left = sent.index(("leave", pid))
    assert any(m[0] == "inputs" and pid in m[1] for m in sent[:left])
    assert not any(m[0] == "inputs" and pid in m[1] for m in sent[left + 1 :])


def _connect_until_asked(page):
    """A protocol client on ``page`` that has connected and been asked for its identity: the
    socket and the request's id."""
    ws = joining(page.port)

    def asked(m: dict) -> str | None:
        return m["request_uuid"] if m.get("type") == "LocalStorageGetItemRequestMessage" else None

    return ws, first(ws, asked, "an ask for the tab's identity")


def test_a_tab_that_closes_while_telling_its_identity_is_not_left_as_a_participant():
    from fanfive.control.web.page import ParticipantsPage

    sent: list[tuple] = []
    page = ParticipantsPage("127.0.0.1", 0, sent.append, max_participants=4, identities=True)
    try:
        ws, _ = _connect_until_asked(page)
        ws.close()  # before answering: its identity is never read
        time.sleep(1.0)  # the read gives up within 0.1 s of the close
        page.send_inputs()
        assert page.ids == [] and sent == []
    finally:
        page.stop()


def test_a_tab_slow_to_tell_its_identity_stands_by_and_joins_under_it_when_asked():
    """A standby client whose tab answers 8 s late (a main thread loading software WebGL)
    still stands by under its page's identity, and joins under it when the page asks."""
    import msgspec

    from fanfive.control.web.failover_page import participant_id
    from fanfive.control.web.page import ParticipantsPage

    token = "0123456789abcdef" * 2
    pid = participant_id(token)
    page = ParticipantsPage("127.0.0.1", 0, lambda m: None, max_participants=4, identities=True)
    try:
        ws, request = _connect_until_asked(page)
        with ws:
            time.sleep(8.0)
            answer = {"type": "LocalStorageGetItemResponseMessage", "value": token,
                      "error": None, "request_uuid": request}  # fmt: skip
            ws.send(msgspec.msgpack.encode(answer))
            time.sleep(1.0)
            assert page.ids == []  # standing by: not joined until its page asks
            page.want(pid)
            end = time.monotonic() + 10
            while page.ids != [pid] and time.monotonic() < end:
                time.sleep(0.05)
            assert page.ids == [pid]
    finally:
        page.stop()
