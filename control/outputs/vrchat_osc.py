"""VRChat OSC trackers: body points sent to VRChat's calibrated full-body IK, per VRChat's
"OSC Trackers" documentation (docs.vrchat.com/docs/osc-trackers).

Default receiver 127.0.0.1:9000 (VRChat's OSC input port), 60 Hz cap. OSC must be enabled
in VRChat (Action Menu -> Options -> OSC -> Enabled).

Addresses, each ``f f f`` (a Vector3), bundled per frame (see
:mod:`fanfive.control.outputs.osc_frames`; ``sender.sender.bundled = False`` sends plain messages,
for a receiver that reads no bundles):

- ``/tracking/trackers/{n}/position`` -- world position, metres, Unity frame.
- ``/tracking/trackers/{n}/rotation`` -- Euler angles, degrees, Unity's convention (below).
- ``/tracking/trackers/head/position|rotation`` -- optional: VRChat uses the head to align
  the sender's tracking space with its own.

Tracker numbering (:data:`VRCHAT_TRACKERS`): VRChat takes up to 8 trackers (hip, chest, two
feet, two knees, two elbows/upper arms); fanfive fixes which number carries which body part so
that a session is stable from one run to the next:

    1 hip   2 chest   3 left_foot   4 right_foot   5 left_knee   6 right_knee
    7 left_elbow   8 right_elbow

VRChat's documentation advises sending fewer trackers (hip and feet only) unless the tracking is
accurate and drift-free; the caller chooses which ones to pass. VRChat takes **no hand
trackers** over OSC: hands reach VRChat as SteamVR controllers, through
:mod:`fanfive.control.outputs.vmt`.

Frame convention: VRChat uses Unity's coordinate system (+y up, left-handed, 1.0 = 1 m), the
same as fanfive's world frame, so positions are sent unchanged. Rotations are Unity Euler angles
``(x, y, z)`` in degrees with Unity's order: the rotation is applied about the z axis first,
then x, then y (``Quaternion.Euler(x, y, z) = AngleAxis(y, up) * AngleAxis(x, right) *
AngleAxis(z, forward)``). :func:`to_vrchat` converts a quaternion to those angles. A point with
a NaN is not sent in that frame (VRChat keeps its own handling of a silent tracker).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.pose.body.skeleton import SkeletonPose

from .osc_frames import (
    OscOutput,
    Pose,
    pose_fields,
    seen_rows,
    stack_poses,
)
from .vmc import joint_poses

DEFAULT_VRCHAT_PORT = 9000
HEAD = "head"

VRCHAT_TRACKERS: dict[str, int] = {
    "hip": 1,
    "chest": 2,
    "left_foot": 3,
    "right_foot": 4,
    "left_knee": 5,
    "right_knee": 6,
    "left_elbow": 7,
    "right_elbow": 8,
}
"""Body part -> VRChat OSC tracker number."""

TRACKER_JOINTS: dict[str, str] = {
    "hip": "Hips",
    "chest": "UpperChest",
    "left_foot": "LeftFoot",
    "right_foot": "RightFoot",
    "left_knee": "LeftLowerLeg",
    "right_knee": "RightLowerLeg",
    "left_elbow": "LeftLowerArm",
    "right_elbow": "RightLowerArm",
    HEAD: "Head",
}
"""Body part -> the skeleton joint that carries its tracker (a knee tracker sits at the knee
joint, the top of the lower leg; an elbow tracker at the elbow)."""
DEFAULT_TRACKERS: tuple[str, ...] = ("hip", "left_foot", "right_foot")
"""What :func:`trackers_from_pose` sends unless told: VRChat's advice for imperfect tracking."""


def trackers_from_pose(
    pose: SkeletonPose, parts: Sequence[str] = DEFAULT_TRACKERS
) -> tuple[dict[str, Pose], Pose]:
    """The trackers ``parts`` and the head of a solved pose, for :meth:`VrchatTrackerSender.send`:
    each joint's world position and its bone's world rotation."""
    unknown = [p for p in parts if p not in VRCHAT_TRACKERS]
    if unknown:
        raise InputError(f"VRChat trackers: unknown body part {unknown[0]!r}")
    poses = joint_poses(pose, {p: TRACKER_JOINTS[p] for p in (*parts, HEAD)})
    head = poses.pop(HEAD)
    return poses, head


def to_vrchat(positions: ArrayLike, rotations: ArrayLike) -> np.ndarray:
    """World-frame poses -> (K, 6) VRChat fields: position x, y, z (metres, unchanged) and Unity
    Euler angles x, y, z in degrees (applied z, then x, then y, about the fixed axes).

    Args:
        positions: (K, 3) metres, world frame. rotations: (K, 4) quaternions (x, y, z, w).
    Returns:
        (K, 6); rows with a NaN are NaN.
    """
    fields = pose_fields(np.asarray(positions), np.asarray(rotations))
    out = np.full((fields.shape[0], 6), np.nan)
    out[:, :3] = fields[:, :3]
    ok = seen_rows(fields)
    if np.any(ok):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # gimbal lock: any valid angles do
            zxy = Rotation.from_quat(fields[ok, 3:]).as_euler("zxy", degrees=True)
        out[ok, 3:] = zxy[:, [1, 2, 0]]
    return out


class VrchatTrackerSender(OscOutput):
    """Sends body trackers (and optionally the head) to VRChat (see the module docstring);
    ``VrchatTrackerSender(host="127.0.0.1", port=9000, rate_hz=60.0, max_packet_bytes=1400)``,
    see :class:`fanfive.control.outputs.osc_frames.OscOutput`."""

    label = "--vrchat"
    default_port = DEFAULT_VRCHAT_PORT

    def send(self, t: float, trackers: Mapping[str, Pose], head: Pose | None = None) -> bool:
        """Send one frame if the rate cap admits time ``t``; True if it was sent.

        Args:
            t: the frame's time, seconds.
            trackers: body part (a key of :data:`VRCHAT_TRACKERS`) -> (position (3,) metres,
                rotation (4,) (x, y, z, w)), world frame. An unknown part is an
                :class:`InputError`.
            head: the head's pose for alignment, or ``None`` to leave it out.
        """
        unknown = [name for name in trackers if name not in VRCHAT_TRACKERS]
        if unknown:
            raise InputError(f"VRChat trackers: unknown body part {unknown[0]!r}")
        if not self.sender.due(t):
            return False
        poses = dict(trackers)
        if head is not None:
            poses[HEAD] = head
        names, p, q = stack_poses(poses, "VRChat trackers")
        fields = to_vrchat(p, q)
        keys = []
        rows = []
        for i in np.flatnonzero(seen_rows(fields)):
            slot = HEAD if names[i] == HEAD else str(VRCHAT_TRACKERS[names[i]])
            keys += [
                (f"/tracking/trackers/{slot}/position", ()),
                (f"/tracking/trackers/{slot}/rotation", ()),
            ]
            rows += [fields[i, :3], fields[i, 3:]]
        values = np.array(rows).reshape(-1, 3)
        self.sender.send_due(self._templates.encode(keys, values))
        return True
