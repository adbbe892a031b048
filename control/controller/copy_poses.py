"""Every copy of the avatar at one time: what one controller update gives the outputs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError

from .contact import ContactEvents
from .interaction import CopyFrames, PerformerFrame
from .lazy import lazy
from .limbs import LimbPose
from .orientation import yaw_pitch_quaternion


@dataclass(frozen=True)
class CopyPoses:
    """Every copy of the avatar at one time, one per participant (for the VR outputs).

    Copy i is the performer's pose (``performer``: six points and skeleton joints in the
    performer's body frame) re-rooted at ``roots[i]`` and turned to ``body_yaw[i]``
    (:meth:`to_world`), with its head turned to ``head_rotation[i]`` and each interaction's
    limb replaced by ``limbs[limb]`` row i.

    Attributes:
        t: seconds.
        ids: participant ids, row order.
        roots: (N, 3) floor spots, metres, world frame (the performer's floor point under the
            waist maps here).
        body_yaw: (N,) world yaw, radians (yaw ``a`` faces (sin a, 0, cos a)).
        head_yaw: (N,) head yaw relative to the body, radians.
        head_pitch: (N,) head pitch, radians, positive looking down.
        limbs: limb name -> :class:`LimbPose` (``"right_arm"`` from the high-five).
        performer: the performer this frame, body frame.
        performer_stale: True when this frame's performer sample lacked the waist/head or the
            right hand, so the last complete one was used.
        interaction: (N,) int8 indices into
            :data:`~fanfive.control.participants.table.INTERACTION_KINDS`, what each copy's right
            hand is doing; ``None`` when the right arm has no choice of interaction.
    """

    t: float
    ids: tuple[str, ...]
    roots: np.ndarray
    body_yaw: np.ndarray
    head_yaw: np.ndarray
    head_pitch: np.ndarray
    limbs: dict[str, LimbPose]
    performer: PerformerFrame
    performer_stale: bool = False
    interaction: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        if self.roots.shape != (n, 3):
            raise InputError(f"CopyPoses.roots must have shape ({n}, 3)")
        for name in ("body_yaw", "head_yaw", "head_pitch"):
            if getattr(self, name).shape != (n,):
                raise InputError(f"CopyPoses.{name} must have shape ({n},)")
        for limb, pose in self.limbs.items():
            if len(pose.target_local) != n:
                raise InputError(f"CopyPoses.limbs[{limb!r}] has {len(pose.target_local)} rows")

    def __len__(self) -> int:
        return len(self.ids)

    @lazy
    def head_rotation(self) -> np.ndarray:
        """(N, 4) world head rotations (x, y, z, w), looking at the participants' heads."""
        return yaw_pitch_quaternion(self.body_yaw + self.head_yaw, self.head_pitch)

    @property
    def right_hand_target(self) -> np.ndarray:
        """(N, 3) the high-five hand targets, metres, world frame."""
        return self.limbs["right_arm"].target

    @property
    def right_hand(self) -> np.ndarray:
        """(N, 3) where the copies' right wrists got to, metres, world frame."""
        return self.limbs["right_arm"].hand

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Performer-body-frame points (3,) or (N, 3) to each copy's world position (N, 3)."""
        return CopyFrames(self.roots, self.body_yaw).to_world(local)


@dataclass(frozen=True)
class FrameOutput:
    """What one controller update produced."""

    copies: CopyPoses
    events: ContactEvents
