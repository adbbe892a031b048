"""Per-participant avatar copies out: one OSC stream carrying every participant's own copy of
the performer's avatar, for a VR world or game engine that renders each participant's copy.

Default receiver 127.0.0.1:39541 (``--avatars HOST:PORT``), 60 Hz cap; bundled per frame in
1400-byte datagrams (see :mod:`fanfive.control.outputs.osc_frames`).

Addresses, with ``{id}`` the participant id percent-encoded (RFC 3986; an id of letters,
digits and ``_ . - ~``, such as every id :mod:`fanfive.control.participants.osc` accepts, is
unchanged). Argument layouts are the VMC protocol's, so a receiver that strips the prefix
``/fanfive/avatar/{id}`` can reuse a VMC parser:

- ``/fanfive/avatar/{id}/Root/Pos   s:"root" f:p.x f:p.y f:p.z f:q.x f:q.y f:q.z f:q.w`` -- the
  copy's root, world frame (Unity's: y up, left-handed, metres); omitted if unknown.
- ``/fanfive/avatar/{id}/Bone/Pos   s:bone   (same 7 floats)`` -- a ``HumanBodyBones`` bone's
  local pose (relative to its parent), one per bone given; omitted if unknown.
- ``/fanfive/avatar/{id}/Point/Pos  s:point  (same 7 floats)`` -- a named point's world pose
  (the six points ``head`` .. ``right_foot``, or the controller's effector targets).
- ``/fanfive/avatar/{id}/Leave`` -- once, in the first frame the participant is gone.
- ``/fanfive/avatar/T  f:time i:count`` -- last in every frame: seconds since this sender's
  first frame, and the number of copies in the frame.

All quaternions are (x, y, z, w), normalised, w >= 0 (:func:`fanfive.control.outputs.vmc.to_vmc`).
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import quote

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.orientation import yaw_pitch_quaternion
from fanfive.pose.body.skeleton import BONE

from .osc_frames import (
    OscOutput,
    osc_message,
    seen_rows,
)
from .vmc import HUMAN_BODY_BONES, to_vmc

DEFAULT_AVATARS_PORT = 39541
AVATAR_PREFIX = "/fanfive/avatar"


def avatar_address(pid: str) -> str:
    """``/fanfive/avatar/{id}`` for participant ``pid`` (percent-encoded, see module doc)."""
    return f"{AVATAR_PREFIX}/{quote(pid, safe='')}"


@dataclass(frozen=True)
class AvatarCopies:
    """Every participant's copy at one time (row ``k`` is participant ``ids[k]``).

    Attributes:
        ids: N participant ids, unique.
        root_positions: (N, 3) metres, world frame; root_rotations: (N, 4) (x, y, z, w).
        bone_names: B ``HumanBodyBones`` names; bone_positions (N, B, 3) local metres;
            bone_rotations (N, B, 4) local (x, y, z, w).
        point_names: P point names; point_positions (N, P, 3) world metres; point_rotations
            (N, P, 4) world (x, y, z, w). NaN anywhere marks that pose unknown.
    """

    ids: tuple[str, ...]
    root_positions: np.ndarray
    root_rotations: np.ndarray
    bone_names: tuple[str, ...] = ()
    bone_positions: np.ndarray | None = None
    bone_rotations: np.ndarray | None = None
    point_names: tuple[str, ...] = ()
    point_positions: np.ndarray | None = None
    point_rotations: np.ndarray | None = None

    def __post_init__(self) -> None:
        n, b, p = len(self.ids), len(self.bone_names), len(self.point_names)
        if len(set(self.ids)) != n:
            raise InputError("AvatarCopies.ids: a participant id appears twice")
        bad = [name for name in self.bone_names if name not in HUMAN_BODY_BONES]
        if bad:
            raise InputError(f"AvatarCopies.bone_names: not a HumanBodyBones name: {bad[0]!r}")
        for name, shape in (
            ("root_positions", (n, 3)),
            ("root_rotations", (n, 4)),
            ("bone_positions", (n, b, 3)),
            ("bone_rotations", (n, b, 4)),
            ("point_positions", (n, p, 3)),
            ("point_rotations", (n, p, 4)),
        ):
            value = getattr(self, name)
            a = np.full(shape, np.nan) if value is None else np.asarray(value, dtype=float)
            if a.shape != shape:
                raise InputError(f"AvatarCopies.{name} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "ids", tuple(self.ids))


def avatar_copies_from(poses: CopyPoses) -> AvatarCopies:
    """The controller's copies as :class:`AvatarCopies` (the VR output): root at
    ``poses.roots`` turned to ``poses.body_yaw``; points ``head`` (position and look-at
    rotation) and, per limb, ``right_hand`` (where the wrist got to, rotated as the lower arm)
    and ``right_hand_target`` (rotation unknown), likewise ``left_...``. The body's bones are
    the performer's own (their VMC stream) and are not repeated per copy."""
    names, positions, rotations = (
        ["head"],
        [poses.to_world(poses.performer.joints[BONE["Head"]])],
        [poses.head_rotation],
    )
    nan = np.full((len(poses), 4), np.nan)
    for limb, pose in poses.limbs.items():
        side = limb.split("_")[0]
        names += [f"{side}_hand", f"{side}_hand_target"]
        positions += [pose.hand, pose.target]
        rotations += [pose.rotations[:, 1], nan]
    root_rotations = yaw_pitch_quaternion(poses.body_yaw, np.zeros(len(poses)))
    return AvatarCopies(
        poses.ids,
        poses.roots,
        root_rotations,
        point_names=tuple(names),
        point_positions=np.stack(positions, axis=1),
        point_rotations=np.stack(rotations, axis=1),
    )


class AvatarCopiesSender(OscOutput):
    """Sends :class:`AvatarCopies` (see the module docstring);
    ``AvatarCopiesSender(host="127.0.0.1", port=39541, rate_hz=60.0, max_packet_bytes=1400)``,
    see :class:`fanfive.control.outputs.osc_frames.OscOutput`."""

    label = "--avatars"
    default_port = DEFAULT_AVATARS_PORT
    _t0: float | None = None
    _present: tuple[str, ...] = ()

    def send(self, t: float, copies: AvatarCopies) -> bool:
        """Send every copy at time ``t`` if the rate cap admits it; True if it was sent."""
        if not self.sender.due(t):
            return False
        if self._t0 is None:
            self._t0 = t
        n = len(copies.ids)
        prefixes = [avatar_address(pid) for pid in copies.ids]
        labels = [("Root/Pos", "root")]
        labels += [("Bone/Pos", name) for name in copies.bone_names]
        labels += [("Point/Pos", name) for name in copies.point_names]
        per = len(labels)
        positions = np.concatenate(
            [copies.root_positions[:, None], copies.bone_positions, copies.point_positions], axis=1
        )
        rotations = np.concatenate(
            [copies.root_rotations[:, None], copies.bone_rotations, copies.point_rotations], axis=1
        )
        fields = to_vmc(positions.reshape(-1, 3), rotations.reshape(-1, 4))
        rows = np.flatnonzero(seen_rows(fields)).tolist()
        keys = [(f"{prefixes[r // per]}/{labels[r % per][0]}", (labels[r % per][1],)) for r in rows]
        messages = self._templates.encode(keys, fields[rows])
        present = set(copies.ids)
        messages += [
            osc_message(f"{avatar_address(pid)}/Leave")
            for pid in self._present
            if pid not in present
        ]
        self._present = copies.ids
        messages.append(osc_message(f"{AVATAR_PREFIX}/T", float(t - self._t0), n))
        self.sender.send_due(messages)
        return True
