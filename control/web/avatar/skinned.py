"""The user's avatar on the participants' page: one fitted rig posing every copy at once, and
in each participant's own scene a viser skinned mesh whose bones follow its copy.

viser's skinned mesh has one colour and no textures, so the avatar is drawn in the copy's
colour (flashing on a contact like the capsules); its bones are flat (each pose is in the scene's
frame), which is what :class:`~fanfive.control.web.avatar.retarget.AvatarRig` gives.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .model import AvatarModel
from .retarget import AvatarRig

STILL_M = 0.001
STILL_COS = float(np.cos(np.radians(0.25)))
"""A bone that moved less than 1 mm and turned less than 0.5 degrees (|dot| of its
quaternions above cos 0.25 degrees) since it was last sent is not sent again: viser sends one
message per bone position or rotation (22 bones: 44 a frame, about 10 ms of the page's CPU a tab
at load 21, against 0.8 ms for the capsules' one batched update), so the parts that hold still
cost nothing."""


class AvatarCopies:
    """The avatar for every participant of one page (the rig is fitted at the first frame:
    its size is the performer's, known from the copies' joints)."""

    def __init__(self, model: AvatarModel) -> None:
        self.model = model
        self.rig: AvatarRig | None = None

    def pose(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Copies' joints (N, J, 3), world frame, to bone positions (N, B, 3) and rotations
        (N, B, 4) (w, x, y, z), three.js's frame."""
        if self.rig is None:
            self.rig = AvatarRig(self.model, joints[0])
        return self.rig.pose(joints)

    def draw(self, scene: Any, name: str) -> SkinnedCopy:
        """A copy drawn as the avatar at ``name`` in ``scene`` (added at its first pose)."""
        return SkinnedCopy(self, scene, name)


class SkinnedCopy:
    """One participant's copy as the avatar (see :class:`AvatarCopies`)."""

    def __init__(self, avatar: AvatarCopies, scene: Any, name: str) -> None:
        self._avatar, self._scene, self._name = avatar, scene, name
        self.mesh: Any = None
        self._colour: tuple[int, int, int] | None = None
        self._sent: tuple[np.ndarray, np.ndarray] | None = None

    def show(self, positions: np.ndarray, wxyzs: np.ndarray, colour: tuple[int, int, int]) -> None:
        """Pose the bones: positions (B, 3) and rotations (B, 4) (w, x, y, z), three.js."""
        rig = self._avatar.rig
        assert rig is not None, "pose() fits the rig before a copy is shown"
        if self.mesh is None:
            model = rig.model
            self.mesh = self._scene.add_mesh_skinned(
                self._name,
                rig.vertices,
                model.faces,
                bone_wxyzs=model.rest_wxyzs,
                bone_positions=rig.rest_positions,
                skin_weights=model.skin_weights,
                color=colour,
            )
            self._colour = colour
        if self._sent is None:
            moved = np.ones(len(positions), dtype=bool)
        else:
            last_p, last_q = self._sent
            moved = (np.abs(positions - last_p).max(axis=1) >= STILL_M) | (
                np.abs(np.sum(wxyzs * last_q, axis=1)) <= STILL_COS
            )
            positions = np.where(moved[:, None], positions, last_p)
            wxyzs = np.where(moved[:, None], wxyzs, last_q)
        for b in np.flatnonzero(moved):
            self.mesh.bones[b].position = positions[b]
            self.mesh.bones[b].wxyz = wxyzs[b]
        self._sent = positions, wxyzs
        if colour != self._colour:
            self._colour = colour
            self.mesh.color = colour
        self.mesh.visible = True

    def hide(self) -> None:
        if self.mesh is not None:
            self.mesh.visible = False
