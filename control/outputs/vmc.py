"""VMC protocol output: fanfive as a Performer sending the avatar's pose to a Marionette
(VSeeFace, Warudo, VNyan, three-vrm receivers), per the VMC protocol's Marionette spec
(protocol.vmc.info).

Default receiver 127.0.0.1:39539 (the protocol's default Marionette port), 60 Hz cap.

Frame: per sent frame, in this order, bundled (see :mod:`fanfive.control.outputs.osc_frames`;
1400-byte datagrams, a 55-bone pose is 4 bundles):

- ``/VMC/Ext/Root/Pos  s:"root" f:p.x f:p.y f:p.z f:q.x f:q.y f:q.z f:q.w`` -- the model root's
  absolute pose (v2.0 form, without the MR scale/offset); omitted when the root is not known.
- ``/VMC/Ext/Bone/Pos  s:name  f:p.x f:p.y f:p.z f:q.x f:q.y f:q.z f:q.w`` -- one per bone given,
  ``name`` a Unity ``HumanBodyBones`` name, the bone's *local* pose (relative to its parent, as
  Unity's ``localPosition`` / ``localRotation``); a bone with a NaN is omitted.
- ``/VMC/Ext/OK  i:loaded=1 i:calibration_state=3 (Calibrated) i:calibration_mode=0 (normal)
  i:tracking_status`` (V2.7 form; 1 when the root is known, else 0; older receivers ignore the
  extra arguments).
- ``/VMC/Ext/T  f:time`` -- seconds since this sender's first frame (a relative time, so it
  keeps float32 precision), last in the frame.

Frame convention: VMC is Unity's frame (y up, left-handed, metres, quaternions x, y, z, w), the
same as fanfive's world frame: :func:`to_vmc` changes no axis; it normalises each quaternion
and picks the sign with w >= 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from fanfive.capture.errors import InputError
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.skeleton import BONE_NAMES, PARENTS, SkeletonPose

from .osc_frames import (
    MessageTemplates,
    OscOutput,
    Pose,
    osc_message,
    pose_fields,
    seen_rows,
    stack_poses,
)

DEFAULT_VMC_PORT = 39539
VMC_PREFIX = "/VMC/Ext"
CALIBRATED = 3  # VMC calibration state: Uncalibrated 0, Waiting 1, Calibrating 2, Calibrated 3
NORMAL_MODE = 0  # VMC calibration mode: normal 0, MR normal 1, MR floor 2

HUMAN_BODY_BONES: tuple[str, ...] = (
    "Hips", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg", "LeftFoot",
    "RightFoot", "Spine", "Chest", "Neck", "Head", "LeftShoulder", "RightShoulder",
    "LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm", "LeftHand", "RightHand",
    "LeftToes", "RightToes", "LeftEye", "RightEye", "Jaw",
    "LeftThumbProximal", "LeftThumbIntermediate", "LeftThumbDistal",
    "LeftIndexProximal", "LeftIndexIntermediate", "LeftIndexDistal",
    "LeftMiddleProximal", "LeftMiddleIntermediate", "LeftMiddleDistal",
    "LeftRingProximal", "LeftRingIntermediate", "LeftRingDistal",
    "LeftLittleProximal", "LeftLittleIntermediate", "LeftLittleDistal",
    "RightThumbProximal", "RightThumbIntermediate", "RightThumbDistal",
    "RightIndexProximal", "RightIndexIntermediate", "RightIndexDistal",
    "RightMiddleProximal", "RightMiddleIntermediate", "RightMiddleDistal",
    "RightRingProximal", "RightRingIntermediate", "RightRingDistal",
    "RightLittleProximal", "RightLittleIntermediate", "RightLittleDistal",
    "UpperChest",
)  # fmt: skip
"""Unity's ``HumanBodyBones`` names in enum order (``LastBone`` is not a bone)."""
_BONE_SET = frozenset(HUMAN_BODY_BONES)


def to_vmc(positions: ArrayLike, rotations: ArrayLike) -> np.ndarray:
    """World-frame poses -> (K, 7) VMC fields ``p.x p.y p.z q.x q.y q.z q.w``.

    Args:
        positions: (K, 3) metres, world frame (= Unity's frame, so no axis changes).
        rotations: (K, 4) quaternions (x, y, z, w), world frame.
    Returns:
        (K, 7): positions unchanged; quaternions normalised with w >= 0. NaN rows stay NaN.
    """
    return pose_fields(np.asarray(positions), np.asarray(rotations))


def vmc_pose_messages(
    templates: MessageTemplates,
    root_position: ArrayLike,
    root_rotation: ArrayLike,
    bone_names: Sequence[str],
    bone_positions: ArrayLike,
    bone_rotations: ArrayLike,
) -> tuple[list[bytes], bool]:
    """The ``/VMC/Ext/Root/Pos`` and ``/VMC/Ext/Bone/Pos`` messages of one pose, and whether
    the root was known. Bones with a NaN, and an unknown root, are left out.

    Args:
        bone_names: B ``HumanBodyBones`` names (an unknown name is an :class:`InputError`).
        bone_positions: (B, 3) local positions, metres. bone_rotations: (B, 4) local (x,y,z,w).
    """
    unknown = [n for n in bone_names if n not in _BONE_SET]
    if unknown:
        raise InputError(f"VMC bones: not a HumanBodyBones name: {unknown[0]!r}")
    root = to_vmc(np.reshape(root_position, (1, 3)), np.reshape(root_rotation, (1, 4)))
    bones = to_vmc(np.reshape(bone_positions, (-1, 3)), np.reshape(bone_rotations, (-1, 4)))
    if bones.shape[0] != len(bone_names):
        raise InputError(f"VMC bones: {len(bone_names)} names but {bones.shape[0]} poses")
    root_known = bool(seen_rows(root)[0])
    keep = np.flatnonzero(seen_rows(bones)).tolist()
    keys = [(f"{VMC_PREFIX}/Root/Pos", ("root",))] if root_known else []
    keys += [(f"{VMC_PREFIX}/Bone/Pos", (bone_names[i],)) for i in keep]
    values = np.concatenate(([root] if root_known else []) + [bones[keep]])
    return templates.encode(keys, values), root_known


def world_rotations(pose: SkeletonPose) -> np.ndarray:
    """(J, 4) world rotations (x, y, z, w) of a solved pose's bones, :data:`BONE_NAMES` order."""
    local = pose.local_rotations
    world = np.empty_like(local)
    world[0] = local[0]
    for j in range(1, len(BONE_NAMES)):
        world[j] = quat.multiply(world[PARENTS[j]], local[j])
    return world


def joint_poses(pose: SkeletonPose, joints: Mapping[str, str]) -> dict[str, Pose]:
    """World poses of chosen joints: ``name -> bone`` gives ``name -> (the bone's joint
    position (3,), its world rotation (4,))`` (rotation relative to the T-pose facing +z)."""
    world = world_rotations(pose)
    out: dict[str, Pose] = {}
    for name, bone in joints.items():
        j = BONE_NAMES.index(bone)
        out[name] = (pose.joint_positions[j].copy(), world[j].copy())
    return out


def skeleton_bones(pose: SkeletonPose) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """A solved pose as VMC bones: names, local positions (J, 3) and local rotations (J, 4).

    The root (``/VMC/Ext/Root/Pos``) is taken to be the world origin with no rotation, so Hips'
    local pose is its world pose (``pose.root_position`` and ``pose.local_rotations[0]``). Every
    other bone's local position is its joint relative to its parent's joint in the parent bone's
    frame (the skeleton's rest offset), its local rotation the pose's. Rotations are relative to
    the T-pose facing +z, i.e. a normalised humanoid (a VRM 0.x model's own bones are).
    """
    world = world_rotations(pose)
    parent = np.maximum(np.array(PARENTS), 0)
    steps = pose.joint_positions - pose.joint_positions[parent]
    positions = quat.rotate(quat.conjugate(world[parent]), steps)
    positions[0] = pose.root_position
    return BONE_NAMES, positions, pose.local_rotations.copy()


class VmcSender(OscOutput):
    """Sends the performer's avatar pose to a VMC Marionette (see the module docstring);
    ``VmcSender(host="127.0.0.1", port=39539, rate_hz=60.0, max_packet_bytes=1400)``, see
    :class:`fanfive.control.outputs.osc_frames.OscOutput`."""

    label = "--vmc"
    default_port = DEFAULT_VMC_PORT
    _t0: float | None = None

    def send(
        self,
        t: float,
        root_position: ArrayLike,
        root_rotation: ArrayLike,
        bones: Mapping[str, Pose],
    ) -> bool:
        """Send one pose if the rate cap admits time ``t``; True if it was sent.

        Args:
            t: the pose's time, seconds (the capture time of its frame).
            root_position: (3,) metres, world frame; root_rotation: (4,) (x, y, z, w).
            bones: ``HumanBodyBones`` name -> (local position (3,), local rotation (4,)).
        """
        if not self.sender.due(t):
            return False
        names, p, q = stack_poses(bones, "VMC bones")
        self._send_due(t, root_position, root_rotation, names, p, q)
        return True

    def send_pose(
        self,
        pose: SkeletonPose,
        root_position: ArrayLike = (0.0, 0.0, 0.0),
        root_rotation: ArrayLike = (0.0, 0.0, 0.0, 1.0),
    ) -> bool:
        """Send a solved pose (see :func:`skeleton_bones`) at its own time ``pose.t`` if the
        rate cap admits it. ``root_*`` place the model root; the default (world origin) keeps
        the avatar where the performer is. A performer facing the camera faces world -z; a
        receiver whose camera looks at the avatar's front sees them from behind unless the root
        turns them (a 180-degree yaw, ``(0, 1, 0, 0)``)."""
        if not self.sender.due(pose.t):
            return False
        names, p, q = skeleton_bones(pose)
        self._send_due(pose.t, root_position, root_rotation, names, p, q)
        return True

    def _send_due(
        self,
        t: float,
        root_position: ArrayLike,
        root_rotation: ArrayLike,
        names: Sequence[str],
        p: np.ndarray,
        q: np.ndarray,
    ) -> None:
        messages, root_known = vmc_pose_messages(
            self._templates, root_position, root_rotation, names, p, q
        )
        if self._t0 is None:
            self._t0 = t
        messages.append(
            osc_message(f"{VMC_PREFIX}/OK", 1, CALIBRATED, NORMAL_MODE, int(root_known))
        )
        messages.append(osc_message(f"{VMC_PREFIX}/T", float(t - self._t0)))
        self.sender.send_due(messages)
