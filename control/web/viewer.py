"""``fanfive view DIR``: a finished show's stage in the browser, with a timeline and a
participant picker.

Each tab has its own playback (play/pause, a time slider to seek, a speed) and its own view:
``stage`` (every copy, every participant's hand, the performer in purple, contact events
flashing) or one participant's own view (only their copy and their hand, seen from their
recorded head). Frames come from :class:`~fanfive.control.web.recorded_show.RecordedShow`;
drawing is the live stage's (:class:`~fanfive.control.web.stage.StageScene`); with an avatar
(``--avatar``) a participant's own view shows their copy as it, as the live page does.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.pose.body.skeleton import BONE

from .avatar.model import AvatarModel, load_avatar
from .avatar.skinned import AvatarCopies, SkinnedCopy
from .recorded_show import RecordedShow
from .server import is_loopback, port_refused, viser_server
from .stage import FLASH_COLOUR, STAGE_COPY_COLOUR, StageScene
from .three_frame import to_three

log = logging.getLogger(__name__)

TICK_HZ = 30.0
"""How often a playing tab is redrawn."""
SPEEDS = ("0.25", "0.5", "1", "2", "4")
STAGE = "stage"
"""The picker's entry for the whole stage (the others are participant ids)."""
_CHEST = BONE["UpperChest"]


@dataclass
class _Tab:
    """One tab's playback and what it shows."""

    client: Any
    scene: StageScene
    slider: Any
    play: Any
    t: float
    playing: bool = False
    speed: float = 1.0
    view: str = STAGE
    drawn: tuple[float, str] | None = None
    avatar: SkinnedCopy | None = None


class RecordingView:
    """The viewer's viser server on ``host:port`` (port 0: any free one) for ``show``; a
    participant's own view draws their copy as ``avatar`` when one is given."""

    def __init__(
        self,
        show: RecordedShow,
        host: str = "127.0.0.1",
        port: int = 8080,
        avatar: AvatarModel | None = None,
    ) -> None:
        self.show = show
        self.avatar = AvatarCopies(avatar) if avatar is not None else None
        self.server = viser_server(host, port)
        self._tabs: dict[int, _Tab] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.server.on_client_connect(self._open)
        self.server.on_client_disconnect(self._gone)
        self._ticker = threading.Thread(target=self._tick, name="view", daemon=True)
        self._ticker.start()

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _open(self, client: Any) -> None:
        times = self.show.times
        step = float(np.median(np.diff(times))) if len(times) > 1 else 0.1
        gui = client.gui
        gui.add_markdown(f"**fanfive view** {self.show.directory.name}")
        play = gui.add_button("Play")
        slider = gui.add_slider(
            "t [s]", min=float(times[0]), max=float(times[-1]), step=step,
            initial_value=float(times[0]),
        )  # fmt: skip
        speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
        picker = gui.add_dropdown("View", (STAGE, *self.show.ids), initial_value=STAGE)
        tab = _Tab(client, StageScene(client), slider, play, float(times[0]))
        if self.avatar is not None:
            tab.avatar = self.avatar.draw(client.scene, "/avatar")
        self._overview(client)

        @play.on_click
        def _(_event: Any) -> None:
            tab.playing = not tab.playing
            if tab.playing and tab.t >= times[-1]:
                tab.t = float(times[0])
            play.label = "Pause" if tab.playing else "Play"

        @slider.on_update
        def _(event: Any) -> None:
            if event.client is not None:  # the tab's own seek, not the playback moving it
                tab.t = float(slider.value)

        @speed.on_update
        def _(_event: Any) -> None:
            tab.speed = float(speed.value)

        @picker.on_update
        def _(_event: Any) -> None:
            tab.view = str(picker.value)
            if tab.view == STAGE:
                self._overview(client)

        with self._lock:
            self._tabs[client.client_id] = tab

    def _overview(self, client: Any) -> None:
        """Look down on every copy from above and behind the participants."""
        roots = self.show.frame(float(self.show.times[0])).joints[:, 0]
        centre = np.array([roots[:, 0].mean(), 0.0, roots[:, 2].mean()])
        extent = max(float(np.ptp(roots[:, 0])), float(np.ptp(roots[:, 2])), 4.0)
        client.camera.position = to_three(centre + np.array([0.0, 1.3, 0.6]) * extent)
        client.camera.look_at = to_three(centre)

    def _gone(self, client: Any) -> None:
        with self._lock:
            self._tabs.pop(client.client_id, None)

    def _tick(self) -> None:
        last = time.monotonic()
        end = float(self.show.times[-1])
        while not self._stop.wait(1.0 / TICK_HZ):
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                tabs = list(self._tabs.values())
            for tab in tabs:
                if tab.playing:
                    tab.t = min(tab.t + dt * tab.speed, end)
                    if tab.t >= end:
                        tab.playing = False
                        tab.play.label = "Play"
                try:
                    self._draw(tab)
                except Exception:  # one tab's failure must not stop the others
                    log.exception("view: frame not shown")

    def _draw(self, tab: _Tab) -> None:
        k = self.show.index(tab.t)
        key = (float(self.show.times[k]), tab.view)
        if key == tab.drawn:
            return
        tab.drawn = key
        frame = self.show.frame(tab.t)
        if tab.playing:
            tab.slider.value = key[0]
        if tab.avatar is not None:  # drawn again below for a participant's view
            tab.avatar.hide()
            tab.scene.copies.visible = True
        if tab.view == STAGE:
            tab.scene.draw(frame)
            return
        rows = np.flatnonzero(np.array(frame.ids, dtype=object) == tab.view)
        mine = frame.only(rows)
        if not len(rows):
            tab.scene.draw(mine, f"**t = {frame.t:.1f} s**: {tab.view} is not in the show now.")
            return
        head = self.show.heads(frame.t, mine.ids)[0]
        events = self.show.contacts(frame.t, tab.view)
        text = f"**t = {frame.t:.1f} s**, {tab.view}'s own view. High-fives: {events}."
        tab.scene.draw(mine, text)
        if self.avatar is not None and tab.avatar is not None:
            positions, wxyzs = self.avatar.pose(mine.joints)
            flash = mine.flashing is not None and bool(mine.flashing[0])
            with tab.client.atomic():
                colour = FLASH_COLOUR if flash else STAGE_COPY_COLOUR
                tab.avatar.show(positions[0], wxyzs[0], colour)
                tab.scene.copies.visible = False  # the capsules give way to the avatar
        with tab.client.atomic():
            tab.client.camera.position = to_three(head)
            tab.client.camera.look_at = to_three(mine.joints[0, _CHEST])

    def stop(self) -> None:
        self._stop.set()
        self._ticker.join(timeout=5)
        self.server.stop()


def serve_view(
    directory: str,
    host: str,
    port: int,
    ready: Callable[[str], None] | None = None,
    avatar: str = "",
) -> None:
    """Serve ``fanfive view`` for ``directory`` (participants' copies as the ``avatar`` file,
    if given) until interrupted; ``ready(url)`` once up."""
    show = RecordedShow(directory)
    model = load_avatar(avatar) if avatar else None
    why = port_refused(host, port)
    if why is not None:
        raise InputError(f"--web {host}:{port}: cannot serve there ({why})")
    view = RecordingView(show, host, port, model)
    if not is_loopback(host):
        log.warning("--web %s: the view is reachable from other machines", host)
    try:
        if ready is not None:
            ready(f"http://{host}:{view.port}/")
        while True:
            time.sleep(3600)
    finally:
        view.stop()
