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
from scipy.spatial.transform import Rotation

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
        chest = next(BONE[n] for n in ("UpperChest", "Chest", "Spine") if BONE[n] in slot)
        neck = next(BONE[n] for n in ("Neck", "Head") if BONE[n] in slot)
        self._frames = {  # bone: (up to, across from, to); long spans, so small offsets agree
            slot[BONE["Hips"]]: (chest, BONE["LeftUpperLeg"], BONE["RightUpperLeg"]),
            slot[chest]: (neck, BONE["LeftUpperArm"], BONE["RightUpperArm"]),
        }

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
        turns: list[Rotation] = []
        for i in range(n_bones):
            parent = turns[self._parent[i]] if self._parent[i] >= 0 else Rotation.identity(n)
            if self._aim[i] < 0:
                turns.append(parent)
                continue
            if i in self._frames:
                up, left, right = self._frames[i]
                rest_frame = _frame(
                    self._rest_of(up) - self._rest[i], self._rest_of(right) - self._rest_of(left)
                )
                now_frame = _frame(
                    three[:, up] - three[:, self._joint[i]], three[:, right] - three[:, left]
                )
                turns.append(now_frame * rest_frame.inv())
            else:
                rest_dir = self._rest[self._aim[i]] - self._rest[i]
                now_dir = three[:, self._joint[self._aim[i]]] - three[:, self._joint[i]]
                turns.append(_swing(parent.apply(rest_dir), now_dir) * parent)
        rest = Rotation.from_quat(np.roll(self.model.rest_wxyzs, -1, axis=1))
        xyzw = np.stack([(turns[i] * rest[i]).as_quat() for i in range(n_bones)], axis=1)
        return three[:, self._joint], np.roll(xyzw, 1, axis=-1).reshape(n, n_bones, 4)

    def _rest_of(self, bone: int) -> np.ndarray:
        """The rest head of a bone (a ``BONE_NAMES`` index) the avatar has."""
        i = np.flatnonzero(self._joint == bone)
        return self._rest[int(i[0])]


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


def _frame(up: np.ndarray, side: np.ndarray) -> Rotation:
    """(N,) rotations whose y is ``up`` (N, 3) and x is ``side`` made square to it."""
    y = up / np.linalg.norm(up, axis=-1, keepdims=True)
    x = side - np.sum(side * y, axis=-1, keepdims=True) * y
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    return Rotation.from_matrix(np.stack([x, y, np.cross(x, y)], axis=-1))


def _swing(a: np.ndarray, b: np.ndarray) -> Rotation:
    """(N,) the smallest rotations taking directions ``a`` onto ``b`` (N, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    w = 1.0 + np.sum(a * b, axis=-1)
    xyz = np.cross(a, b)
    opposite = w < 1e-9
    if np.any(opposite):  # a half turn about any axis square to a
        other = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        xyz[opposite] = np.cross(a, other)[opposite]
        w[opposite] = 0.0
    return Rotation.from_quat(np.concatenate([xyz, w[:, None]], axis=-1))
