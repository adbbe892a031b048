"""The avatar following a copy: each of its bones placed at the copy's joint and turned so it
points where the copy's bone points.

The copy arrives as joint positions (fanfive's skeleton, world frame), so the avatar is posed
from them, in three.js's frame, vectorised over copies:

1. Fit, once: the avatar is scaled uniformly so that its floor-to-head chain (foot, lower leg,
   upper leg, hips up the spine to the head: bone lengths, which no pose changes) is as long as
   the copy's. Its proportions stay its own.
2. Place: every bone's head at the copy's joint of the same name, so the avatar's hands are
   exactly where the copy's are (what the high-five needs); where the avatar's proportions
   differ from the performer's a limb stretches or shrinks by the difference.
3. Turn: a bone's turn from rest is the smallest rotation taking its rest direction (to the next
   bone down its chain that the avatar has) onto the copy's, applied after its parent's turn
   (so a forearm's twist is its upper arm's). The hips and the chest, whose twist no single
   direction says, turn as whole frames: up the trunk (hips to chest, chest to neck), and
   across the hips (upper legs) or the shoulders (upper arms). A bone with no bone below it
   (head, hands, toes) turns with its parent.

A skinned vertex then lands at ``position[b] + turn[b] · (scale · rest_vertex - scale ·
rest_position[b])``, blended over its bones.
"""

from __future__ import annotations

import numpy as np

from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.skeleton import BONE, BONE_NAMES, PARENTS

from ..three_frame import to_three
from .model import AvatarModel

_NEXT = {
    "Hips": "Spine", "Spine": "Chest", "Chest": "UpperChest", "UpperChest": "Neck",
    "Neck": "Head", "LeftShoulder": "LeftUpperArm", "RightShoulder": "RightUpperArm",
    **{f"{s}{a}": f"{s}{b}" for s in ("Left", "Right") for a, b in (
        ("UpperArm", "LowerArm"), ("LowerArm", "Hand"), ("UpperLeg", "LowerLeg"),
        ("LowerLeg", "Foot"), ("Foot", "Toes"))},
}  # fmt: skip
"""Each bone's next bone down its chain, which it points at."""
MIN_BONE_M = 0.001
"""A bone shorter than this at rest (in the file: a bone placed on its child) has no direction
and turns with its parent."""
_HEIGHT_CHAIN = ("LeftFoot", "LeftLowerLeg", "LeftUpperLeg", "Hips", "Spine", "Chest",
                 "UpperChest", "Neck", "Head")  # fmt: skip


class AvatarRig:
    """An avatar (:class:`~fanfive.control.web.avatar.model.AvatarModel`) fitted to a
    performer's skeleton, posed from copies' joints (see the module docstring).

    Args:
        model: the avatar at rest.
        joints: (J, 3) one copy's joints, world frame, metres (any pose: only bone lengths
            are used) to fit the avatar's size to.
    """

    def __init__(self, model: AvatarModel, joints: np.ndarray) -> None:
        self.model = model
        bones = [int(b) for b in model.bones]
        self._joint = np.array(bones)
        slot = {b: i for i, b in enumerate(bones)}
        self._parent = np.array([_present_ancestor(b, slot) for b in bones])
        self._aim = np.array([_present_next(b, slot) for b in bones])
        chain = [BONE[n] for n in _HEIGHT_CHAIN if BONE[n] in slot]
        rest = model.rest_positions
        avatar = np.linalg.norm(np.diff(rest[[slot[b] for b in chain]], axis=0), axis=1).sum()
        copy = np.linalg.norm(np.diff(np.asarray(joints, float)[chain], axis=0), axis=1).sum()
        self.scale = float(copy / avatar) if avatar > 1e-9 else 1.0
        self._rest = rest * self.scale
        too_short = np.linalg.norm(rest[self._aim] - rest, axis=1) < MIN_BONE_M
        self._aim[too_short] = -1  # no direction to turn by: it turns with its parent
        chest = next(BONE[n] for n in ("UpperChest", "Chest", "Spine") if BONE[n] in slot)
        neck = next(BONE[n] for n in ("Neck", "Head") if BONE[n] in slot)
        hips = slot[BONE["Hips"]]
        # bone: (up to, across from, to); long spans, so the avatar's and the copy's agree
        self._frames = {
            hips: (chest, BONE["LeftUpperLeg"], BONE["RightUpperLeg"]),
            slot[chest]: (neck, BONE["LeftUpperArm"], BONE["RightUpperArm"]),
        }
        self._rest_frames = {
            i: (self._rest[slot[up]] - self._rest[i], self._rest[slot[b]] - self._rest[slot[a]])
            for i, (up, a, b) in self._frames.items()
        }
        # the bones a level down the hierarchy at a time: each level's parents are all turned
        depth = np.zeros(len(bones), dtype=int)
        for i in range(1, len(bones)):
            depth[i] = depth[self._parent[i]] + 1
        levels = [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]
        self._swings = [k[(self._aim[k] >= 0) & ~np.isin(k, list(self._frames))] for k in levels]
        self._follows = [k[self._aim[k] < 0] for k in levels]
        self._rest_dirs = self._rest[self._aim] - self._rest  # (B, 3); rows of aimless unused

    @property
    def vertices(self) -> np.ndarray:
        """(V, 3) the avatar's rest vertices at the fitted scale, float32."""
        return (self.model.vertices * self.scale).astype(np.float32)

    @property
    def rest_positions(self) -> np.ndarray:
        """(B, 3) the bones' rest heads at the fitted scale."""
        return self._rest

    def pose(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Copies' joints (N, J, 3), world frame, to the avatar's bones: positions (N, B, 3) and
        rotations (N, B, 4) as viser's (w, x, y, z), both three.js's frame."""
        three = to_three(joints)
        n, n_bones = len(three), len(self._joint)
        turns = np.empty((n, n_bones, 4))  # (x, y, z, w) each bone's turn from rest
        for i, (up, left, right) in self._frames.items():
            now_up = three[:, up] - three[:, self._joint[i]]
            now_side = three[:, right] - three[:, left]
            turns[:, i] = quat.aligning(*self._rest_frames[i], now_up, now_side)
        for swing, follow in zip(self._swings, self._follows, strict=True):
            if len(swing):
                parent = turns[:, self._parent[swing]]
                now = three[:, self._joint[self._aim[swing]]] - three[:, self._joint[swing]]
                turn = quat.between(quat.rotate(parent, self._rest_dirs[swing]), now)
                turns[:, swing] = quat.multiply(turn, parent)
            if len(follow):
                turns[:, follow] = turns[:, self._parent[follow]]
        rest = np.roll(self.model.rest_wxyzs, -1, axis=1)
        xyzw = quat.multiply(turns, rest)
        return three[:, self._joint], np.roll(xyzw, 1, axis=-1)


def _present_ancestor(bone: int, slot: dict[int, int]) -> int:
    j = PARENTS[bone]
    while j >= 0 and j not in slot:
        j = PARENTS[j]
    return slot[j] if j >= 0 else -1


def _present_next(bone: int, slot: dict[int, int]) -> int:
    name = _NEXT.get(BONE_NAMES[bone])
    while name is not None and BONE[name] not in slot:
        name = _NEXT.get(name)
    return slot[BONE[name]] if name is not None else -1
