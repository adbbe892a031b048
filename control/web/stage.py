"""The stage view: every copy at its booth and every participant's hand, for the performer and
the operator, on a port of its own (the participants' port + 1), in the web process.

A tab sees nothing until it gives the operator token the show printed at start (the viser app
never sees a page's URL, so the token is asked on the page); a participant's page has no way
to it. Everything it draws lives in that tab's own scene, never in viser's shared scene.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from .body import bone_instances, unit_cylinder
from .server import ask_secret, viser_server
from .three_frame import to_three

log = logging.getLogger(__name__)

HAND_COLOUR = (60, 140, 255)
STAGE_COPY_COLOUR = (235, 130, 70)


@dataclass
class StageFrame:
    """What the stage shows at one time: every copy's joints (N, J, 3) and every participant's
    right hand (N, 3), world frame, metres, rows in ``ids`` order; a status line."""

    t: float
    ids: tuple[str, ...]
    joints: np.ndarray
    hands: np.ndarray
    status: str


class StagePage:
    """The stage's viser server (see the module docstring)."""

    def __init__(self, host: str, port: int, token: str) -> None:
        self.token = token
        self.server = viser_server(host, port)
        self._views: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()
        self._cylinder = unit_cylinder()
        self.server.on_client_connect(self._ask_token)
        self.server.on_client_disconnect(self._gone)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _ask_token(self, client: Any) -> None:
        ask = "**fanfive stage.** Enter the operator token the show printed."
        ask_secret(client, ask, "Operator token", "Enter", self.token, self._open)

    def _open(self, client: Any) -> None:
        scene = client.scene
        scene.add_grid("/floor", width=80, height=80, plane="xz", cell_size=1.0)
        vertices, faces = self._cylinder
        none = np.zeros((0, 3))
        view = {
            "copies": scene.add_batched_meshes_simple(
                "/copies", vertices, faces, np.zeros((0, 4)), none, batched_colors=STAGE_COPY_COLOUR
            ),
            "hands": scene.add_point_cloud(
                "/hands", points=np.zeros((0, 3)), colors=HAND_COLOUR, point_size=0.08
            ),
            "status": client.gui.add_markdown("waiting for the first frame"),
        }
        client.camera.position = (0.0, 18.0, 28.0)
        client.camera.look_at = (0.0, 0.0, 0.0)
        with self._lock:
            self._views[client.client_id] = {**view, "client": client}

    def _gone(self, client: Any) -> None:
        with self._lock:
            self._views.pop(client.client_id, None)

    @property
    def watching(self) -> int:
        with self._lock:
            return len(self._views)

    def show(self, frame: StageFrame) -> None:
        with self._lock:
            views = list(self._views.values())
        if not views:
            return
        positions, wxyzs, scales = bone_instances(frame.joints)
        flat = (a.reshape(-1, a.shape[-1]) for a in (positions, wxyzs, scales))
        positions, wxyzs, scales = flat
        colours = np.tile(np.array(STAGE_COPY_COLOUR, np.uint8), (len(scales), 1))
        hands = to_three(frame.hands[np.all(np.isfinite(frame.hands), axis=1)]).astype(np.float32)
        text = f"**t = {frame.t:.1f} s**, {len(frame.ids)} copies. {frame.status}"
        for view in views:
            try:
                with view["client"].atomic():
                    view["copies"].batched_positions = positions
                    view["copies"].batched_wxyzs = wxyzs
                    view["copies"].batched_scales = scales
                    view["copies"].batched_colors = colours
                    view["hands"].points = hands
                    view["hands"].colors = np.tile(np.array(HAND_COLOUR, np.uint8), (len(hands), 1))
                    view["status"].content = text
            except Exception:
                log.exception("stage: frame not shown")

    def stop(self) -> None:
        self.server.stop()
