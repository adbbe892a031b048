"""The stage view: every copy at its booth and every participant's hand, for the performer and
the operator, on a port of its own (the participants' port + 1), in the web process. A live
show's stage also has the camera image with the tracked points drawn (:class:`CameraPanel`) and
the live status line.

A tab sees nothing until it gives the operator token the show printed at start (the viser app
never sees a page's URL, so the token is asked on the page); a participant's page has no way
to it. Everything it draws lives in that tab's own scene, never in viser's shared scene.
:class:`StageScene` is the drawing, shared with ``fanfive view``
(:mod:`fanfive.control.web.viewer`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .body import bone_instances, instance_rgb, unit_cylinder
from .camera_view import CameraImage
from .server import ask_secret, viser_server
from .three_frame import to_three

log = logging.getLogger(__name__)

HAND_COLOUR = (60, 140, 255)
STAGE_COPY_COLOUR = (235, 130, 70)
FLASH_COLOUR = (255, 240, 90)
PERFORMER_COLOUR = (150, 90, 220)
"""The performer's own pose, beside the copies (a colour no copy has)."""


@dataclass
class StageFrame:
    """What the stage shows at one time: every copy's joints (N, J, 3) and every participant's
    right hand (N, 3), world frame, metres, rows in ``ids`` order; a status line; optionally
    which copies flash (N,) bool (a contact event just now) and the performer's own joints
    (J, 3), world frame."""

    t: float
    ids: tuple[str, ...]
    joints: np.ndarray
    hands: np.ndarray
    status: str
    flashing: np.ndarray | None = None
    performer: np.ndarray | None = None

    def only(self, rows: np.ndarray) -> StageFrame:
        """The frame of ``rows`` only, without the performer (a participant's own view)."""
        flashing = None if self.flashing is None else self.flashing[rows]
        ids = tuple(self.ids[k] for k in rows)
        return StageFrame(self.t, ids, self.joints[rows], self.hands[rows], self.status, flashing)


class StageScene:
    """One tab's drawing of :class:`StageFrame` s: the floor, the copies (a capsule per bone),
    the participants' hands, the performer and a status line, all in ``client``'s own scene."""

    def __init__(self, client: Any, floor_m: float = 80.0) -> None:
        self.client = client
        scene = client.scene
        grid = {"width": floor_m, "height": floor_m, "plane": "xz", "cell_size": 1.0}
        self.floor = scene.add_grid("/floor", **grid)
        vertices, faces = unit_cylinder()
        empty = (np.zeros((0, 4)), np.zeros((0, 3)))
        self.copies = scene.add_batched_meshes_simple(
            "/copies", vertices, faces, *empty, batched_colors=instance_rgb(STAGE_COPY_COLOUR)
        )
        self.performer = scene.add_batched_meshes_simple(
            "/performer", vertices, faces, *empty, batched_colors=instance_rgb(PERFORMER_COLOUR)
        )
        self.hands = scene.add_point_cloud(
            "/hands", points=np.zeros((0, 3)), colors=HAND_COLOUR, point_size=0.08
        )
        self.status = client.gui.add_markdown("waiting for the first frame")

    def draw(self, frame: StageFrame, text: str | None = None) -> None:
        """Show ``frame`` (``text``: the status line; default the frame's own)."""
        positions, wxyzs, scales = _flat(bone_instances(frame.joints))
        bones = len(scales) // max(len(frame.ids), 1)
        colours = np.tile(instance_rgb(STAGE_COPY_COLOUR), (len(frame.ids), 1))
        if frame.flashing is not None:
            colours[frame.flashing] = instance_rgb(FLASH_COLOUR)
        colours = np.repeat(colours, bones, axis=0)
        seen = np.all(np.isfinite(frame.hands), axis=1)
        hands = to_three(frame.hands[seen]).astype(np.float32)
        with self.client.atomic():
            self.copies.batched_positions = positions
            self.copies.batched_wxyzs = wxyzs
            self.copies.batched_scales = scales.astype(np.float32)
            self.copies.batched_colors = colours
            performer = np.zeros((0, *frame.joints.shape[1:]))
            if frame.performer is not None:
                performer = frame.performer[None]
            p, q, s = _flat(bone_instances(performer))
            self.performer.batched_positions = p
            self.performer.batched_wxyzs = q
            self.performer.batched_scales = s.astype(np.float32)
            purple = instance_rgb(PERFORMER_COLOUR)
            self.performer.batched_colors = np.tile(purple, (len(s), 1))
            self.hands.points = hands
            self.hands.colors = np.tile(np.array(HAND_COLOUR, np.uint8), (len(hands), 1))
            self.status.content = text if text is not None else _status(frame)


def _flat(instances: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """(N, B, k) instance arrays as (N * B, k)."""
    return tuple(a.reshape(-1, a.shape[-1]) for a in instances)


def _status(frame: StageFrame) -> str:
    return f"**t = {frame.t:.1f} s**, {len(frame.ids)} copies. {frame.status}"


class CameraPanel:
    """The camera image in a folder of ``client``'s panel, which the operator folds away to
    hide it: the newest :class:`~fanfive.control.web.camera_view.CameraImage`, as the show
    encoded it (sent on as it is, never decoded here), labelled with its frame's time and the
    points drawn."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.folder = client.gui.add_folder("Camera")
        with self.folder:
            blank = np.full((9, 16, 3), 40, np.uint8)
            self.image = client.gui.add_image(blank, label="waiting for the camera", format="jpeg")

    def show(self, image: CameraImage) -> None:
        with self.client.atomic():  # the image and its label reach the tab together
            self.image._data = image.jpeg  # viser's encoded-image prop: no decode, no re-encode
            self.image.label = f"t = {image.t:.2f} s, {image.points}/6 points"


class Participants(Protocol):
    """What the operator's controls act on (the participants' page)."""

    paused: bool

    @property
    def ids(self) -> list[str]: ...
    def remove(self, pid: str, ban: bool = False) -> bool: ...


OBS_BACKGROUND = (0, 177, 64)
"""The plain background for OBS: chroma-key green."""


class StagePage:
    """The stage's viser server (see the module docstring). With ``participants``, an
    operator's tab also has the show's controls: pause (every browser copy and the stage, its
    camera image and status too, hold still; the show itself runs on and records), kick or ban
    a participant, and a plain background for OBS (no floor, status or camera; chroma-key
    green)."""

    def __init__(
        self, host: str, port: int, token: str, participants: Participants | None = None
    ) -> None:
        self.token, self.participants = token, participants
        self.server = viser_server(host, port)
        self._tabs: dict[int, tuple[StageScene, CameraPanel]] = {}
        self._lock = threading.Lock()
        self.server.on_client_connect(self._ask_token)
        self.server.on_client_disconnect(self._gone)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _ask_token(self, client: Any) -> None:
        ask = "**fanfive stage.** Enter the operator token the show printed."
        ask_secret(client, ask, "Operator token", "Enter", self.token, self._open)

    def _open(self, client: Any) -> None:
        view = StageScene(client)
        camera = CameraPanel(client)
        client.camera.position = (0.0, 18.0, 28.0)
        client.camera.look_at = (0.0, 0.0, 0.0)
        plain = client.gui.add_checkbox("Plain background (OBS)", initial_value=False)

        @plain.on_update
        def _(_event: Any) -> None:
            view.floor.visible = not plain.value
            view.status.visible = not plain.value
            camera.folder.visible = not plain.value
            colour = np.array(OBS_BACKGROUND if plain.value else (255, 255, 255), np.uint8)
            client.scene.set_background_image(np.broadcast_to(colour, (2, 2, 3)).copy())

        if self.participants is not None:
            self._controls(client, self.participants)
        with self._lock:
            self._tabs[client.client_id] = (view, camera)

    @staticmethod
    def _controls(client: Any, participants: Participants) -> None:
        """The operator's show controls in ``client``'s panel."""
        gui = client.gui
        pause = gui.add_button("Pause show")
        who = gui.add_text("Participant id", initial_value="")
        kick, ban = gui.add_button("Kick"), gui.add_button("Ban")
        said = gui.add_markdown("")

        @pause.on_click
        def _(_event: Any) -> None:
            participants.paused = not participants.paused
            pause.label = "Resume show" if participants.paused else "Pause show"
            said.content = "Paused." if participants.paused else "Running."

        def remover(banning: bool) -> Any:
            def remove(_event: Any) -> None:
                pid = who.value.strip()
                done = participants.remove(pid, ban=banning)
                verb = "banned" if banning else "kicked"
                said.content = f"{pid} {verb}." if done else f"No participant {pid!r} in the show."

            return remove

        kick.on_click(remover(False))
        ban.on_click(remover(True))

    def _gone(self, client: Any) -> None:
        with self._lock:
            self._tabs.pop(client.client_id, None)

    @property
    def watching(self) -> int:
        with self._lock:
            return len(self._tabs)

    def show(self, frame: StageFrame) -> None:
        """Show every operator's tab ``frame`` (on the stage server's event loop)."""
        self._each(lambda tab: tab[0].draw(frame), "frame")

    def show_camera(self, image: CameraImage) -> None:
        """Show every operator's tab the camera image (on the stage server's event loop)."""
        self._each(lambda tab: tab[1].show(image), "camera image")

    def _each(self, draw: Callable[[tuple[StageScene, CameraPanel]], None], what: str) -> None:
        with self._lock:
            tabs = list(self._tabs.values())
        for tab in tabs:  # one websocket per operator's tab
            try:
                draw(tab)
            except Exception:  # one tab's failure must not stop the others
                log.exception("stage: %s not shown", what)

    def stop(self) -> None:
        self.server.stop()
