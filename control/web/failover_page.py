"""The page a browser participant of an edge opens: viser's own client, served from a small HTTP
server of ours beside the viser server, with a short script before it that keeps the
participant's identity and moves the tab to another edge when this one dies.

The viser application never sees the page's URL, so identity and failover live in the page:

1. **Identity**: a random token (128 bits, made by the browser on the first visit) is kept in
   the page origin's ``localStorage`` where viser's ``client.local_storage`` reads
   :data:`TOKEN_KEY`; a tab sent here by another edge
   brings it in the URL (``?participant=TOKEN``) and stores it. The participants' page reads
   it through viser's ``client.local_storage`` and names the participant after its hash
   (:func:`participant_id`), so the same person is the same participant on every edge and the
   booths bucket gives them back their booth.
2. **Connection**: viser's client connects to the viser server (``?websocket=ws://HOST:PORT``,
   set by the script from the address the page came from).
3. **Failover**: the page holds an ``EventSource`` on ``/alive`` here; when it breaks (the edge
   killed, stopped or unreachable) the script probes this edge and then every peer of
   ``--peers`` in turn (``/alive?probe=1``, :data:`PROBE_TIMEOUT_MS` each), and the first that
   answers gets the tab, with its token. If none answers it tries again every
   :data:`RETRY_MS`.

A tab that opens the viser server's port directly still joins (as ``web-<n>``), without
identity or failover.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import threading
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
ALIVE_EVERY_S = 1.0
"""Comment lines on the ``/alive`` stream this often (proxies keep an active stream open)."""
PROBE_TIMEOUT_MS = 400
"""An edge that does not answer its probe in this long is taken as gone."""
RETRY_MS = 250
"""Pause before probing the whole list again when no edge answered."""
_TOKEN = re.compile(r"[0-9a-f]{32}")

_SCRIPT = """
(() => {
  const config = __CONFIG__;
  const here = new URL(location.href);
  let token = here.searchParams.get("participant");
  if (!/^[0-9a-f]{32}$/.test(token || "")) token = localStorage.getItem(config.key);
  if (!/^[0-9a-f]{32}$/.test(token || "")) {
    const bytes = crypto.getRandomValues(new Uint8Array(16));
    token = Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  }
  localStorage.setItem(config.key, token);
  here.searchParams.delete("participant");
  here.searchParams.set("websocket", "ws://" + here.hostname + ":" + config.viserPort);
  history.replaceState(null, "", here.pathname + "?" + here.searchParams.toString());
  const self = here.origin + "/";
  const edges = [self].concat(config.peers.filter((p) => p !== self));
  window.fanfiveFailover = { token: token, edges: edges, moving: false };
  const probe = async (edge) => {
    const stop = new AbortController();
    const timer = setTimeout(() => stop.abort(), config.probeMs);
    try {
      await fetch(edge + "alive?probe=1", { mode: "no-cors", cache: "no-store",
                                            signal: stop.signal });
      return true;
    } catch (e) {
      return false;
    } finally {
      clearTimeout(timer);
    }
  };
  const move = async () => {
    window.fanfiveFailover.moving = true;
    for (;;) {
      for (const edge of edges.slice(1).concat([self])) {
        if (await probe(edge)) {
          if (edge === self) { watch(); return; }
          location.replace(edge + "?participant=" + token);
          return;
        }
      }
      await new Promise((r) => setTimeout(r, config.retryMs));
    }
  };
  const watch = () => {
    window.fanfiveFailover.moving = false;
    const alive = new EventSource(self + "alive");
    alive.onerror = () => { alive.close(); move(); };
  };
  watch();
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


class FailoverPage:
    """Serve the page (see the module docstring) on ``host:port`` (0: any free port) for the
    viser server on ``viser_port`` of the same host, with the other edges' pages ``peers``."""

    def __init__(self, host: str, port: int, viser_port: int, peers: tuple[str, ...]) -> None:
        config = {"key": VISER_STORAGE_PREFIX + TOKEN_KEY, "viserPort": viser_port,
                  "peers": list(peers), "probeMs": PROBE_TIMEOUT_MS,
                  "retryMs": RETRY_MS}  # fmt: skip
        script = _SCRIPT.replace("__CONFIG__", json.dumps(config))
        html = viser_client_html()
        head = html.index("<head>") + len("<head>")
        page = (html[:head] + "<script>" + script + "</script>" + html[head:]).encode()
        stopping = self._stopping = threading.Event()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                path, _, query = self.path.partition("?")
                if path in ("/", "/index.html"):
                    self._reply(200, "text/html; charset=utf-8", page)
                elif path == "/alive" and "probe=1" in query:
                    self._reply(204, "text/plain", b"")
                elif path == "/alive":
                    self._alive()
                else:
                    self._reply(404, "text/plain", b"not found")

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
                """An event stream of comments until this page stops or the tab goes."""
                self._headers(200, "text/event-stream")
                self.end_headers()
                self.close_connection = True
                try:
                    while True:
                        self.wfile.write(b": alive\n\n")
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
