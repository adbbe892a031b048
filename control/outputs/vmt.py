"""SteamVR virtual trackers and controllers through VMT (Virtual Motion Tracker,
gpsnmeajp/VirtualMotionTracker), so the performer's hands (and any other point) reach SteamVR
applications such as VRChat, which takes no hands over its own OSC trackers.

Default receiver 127.0.0.1:39570 (the VMT driver's input port), 60 Hz cap.

Message, one per device, bundled per frame (see :mod:`fanfive.control.outputs.osc_frames`):

    /VMT/Room/Unity  i:index i:enable f:timeoffset f:x f:y f:z f:qx f:qy f:qz f:qw

``index`` is the virtual device number (0..57 in VMT's documentation); ``enable`` the device
mode (:data:`VMT_MODES`; 0 disables the device: not connected / not tracking); ``timeoffset``
is always 0 (VMT's documentation: "usually 0"); position metres and rotation quaternion in
Unity's left-handed frame, in VMT's *room* space (the SteamVR play space, after the room matrix
the VMT Manager sets). VMT registers a device's type (tracker or controller) only the first
time it sees that index after SteamVR starts.

Devices (:data:`DEFAULT_VMT_DEVICES`, six-point names):

    index 0  left_hand   mode 5  left controller, Index-compatible
    index 1  right_hand  mode 6  right controller, Index-compatible
    index 2  waist       mode 1  tracker     (only if passed)
    index 3  left_foot   mode 1  tracker     (only if passed)
    index 4  right_foot  mode 1  tracker     (only if passed)

A device whose point is not seen (NaN) is sent with ``enable = 0`` that frame, so SteamVR shows
it as not tracking instead of frozen. Do not enable the hand controllers next to real
controllers of the same hands.

Frame convention: ``/VMT/Room/Unity`` is Unity's frame, the same as fanfive's world frame:
:func:`to_vmt` changes no axis; it normalises each quaternion and picks w >= 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fanfive.capture.errors import InputError
from fanfive.pose.body.skeleton import SkeletonPose

from .osc_frames import (
    DEFAULT_HOST,
    DEFAULT_MAX_PACKET_BYTES,
    DEFAULT_RATE_HZ,
    OscOutput,
    Pose,
    pose_fields,
    seen_rows,
    stack_poses,
)
from .vmc import joint_poses

DEFAULT_VMT_PORT = 39570
VMT_ADDRESS = "/VMT/Room/Unity"
VMT_MAX_INDEX = 57

VMT_MODES: dict[str, int] = {
    "disabled": 0,
    "tracker": 1,
    "left_controller": 2,
    "right_controller": 3,
    "tracking_reference": 4,
    "left_index_controller": 5,
    "right_index_controller": 6,
    "vive_tracker": 7,
}
"""VMT ``enable`` values (VMT's API documentation)."""


@dataclass(frozen=True)
class VmtDevice:
    """One VMT virtual device: its ``index`` (0..57) and its ``mode`` (a :data:`VMT_MODES` value,
    not 0)."""

    index: int
    mode: int

    def __post_init__(self) -> None:
        if not 0 <= self.index <= VMT_MAX_INDEX:
            raise InputError(f"VMT device index must be 0..{VMT_MAX_INDEX}, got {self.index}")
        if self.mode not in VMT_MODES.values() or self.mode == 0:
            raise InputError(f"VMT device mode must be one of 1..7, got {self.mode}")


DEFAULT_VMT_DEVICES: dict[str, VmtDevice] = {
    "left_hand": VmtDevice(0, VMT_MODES["left_index_controller"]),
    "right_hand": VmtDevice(1, VMT_MODES["right_index_controller"]),
    "waist": VmtDevice(2, VMT_MODES["tracker"]),
    "left_foot": VmtDevice(3, VMT_MODES["tracker"]),
    "right_foot": VmtDevice(4, VMT_MODES["tracker"]),
}
"""Six-point name -> VMT device."""

POINT_JOINTS: dict[str, str] = {
    "left_hand": "LeftHand",
    "right_hand": "RightHand",
    "waist": "Hips",
    "left_foot": "LeftFoot",
    "right_foot": "RightFoot",
}
"""Six-point name -> the skeleton joint (the wrist for a hand, the ankle for a foot)."""
DEFAULT_VMT_POINTS: tuple[str, ...] = ("left_hand", "right_hand")


def points_from_pose(
    pose: SkeletonPose, names: Sequence[str] = DEFAULT_VMT_POINTS
) -> dict[str, Pose]:
    """The points ``names`` of a solved pose for :meth:`VmtSender.send`: each joint's world
    position and its bone's world rotation (identity = the T-pose facing +z)."""
    unknown = [n for n in names if n not in POINT_JOINTS]
    if unknown:
        raise InputError(f"VMT points: no joint for {unknown[0]!r}")
    return joint_poses(pose, {n: POINT_JOINTS[n] for n in names})


def to_vmt(positions: ArrayLike, rotations: ArrayLike) -> np.ndarray:
    """World-frame poses -> (K, 7) ``/VMT/Room/Unity`` fields ``x y z qx qy qz qw``.

    Args:
        positions: (K, 3) metres, world frame (= Unity's frame: no axis changes).
        rotations: (K, 4) quaternions (x, y, z, w).
    Returns:
        (K, 7): positions unchanged; quaternions normalised with w >= 0; NaN rows stay NaN.
    """
    return pose_fields(np.asarray(positions), np.asarray(rotations))


class VmtSender(OscOutput):
    """Sends points as VMT virtual devices (see the module docstring);
    ``VmtSender(host="127.0.0.1", port=39570, rate_hz=60.0, max_packet_bytes=1400,
    devices=None)``, see :class:`fanfive.control.outputs.osc_frames.OscOutput`.

    Args:
        devices: point name -> :class:`VmtDevice`; default :data:`DEFAULT_VMT_DEVICES`.
    """

    label = "--vmt"
    default_port = DEFAULT_VMT_PORT

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int | None = None,
        rate_hz: float | None = DEFAULT_RATE_HZ,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
        devices: Mapping[str, VmtDevice] | None = None,
    ) -> None:
        self.devices = dict(DEFAULT_VMT_DEVICES if devices is None else devices)
        indices = [d.index for d in self.devices.values()]
        if len(set(indices)) != len(indices):
            raise InputError("VMT devices: two points share one index")
        super().__init__(host, port, rate_hz, max_packet_bytes)

    def send(self, t: float, points: Mapping[str, Pose]) -> bool:
        """Send one frame if the rate cap admits time ``t``; True if it was sent.

        Args:
            t: the frame's time, seconds.
            points: point name (a key of ``devices``) -> (position (3,) metres, rotation (4,)
                (x, y, z, w)), world frame; an unknown name is an :class:`InputError`.
        """
        unknown = [name for name in points if name not in self.devices]
        if unknown:
            raise InputError(f"VMT points: no device for {unknown[0]!r}")
        if not self.sender.due(t):
            return False
        names, p, q = stack_poses(points, "VMT points")
        fields = to_vmt(p, q)
        seen = seen_rows(fields)
        keys = []
        for name, ok in zip(names, seen, strict=True):
            device = self.devices[name]
            keys.append((VMT_ADDRESS, (device.index, device.mode if ok else 0, 0.0)))
        values = np.where(seen[:, None], fields, np.array([0, 0, 0, 0, 0, 0, 1.0]))
        self.sender.send_due(self._templates.encode(keys, values))
        return True
