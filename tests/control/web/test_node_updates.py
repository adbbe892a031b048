"""What :mod:`fanfive.control.web.node_updates` relies on in viser, checked on a real viser
server and a websocket client (no browser): a copy's update written straight to the tab's
socket is exactly the message viser itself sends for it, it never overtakes what viser has
queued for the tab, and a tab that does not read is never sent a queue of updates. A change in
viser's private state or wire format fails these."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from websockets.sync.client import ClientConnection, connect

from fanfive.control.web.body import unit_cylinder
from fanfive.control.web.node_updates import DirectUpdates, update_node
from fanfive.control.web.server import viser_server
from fanfive.control.web.wire import Window, camera_message, decode, subprotocol

pytestmark = pytest.mark.slow
BONES = 54


class Tab:
    """A viser server with one connected tab, its ``/copy`` batched mesh added."""

    def __init__(self) -> None:
        self.server = viser_server("127.0.0.1", 0)
        self.joined = threading.Event()
        self.server.on_client_connect(self._join)
        self.updates = DirectUpdates(self.server)
        self.ws: ClientConnection = connect(
            f"ws://127.0.0.1:{self.server.get_port()}", subprotocols=[subprotocol()]
        )
        self.ws.send(camera_message())
        assert self.joined.wait(30)
        while self.windows(0.5):  # the scene so far
            pass

    def _join(self, client) -> None:
        vertices, faces = unit_cylinder()
        self.client = client
        self.copy = client.scene.add_batched_meshes_simple(
            "/copy", vertices, faces, np.zeros((0, 4)), np.zeros((0, 3))
        )
        self.joined.set()

    def on_loop(self, call) -> None:
        """Run ``call()`` on the server's event loop and wait for it."""
        done = threading.Event()

        def run() -> None:
            call()
            done.set()

        self.server.get_event_loop().call_soon_threadsafe(run)
        assert done.wait(10)

    def windows(self, timeout: float) -> list[Window]:
        """Every window the tab receives until none comes for ``timeout`` s."""
        out: list[Window] = []
        while True:
            try:
                raw = self.ws.recv(timeout=timeout)
            except TimeoutError:
                return out
            assert isinstance(raw, bytes)
            out.append(decode(raw))

    def close(self) -> None:
        self.ws.close()
        self.server.stop()


@pytest.fixture
def tab() -> Iterator[Tab]:
    t = Tab()
    yield t
    t.close()


def _bones(seed: int) -> dict[str, np.ndarray]:
    """A copy's props, as a page has them: rows of every copy's arrays, in whatever memory
    layout the arithmetic left them (here column-major: not C-contiguous)."""
    rng = np.random.default_rng(seed)
    return {
        "batched_positions": np.asfortranarray(rng.normal(size=(BONES, 3)), np.float32),
        "batched_wxyzs": np.asfortranarray(rng.normal(size=(BONES, 4)), np.float32),
    }


def _copy_updates(windows: list[Window]) -> list[tuple[dict, dict[str, bytes]]]:
    """Each ``/copy`` update received: the message and its props' bytes."""
    out = []
    for w in windows:
        for m in w.of_type("SceneNodeUpdateMessage"):
            if m["name"] == "/copy":
                props = {k: w.buffers[v["__binary_index"]] for k, v in m["updates"].items()}
                out.append((m, props))
    return out


def test_a_direct_update_is_the_message_viser_sends_for_it(tab):
    bones = _bones(1)
    update_node(tab.client, tab.copy, **bones)
    tab.client.flush()
    [(by_viser, viser_props)] = _copy_updates(tab.windows(1.0))
    tab.on_loop(lambda: tab.updates.send([(tab.client, tab.copy, bones)]))
    [(direct, direct_props)] = _copy_updates(tab.windows(1.0))
    assert (tab.updates.written, tab.updates.queued) == (1, 0)
    assert direct == by_viser
    assert direct_props == viser_props == {k: v.tobytes() for k, v in bones.items()}


def test_an_update_never_overtakes_what_viser_has_queued_for_the_tab(tab):
    bones = _bones(2)
    held = threading.Event()

    def queue_then_update() -> None:
        with tab.client.atomic():  # viser holds this until the block ends
            tab.copy.visible = False
            tab.updates.send([(tab.client, tab.copy, bones)])
        held.set()

    tab.on_loop(queue_then_update)
    assert held.wait(5)
    windows = tab.windows(1.0)
    assert tab.updates.queued == 1 and tab.updates.written == 0
    order = [m["type"] for w in windows for m in w.messages if m.get("name") == "/copy"]
    assert order == ["SetSceneNodeVisibilityMessage", "SceneNodeUpdateMessage"]
    [(_, props)] = _copy_updates(windows)
    assert props == {k: v.tobytes() for k, v in bones.items()}


def test_a_tab_that_does_not_read_is_never_sent_a_queue_of_updates(tab):
    """Updates written while the tab reads nothing: once the sockets' own buffers are full,
    the rest are dropped (the server's send buffer holds at most one beyond them), and the tab
    gets exactly those written, in order."""
    frames = [_bones(10), _bones(11)]
    n = 6000  # 1.5 kB each: far past loopback's socket buffers
    tab.on_loop(lambda: tab.updates.send([(tab.client, tab.copy, frames[k % 2]) for k in range(n)]))
    deadline = time.monotonic() + 30
    while tab.updates.written + tab.updates.skipped < n and time.monotonic() < deadline:
        time.sleep(0.05)
    connection = next(iter(tab.server._websock_server._live_connections.values()))
    waiting = connection.transport.get_write_buffer_size()
    assert tab.updates.skipped > 0 and tab.updates.written + tab.updates.skipped == n
    assert waiting <= 2048  # one update is about 1.7 kB
    got = _copy_updates(tab.windows(2.0))
    assert len(got) == tab.updates.written
    expected = [frames[k % 2]["batched_positions"].tobytes() for k in range(len(got))]
    assert [props["batched_positions"] for _, props in got] == expected
