"""The edge's failover page without a browser: what it serves, the participant id of a token,
``--peers`` parsing and its bad input."""

from __future__ import annotations

import hashlib
import http.client
import time

import pytest

from fanfive.capture.errors import InputError
from fanfive.control.web.failover_page import (
    TOKEN_KEY,
    VISER_STORAGE_PREFIX,
    FailoverPage,
    parse_peers,
    participant_id,
)


def test_a_token_names_its_participant_by_its_hash_and_only_a_well_formed_one() -> None:
    token = "0123456789abcdef0123456789abcdef"
    want = "web-" + hashlib.sha256(token.encode()).hexdigest()[:16]
    assert participant_id(token) == want
    assert token[:16] not in want
    for bad in (None, "", token[:-1], token.upper(), token + "0", "../" + token[3:]):
        assert participant_id(bad) is None


def test_peers_are_page_urls_ending_in_a_slash() -> None:
    got = parse_peers(" http://127.0.0.1:8082, https://edge2.example:443/ ,")
    assert got == ("http://127.0.0.1:8082/", "https://edge2.example:443/")
    assert parse_peers("") == ()
    for bad, says in (
        ("127.0.0.1:8082", "not an edge page URL"),
        ("ws://127.0.0.1:8082/", "not an edge page URL"),
        ("http://127.0.0.1/", "not an edge page URL"),
        ("http://127.0.0.1:8082/x", "the page's address only"),
    ):
        with pytest.raises(InputError, match=rf"--peers: .*{says}"):
            parse_peers(bad)


def _get(port: int, path: str) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path)
    return conn.getresponse()


def _post(port: int, path: str, body: bytes) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("POST", path, body=body, headers={"Content-Type": "text/plain"})
    return conn.getresponse()


def _script(html: str) -> str:
    head = html.index("<head>")
    return html[html.index("<script>", head) : html.index("</script>", head)]


def test_the_page_is_ours_with_viser_s_client_in_a_frame_and_alive_ends_when_it_stops() -> None:
    joined: list[str] = []
    page = FailoverPage("127.0.0.1", 0, 43210, ("http://127.0.0.1:9/",), joined.append)
    try:
        r = _get(page.port, "/?participant=x")
        shell = r.read().decode()
        assert r.status == 200 and r.getheader("Cache-Control") == "no-store"
        assert "http://127.0.0.1:9/" in _script(shell) and "new Worker" in _script(shell)
        assert f'"{VISER_STORAGE_PREFIX}{TOKEN_KEY}"' in _script(shell)
        assert len(shell) < 20_000  # small: the clients load in its frames
        client = _get(page.port, "/client?participant=x").read().decode()
        script = _script(client)
        assert '"viserPort": 43210' in script and f'"{VISER_STORAGE_PREFIX}{TOKEN_KEY}"' in script
        assert "viser" in client[client.index(script) + len(script) :].lower()  # its own client
        probe = _get(page.port, "/alive?probe=1")
        assert probe.status == 204 and probe.getheader("Access-Control-Allow-Origin") == "*"
        assert _get(page.port, "/nothing").status == 404
        token = "0123456789abcdef0123456789abcdef"
        assert _post(page.port, "/join", token.encode()).status == 204
        assert _post(page.port, "/join", b"../etc/passwd").status == 400
        assert _post(page.port, "/leave", token.encode()).status == 404
        assert joined == [participant_id(token)]  # the id of the token, only a well-formed one
        alive = _get(page.port, "/alive")
        assert alive.getheader("Content-Type") == "text/event-stream"
        assert alive.readline() == b"data: alive\n"  # an event, so the page hears it
    finally:
        start = time.monotonic()
        page.stop()
    assert alive.read() in (b"\n", b"", b"\ndata: alive\n\n")  # the stream ends with the page
    assert time.monotonic() - start < 3.0


def test_an_edge_takes_peers_only_with_its_browser_page() -> None:
    from fanfive.control.edge.edge import EdgeSettings

    with pytest.raises(InputError, match=r"--peers: .*only with --web"):
        EdgeSettings("nats://127.0.0.1:4222", "edge-1.toml", peers="http://127.0.0.1:8082/")
    with pytest.raises(InputError, match="--peers: 'x' is not an edge page URL"):
        EdgeSettings("nats://127.0.0.1:4222", "edge-1.toml", web="127.0.0.1:8080", peers="x")
