"""Updates of a tab's scene node sent for less CPU than viser's setters spend: the only module
that reaches into viser's private state (tests/control/web/test_node_updates.py fails if any
of what it relies on changes).

:func:`update_node` queues one update message of several props through the tab's message
buffer, the way viser's own setters do, without their checks. :class:`DirectUpdates` goes
further: it writes a copy's update straight to the tab's websocket, in viser's wire format
(:func:`~fanfive.control.web.wire.encode`), as the same ``SceneNodeUpdateMessage`` viser would
send, with every tab's message built from one template a frame. Measured with py-spy on the
page's process at 64 tabs (0.52 ms of CPU per update delivered, a core at 30 Hz): the buffer's
push, its window generator's wait, the per-tab serialisation (``as_serializable_dict``, 64 us
an update) and the loop's self-pipe writes were most of it; the socket's own write about a fifth.

It writes to a tab only when viser has nothing queued for that tab (so an update never
overtakes its node's creation, a colour change or a reset; otherwise the update goes through
viser's buffer, in order), and only when the tab's socket has taken everything sent before: a
tab that has not read the last update gets the next frame's instead (the newest wins; no
queue of stale poses builds up in a slow tab's socket).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .wire import encode

log = logging.getLogger(__name__)


def update_node(client: Any, node: Any, **props: np.ndarray) -> None:
    """Send ``client`` one message setting several array props of its scene node ``node`` (a
    batched mesh's ``batched_positions`` and ``batched_wxyzs``, say), as float32.

    viser's own setters send a message per prop and spend about 0.1 ms on each checking its
    type and comparing it with the last value (measured: 0.37 ms for a copy's props each frame,
    against 0.06 ms for this); this queues viser's own scene-node update message through the
    client's scene, the way those setters do, but leaves the handle's record of the props as
    it was: read none of them back, and set a prop either always here or always by its setter.
    """
    from viser._messages import SceneNodeUpdateMessage

    updates = {name: np.asarray(value, np.float32) for name, value in props.items()}
    client.scene._queue_scene_message(SceneNodeUpdateMessage(node.name, updates))


def _message_template(
    name: str, owner: str, props: dict[str, np.ndarray]
) -> tuple[dict[str, Any], list[str]]:
    """viser's serialised form of a ``SceneNodeUpdateMessage`` of ``props`` (each a numpy
    array, placed in the binary buffers after the message), and the props' names in buffer
    order."""
    from viser._messages import SceneNodeUpdateMessage

    message = SceneNodeUpdateMessage(name, props, owner)
    buffers: list[memoryview] = []
    serialised = message.as_serializable_dict(buffers)
    order = sorted(serialised["updates"], key=lambda k: serialised["updates"][k]["__binary_index"])
    return serialised, order


class DirectUpdates:
    """Writes copies' updates straight to their tabs' websockets (see the module docstring),
    on the viser server's event loop.

    Args:
        server: the ``viser.ViserServer`` the tabs are connected to.
    """

    def __init__(self, server: Any) -> None:
        import zstandard

        self._server = server
        self._compressor = zstandard.ZstdCompressor(level=1)  # as viser's own
        self.written = self.queued = self.skipped = 0
        """Updates written to a socket, sent through viser's buffer (it had messages queued),
        and dropped (the tab had not taken the last one), so far."""

    def send(self, updates: Sequence[tuple[Any, Any, dict[str, np.ndarray]]]) -> None:
        """Send each ``(client, handle, props)`` its update of ``props`` of its scene node
        ``handle`` (float32 arrays, each prop of one shape for every tab). Call on the server's
        event loop; the writes happen on it, in order, soon after."""
        if updates:
            asyncio.get_running_loop().create_task(self._write(list(updates)))

    async def _write(self, updates: list[tuple[Any, Any, dict[str, np.ndarray]]]) -> None:
        connections = self._server._websock_server._live_connections
        templates: dict[str, tuple[dict[str, Any], list[str]]] = {}
        now = time.perf_counter()  # viser's clock, by which the tab paces what it receives
        for client, handle, props in updates:
            buffer = client._websock_connection._state.message_buffer
            if buffer.message_from_id or buffer.atomic_counter:  # viser has some queued
                update_node(client, handle, **props)
                client.flush()
                self.queued += 1
                continue
            connection = connections.get(client.client_id)
            if connection is None:  # the tab has gone
                continue
            if connection.transport.get_write_buffer_size():
                self.skipped += 1
                continue
            owner = client.scene._owner_id
            if handle.name not in templates:
                templates[handle.name] = _message_template(handle.name, owner, props)
            template, order = templates[handle.name]
            message = dict(template, owner=owner)
            data = encode([message], [props[k] for k in order], now, self._compressor)
            try:
                await connection.send(data)
            except Exception:  # closed meanwhile: it leaves by viser's disconnect
                log.debug("%s: update not written", client.client_id, exc_info=True)
                continue
            self.written += 1
