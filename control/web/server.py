"""What the participants' page and the stage view share: a viser server set up for fanfive (no
share button: it would open a public tunnel; y up; no world axes) and a page that asks a secret
before anything else."""

from __future__ import annotations

import hmac
import ipaddress
import socket
from collections.abc import Callable
from typing import Any

import numpy as np


def viser_server(host: str, port: int) -> Any:
    """A quiet viser server on ``host:port`` (port 0: any free one)."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False, show_logo=False)
    server.scene.set_up_direction("+y")
    server.scene.world_axes.visible = False
    return server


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


def ask_secret(
    client: Any, ask: str, label: str, button: str, secret: str, then: Callable[[Any], None]
) -> None:
    """Show ``client`` only a prompt for ``secret``; once it is given (compared in constant
    time), clear the prompt and call ``then(client)``. A wrong one says so and asks again."""
    prompt = client.gui.add_markdown(ask)
    field = client.gui.add_text(label, initial_value="")
    enter = client.gui.add_button(button)

    @enter.on_click
    def _(_event: Any) -> None:
        if not hmac.compare_digest(field.value.strip().encode(), secret.encode()):
            prompt.content = "**Wrong " + label.lower().split()[-1] + ".** " + ask
            return
        for handle in (prompt, field, enter):
            handle.remove()
        then(client)


def port_refused(host: str, port: int) -> str | None:
    """Why ``host:port`` cannot be listened on (the OS's reason), or None."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            return exc.strerror or str(exc)
        except (OverflowError, ValueError) as exc:  # a port past 65535
            return str(exc)
    return None


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"
