"""The page a browser participant of an edge opens: a small page of ours, served from an HTTP
server beside the viser server, that shows viser's own client in a frame, keeps the
participant's identity and keeps the next edge's client ready, so the tab moves to another edge
when this one dies without loading anything.

The viser application never sees the page's URL, so identity and failover live in the page
(its script: ``failover_shell.js``):

1. **Identity**: a random token (128 bits, made by the browser on the first visit) is kept in
   the page origin's ``localStorage``; a tab sent here with ``?participant=TOKEN`` stores that
   one. Each edge's client (``/client?participant=TOKEN``, viser's client with a short script
   before it) stores the token in its own origin's ``localStorage`` where viser's
   ``client.local_storage`` reads :data:`TOKEN_KEY`, and the participants' page names the
   participant after its hash (:func:`participant_id`), so the same person is the same
   participant on every edge and the booths bucket gives them back their booth.
2. **Joining**: a client that comes through this page connects at once but joins the show only
   when its page asks (``POST /join`` with the token here: the page's ``on_join``); until then
   it holds no participant, no copy, no booth.
3. **Active and standby**: the page shows this edge's client and asks it to join; it also loads
   the next edge of ``--peers`` that answers (``/alive?probe=1``, :data:`PROBE_TIMEOUT_MS`)
   in a hidden frame, connected but not joined: the standby.
4. **Failover**: a Web Worker holds an ``/alive`` event stream on both edges (a killed edge's
   ends at once; one silent for :data:`SILENT_MS` counts as dead too). When the active edge's
   ends, the worker asks the standby's edge to join the participant and the page shows its
   frame (one visibility flip), then looks for a new standby, probing the list every
   :data:`STANDBY_RETRY_MS`. With no standby it loads the first edge that answers, as a
   reload would (retrying every :data:`RETRY_MS`). The worker does the joining so that a page
   whose main thread is stalled by drawing does not hold the copy back.

The page stays at the address it was opened from: after its edge died, reloading it fails
like any dead address (the participant opens another edge's page and is still the same one).
A tab that opens the viser server's port directly still joins (as ``web-<n>``, at once),
without identity or failover.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fanfive.capture.errors import InputError

log = logging.getLogger(__name__)

TOKEN_KEY = "fanfive.participant"
"""The key of the participant's token for viser's ``client.local_storage``."""
VISER_STORAGE_PREFIX = "viser-user:"
"""What viser's client puts before the keys of its ``local_storage`` API in the page origin's
``localStorage`` (its own namespace: viser's client ``MessageHandler``)."""
ALIVE_EVERY_S = 0.5
"""An event on the ``/alive`` stream this often (the page's sign of life from this edge)."""
SILENT_MS = 3000
"""An edge whose ``/alive`` stream says nothing for this long is taken as gone (a machine lost
without closing its sockets; a killed process's stream ends at once)."""
PROBE_TIMEOUT_MS = 400
"""An edge that does not answer its probe in this long is taken as gone."""
RETRY_MS = 250
"""With no edge left: pause before probing the whole list again."""
STANDBY_RETRY_MS = 1000
"""With no standby: pause before probing the other edges again."""
KEPT_FRAMES = 4
"""Frames of edges the page no longer uses that it keeps hidden rather than remove (removing
one with a live WebGL context stalls the page for seconds in software WebGL)."""
_TOKEN = re.compile(r"[0-9a-f]{32}")
_SHELL_JS = Path(__file__).with_name("failover_shell.js")
_SHELL_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><meta name="viewport" content="width=device-width">
<title>fanfive</title>
<style>html, body { margin: 0; height: 100%; overflow: hidden; background: #222; }
iframe { position: absolute; inset: 0; width: 100%; height: 100%; border: 0; }
iframe.standby { visibility: hidden; }
iframe.dropped { display: none; }</style>
<script>__SCRIPT__</script></head><body></body></html>
"""
_CLIENT_SCRIPT = """
(() => {
  const config = __CONFIG__;
  const here = new URL(location.href);
  const token = here.searchParams.get("participant");
  if (window.top === window || !/^[0-9a-f]{32}$/.test(token || "")) {
    location.replace("/" + (token ? "?participant=" + encodeURIComponent(token) : ""));
    return;
  }
  localStorage.setItem(config.key, token);
  here.searchParams.delete("participant");
  here.searchParams.set("websocket", "ws://" + here.hostname + ":" + config.viserPort);
  history.replaceState(null, "", here.pathname + "?" + here.searchParams.toString());
})();
"""


def participant_id(token: str | None) -> str | None:
    """The participant id of a page's token (``web-`` and 16 hex digits of its SHA-256, so the
    token itself never leaves the page's origin); None for no token or a malformed one."""
    if token is None or not _TOKEN.fullmatch(token):
        return None
    return "web-" + hashlib.sha256(token.encode()).hexdigest()[:16]


def parse_peers(text: str) -> tuple[str, ...]:
    """``--peers http://HOST:PORT/,http://HOST:PORT/`` -> the edges' page URLs, each ending in
    ``/``; an :class:`InputError` naming ``--peers`` for anything else."""
    peers = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        url = urlsplit(part)
        if url.scheme not in ("http", "https") or not url.hostname or url.port is None:
            raise InputError(f"--peers: {part!r} is not an edge page URL (http://HOST:PORT/)")
        if url.path not in ("", "/") or url.query or url.fragment:
            raise InputError(f"--peers: {part!r}: give the page's address only (http://HOST:PORT/)")
        peers.append(f"{url.scheme}://{url.netloc}/")
    return tuple(peers)


def viser_client_html() -> str:
    """The viser package's own client page (one self-contained HTML file)."""
    import viser

    return (Path(viser.__file__).parent / "client" / "build" / "index.html").read_text()


def shell_page(peers: tuple[str, ...]) -> bytes:
    """The page a participant opens (see the module docstring), with the other edges' pages
    ``peers``."""
    config = {"key": VISER_STORAGE_PREFIX + TOKEN_KEY, "peers": list(peers),
              "probeMs": PROBE_TIMEOUT_MS, "retryMs": RETRY_MS,
              "standbyRetryMs": STANDBY_RETRY_MS, "silentMs": SILENT_MS,
              "keptFrames": KEPT_FRAMES}  # fmt: skip
    script = _SHELL_JS.read_text().replace("__CONFIG__", json.dumps(config))
    return _SHELL_HTML.replace("__SCRIPT__", script).encode()


def client_page(viser_port: int) -> bytes:
    """viser's client for the frame of the page, with the script that keeps the token where
    ``client.local_storage`` reads it and connects to the viser server on ``viser_port``."""
    config = {"key": VISER_STORAGE_PREFIX + TOKEN_KEY, "viserPort": viser_port}
    script = _CLIENT_SCRIPT.replace("__CONFIG__", json.dumps(config))
    html = viser_client_html()
    head = html.index("<head>") + len("<head>")
    return (html[:head] + "<script>" + script + "</script>" + html[head:]).encode()


class FailoverPage:
    """Serve the page (see the module docstring) on ``host:port`` (0: any free port) for the
    viser server on ``viser_port`` of the same host, with the other edges' pages ``peers``;
    ``on_join`` is called with the participant id of each ``POST /join`` (on a server
    thread)."""

    def __init__(
        self,
        host: str,
        port: int,
        viser_port: int,
        peers: tuple[str, ...],
        on_join: Callable[[str], None],
    ) -> None:
        shell, client = shell_page(peers), client_page(viser_port)
        stopping = self._stopping = threading.Event()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                path, _, query = self.path.partition("?")
                if path in ("/", "/index.html"):
                    self._reply(200, "text/html; charset=utf-8", shell)
                elif path == "/client":
                    self._reply(200, "text/html; charset=utf-8", client)
                elif path == "/alive" and "probe=1" in query:
                    self._reply(204, "text/plain", b"")
                elif path == "/alive":
                    self._alive()
                else:
                    self._reply(404, "text/plain", b"not found")

            def do_POST(self) -> None:
                if self.path != "/join":
                    self._reply(404, "text/plain", b"not found")
                    return
                size = int(self.headers.get("Content-Length") or 0)
                pid = participant_id(self.rfile.read(min(size, 64)).decode(errors="replace"))
                if pid is None:
                    self._reply(400, "text/plain", b"not a participant token")
                    return
                self._reply(204, "text/plain", b"")
                on_join(pid)

            def _headers(self, status: int, kind: str) -> None:
                self.send_response(status)
                self.send_header("Content-Type", kind)
                self.send_header("Cache-Control", "no-store")
                self.send_header("Access-Control-Allow-Origin", "*")

            def _reply(self, status: int, kind: str, body: bytes) -> None:
                self._headers(status, kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def _alive(self) -> None:
                """An event stream of events until this page stops or the tab goes."""
                self._headers(200, "text/event-stream")
                self.end_headers()
                self.close_connection = True
                try:
                    while True:
                        self.wfile.write(b"data: alive\n\n")
                        self.wfile.flush()
                        if stopping.wait(ALIVE_EVERY_S):
                            return
                except OSError:
                    return  # the tab went away

            def log_message(self, format: str, *args: Any) -> None:
                pass  # one line per request would flood the edge's log

        self.server = ThreadingHTTPServer((host, port), Handler)
        self.server.daemon_threads = True
        self._thread = threading.Thread(
            target=self.server.serve_forever, name="failover-page", daemon=True
        )
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self.server.server_address[1])

    def stop(self) -> None:
        """Stop serving and end every tab's ``/alive`` stream (their pages move on)."""
        self._stopping.set()
        self.server.shutdown()
        self.server.server_close()
