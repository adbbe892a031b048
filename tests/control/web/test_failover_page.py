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


def test_the_page_is_viser_s_client_with_the_script_and_alive_ends_when_it_stops() -> None:
    page = FailoverPage("127.0.0.1", 0, 43210, ("http://127.0.0.1:9/",))
    try:
        r = _get(page.port, "/?participant=x")
        html = r.read().decode()
        assert r.status == 200 and r.getheader("Cache-Control") == "no-store"
        head = html.index("<head>")
        script = html[head : html.index("</script>", head)]
        assert '"viserPort": 43210' in script and "http://127.0.0.1:9/" in script
        assert f'"{VISER_STORAGE_PREFIX}{TOKEN_KEY}"' in script
        assert "viser" in html[len(script) :].lower()  # viser's own client follows
        probe = _get(page.port, "/alive?probe=1")
        assert probe.status == 204 and probe.getheader("Access-Control-Allow-Origin") == "*"
        assert _get(page.port, "/nothing").status == 404
        alive = _get(page.port, "/alive")
        assert alive.getheader("Content-Type") == "text/event-stream"
        assert alive.readline() == b": alive\n"
    finally:
        start = time.monotonic()
        page.stop()
    assert alive.read() in (b"\n", b"")  # the stream ends with the page
    assert time.monotonic() - start < 3.0


def test_an_edge_takes_peers_only_with_its_browser_page() -> None:
    from fanfive.control.edge.edge import EdgeSettings

    with pytest.raises(InputError, match=r"--peers: .*only with --web"):
        EdgeSettings("nats://127.0.0.1:4222", "edge-1.toml", peers="http://127.0.0.1:8082/")
    with pytest.raises(InputError, match="--peers: 'x' is not an edge page URL"):
        EdgeSettings("nats://127.0.0.1:4222", "edge-1.toml", web="127.0.0.1:8080", peers="x")
