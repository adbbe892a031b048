"""What the live loop sends each frame: adapters from a :class:`~.pipeline.LiveResult` to the
VR outputs (VMC, VRChat OSC trackers, VMT, per-participant avatar copies) and to files.

Each adapter has ``send(result)`` and ``close()``; a frame without a skeleton pose yet (the
calibration pose at the start) sends nothing to the pose outputs.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from fanfive.control.outputs.avatar_copies import AvatarCopiesSender, avatar_copies_from
from fanfive.control.outputs.avatars_file import AvatarsWriter
from fanfive.control.outputs.osc_frames import OscOutput
from fanfive.control.outputs.vmc import VmcSender
from fanfive.control.outputs.vmt import VmtSender, points_from_pose
from fanfive.control.outputs.vrchat_osc import VrchatTrackerSender, trackers_from_pose

from .pipeline import LiveResult
from .session import SessionSettings

log = logging.getLogger(__name__)


class NetworkOutput(ABC):
    """An OSC sender fed from the live loop; subclasses say what of a result they send."""

    def __init__(self, sender: OscOutput) -> None:
        self.sender = sender

    @abstractmethod
    def send(self, result: LiveResult) -> None: ...

    def close(self) -> None:
        self.sender.close()


class VmcOutput(NetworkOutput):
    """The performer's solved pose as a VMC Performer (bones, root, OK, time)."""

    sender: VmcSender

    def send(self, result: LiveResult) -> None:
        if result.pose is not None:
            self.sender.send_pose(result.pose)


class VrchatOutput(NetworkOutput):
    """Hip and foot trackers (and the head for alignment) as VRChat OSC trackers."""

    sender: VrchatTrackerSender

    def send(self, result: LiveResult) -> None:
        if result.pose is not None:
            trackers, head = trackers_from_pose(result.pose)
            self.sender.send(result.t, trackers, head)


class VmtOutput(NetworkOutput):
    """Hands as SteamVR controllers and waist and feet as trackers, through VMT."""

    sender: VmtSender

    def send(self, result: LiveResult) -> None:
        if result.pose is not None:
            self.sender.send(result.t, points_from_pose(result.pose))


class AvatarCopiesOutput(NetworkOutput):
    """Every participant's own copy of the avatar, one OSC stream per participant."""

    sender: AvatarCopiesSender

    def send(self, result: LiveResult) -> None:
        if result.copies is not None:
            self.sender.send(result.t, avatar_copies_from(result.copies))


class AvatarsCsvOutput:
    """``avatars.csv`` and ``events.csv`` (:mod:`fanfive.control.outputs.avatars_file`)."""

    def __init__(self, out_dir: str | Path) -> None:
        self.writer = AvatarsWriter(out_dir)

    def send(self, result: LiveResult) -> None:
        c, hands, events = result.copies, result.participant_hands, result.events
        if c is not None and hands is not None and events is not None:
            self.writer.write(c, hands, events)

    def close(self) -> None:
        self.writer.close()


def network_outputs(settings: SessionSettings) -> list[NetworkOutput]:
    """The VR outputs the settings enable, each bound to its endpoint."""
    outputs: list[NetworkOutput] = []
    if (e := settings.endpoint("vmc")) is not None:
        outputs.append(VmcOutput(VmcSender(e.host, e.port)))
    if (e := settings.endpoint("vrchat")) is not None:
        outputs.append(VrchatOutput(VrchatTrackerSender(e.host, e.port)))
    if (e := settings.endpoint("vmt")) is not None:
        outputs.append(VmtOutput(VmtSender(e.host, e.port)))
    if (e := settings.endpoint("avatars")) is not None:
        outputs.append(AvatarCopiesOutput(AvatarCopiesSender(e.host, e.port)))
    return outputs


def send_each(outputs: Iterable[Any], result: Any, errors_seen: set[str]) -> None:
    """``result`` to every output; one that fails is logged once per kind of failure (noted in
    ``errors_seen``) and the others still get it."""
    for out in outputs:
        try:
            out.send(result)
        except Exception as exc:
            kind = f"{type(out).__name__}:{type(exc).__name__}"
            if kind not in errors_seen:
                errors_seen.add(kind)
                log.warning("output %s failed: %s", type(out).__name__, exc)
