"""What the participants' page and the stage view share: a viser server set up for fanfive (no
share button: it would open a public tunnel; y up; no world axes) and a page that asks a secret
before anything else."""

from __future__ import annotations

import hmac
import ipaddress
import socket
from collections.abc import Callable
from typing import Any


def viser_server(host: str, port: int) -> Any:
    """A quiet viser server on ``host:port`` (port 0: any free one)."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False, show_logo=False)
    server.scene.set_up_direction("+y")
    server.scene.world_axes.visible = False
    return server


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
