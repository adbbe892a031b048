"""The plug-in interfaces of interactions: :class:`Interaction` drives one limb of every copy;
:class:`HandInteraction` is one kind of interaction of the right hand (high-five, handshake,
shoulder tap, head pat) for the participants who chose it
(:class:`~.chosen.ChosenInteractions` runs them side by side).

An :class:`Interaction` drives one limb of every copy of the avatar. Each frame the controller
gives it a :class:`FrameContext` (the performer in their body frame, each copy's facing frame,
each participant's head and hand), asks for the limb's effector targets in each copy's own
frame (:meth:`Interaction.targets`), solves the limb for all copies at once, then hands back
where the effectors got to, in the same frames, for contact events
(:meth:`Interaction.events`). Working in the copies' frames keeps the per-frame cost to what
the interaction itself needs; world positions are made only when an output asks for them.
Joins and leaves reach it through :meth:`Interaction.apply`. All arrays are row-aligned with
the controller's participant table; no loop per participant.

The records made every frame for the interactions (:class:`PerformerFrame`,
:class:`CopyFrames`, :class:`ParticipantRows`, :class:`FrameContext`) are plain dataclasses,
read-only by convention: a frozen dataclass's ``__init__`` sets every field through
``object.__setattr__``, about 4x the cost, and with one copy dataclass inits were a tenth of the
update (py-spy). The outputs a frame hands out (:class:`~.copy_poses.CopyPoses`, its limbs, events)
stay frozen.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError
from fanfive.capture.points import HEAD, RIGHT_HAND, WAIST, SixPoints
from fanfive.control.participants.table import Membership
from fanfive.pose.body.skeleton import BONE, N_BONES, Skeleton, SkeletonPose

from .angles import cos_sin_rows
from .contact import ContactEvents
from .lazy import lazy
from .rows import POINTS, Rows, points3

if TYPE_CHECKING:  # performer_motion imports this module
    from .performer_motion import PerformerSignals

LIMBS: tuple[str, ...] = ("right_arm", "left_arm")
"""Limbs an interaction may drive (two-bone chains UpperArm-LowerArm-Hand of each side)."""
PERFORMER_DEFAULT_YAW = math.pi
"""Facing when no point tells it: the performer faces the camera, world -z."""
_RIGHT_SHOULDER = BONE["RightUpperArm"]
_HIPS = BONE["Hips"]


def rotate_yaw(v: np.ndarray, cos: np.ndarray | float, sin: np.ndarray | float) -> np.ndarray:
    """``v`` (..., 3) turned by the yaw whose cosine and sine are given (broadcast over rows)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([cos * x + sin * z, y, cos * z - sin * x], axis=-1)


@dataclass
class PerformerFrame:
    """The performer at one time in their own body frame: origin the floor point under the
    waist, x right, y up, z forward (metres).

    Attributes:
        t: seconds.
        origin: (3,) world position of the body frame's origin (y = 0).
        yaw: world yaw of the performer's facing, radians.
        points: (6, 3) the six points in the body frame; NaN where unseen.
        joints: (J, 3) skeleton joints (``BONE_NAMES`` order) in the body frame: the solved
            pose's when one was given, else the skeleton's rest pose standing at the waist.
    """

    t: float
    origin: np.ndarray
    yaw: float
    points: np.ndarray
    joints: np.ndarray

    def __post_init__(self) -> None:
        if (
            self.origin.shape != (3,)
            or self.points.shape != (6, 3)
            or self.joints.shape != (N_BONES, 3)
        ):
            raise InputError(
                f"PerformerFrame: origin must be (3,), points (6, 3), joints ({N_BONES}, 3)"
            )

    @classmethod
    def from_six_points(
        cls,
        sample: SixPoints,
        skeleton: Skeleton,
        pose: SkeletonPose | None = None,
        from_hips: np.ndarray | None = None,
    ) -> PerformerFrame:
        """The body frame of a sample.

        With ``pose`` (the performer's solved skeleton pose at this time, world frame): origin
        under its Hips joint, facing its Hips rotation, ``joints`` its joints. Without: origin
        under the waist (or the head when the waist is unseen), facing from the waist's
        rotation, else the head's (point rotations relative to the rest pose, which faces +z,
        as in :mod:`fanfive.pose.body.skeleton`), else :data:`PERFORMER_DEFAULT_YAW`; ``joints`` the
        skeleton's rest pose standing at the waist (``from_hips``: :func:`rest_from_hips` of the
        skeleton, if the caller has it already).
        """
        p = sample.positions
        waist = p[WAIST]
        waist_seen = math.isfinite(waist[0]) and math.isfinite(waist[1]) and math.isfinite(waist[2])
        if pose is not None:
            anchor, facing = pose.root_position, [pose.local_rotations[0].tolist()]
        else:
            anchor = waist if waist_seen else p[HEAD]
            seen = sample.confidence.tolist()
            q = sample.rotations.tolist()
            facing = [q[k] for k in (WAIST, HEAD) if seen[k] > 0]
        origin = np.array([anchor[0], 0.0, anchor[2]])
        yaw = PERFORMER_DEFAULT_YAW
        for x, y, z, w in facing:
            fx, fz = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)
            if math.isfinite(fx + fz) and math.hypot(fx, fz) > 1e-6:
                yaw = math.atan2(fx, fz)
                break
        c, s = math.cos(yaw), -math.sin(yaw)
        points = _turned(p, origin, c, s)
        if pose is None:
            if from_hips is None:
                from_hips = rest_from_hips(skeleton)
            hips = points[WAIST] if waist_seen else skeleton.rest_positions()[_HIPS]
            joints = hips + from_hips
        else:
            joints = _turned(pose.joint_positions, origin, c, s)
        return cls(sample.t, origin, yaw, points, joints)

    @property
    def complete(self) -> bool:
        """Whether the origin and the right hand are known (what every copy needs)."""
        hand = self.points[RIGHT_HAND]
        return math.isfinite(self.origin[0] + self.origin[2]) and math.isfinite(
            hand[0] + hand[1] + hand[2]
        )

    @lazy
    def right_hand_world(self) -> np.ndarray:
        """(3,) the right hand in the world frame, metres."""
        x, y, z = self.points[RIGHT_HAND].tolist()
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ox, oy, oz = self.origin.tolist()
        return np.array([ox + (c * x + s * z), oy + y, oz + (c * z - s * x)])

    @lazy
    def right_hand_from_shoulder(self) -> tuple[float, float, float]:
        """The right hand from the right shoulder (UpperArm) joint, body frame, metres."""
        hx, hy, hz = self.points[RIGHT_HAND].tolist()
        sx, sy, sz = self.joints[_RIGHT_SHOULDER].tolist()
        return hx - sx, hy - sy, hz - sz


def rest_from_hips(skeleton: Skeleton) -> np.ndarray:
    """(J, 3) the skeleton's rest joints relative to its Hips joint, metres."""
    rest = skeleton.rest_positions()
    return rest - rest[_HIPS]


def _turned(v: np.ndarray, origin: np.ndarray, cos: float, sin: float) -> np.ndarray:
    """:func:`rotate_yaw` of ``v - origin`` ((k, 3) and (3,)) by one yaw: the same arithmetic
    in one compiled call (a frame's performer is a few small arrays, where numpy's cost per
    call is nearly all of the time)."""
    out = np.empty(v.shape)
    _turn_points(np.ascontiguousarray(v, dtype=float), origin, cos, sin, out)
    return out


@njit(
    types.void(
        types.float64[:, ::1],
        types.float64[::1],
        types.float64,
        types.float64,
        types.float64[:, ::1],
    ),
    cache=True,
)
def _turn_points(
    v: np.ndarray, origin: np.ndarray, cos: float, sin: float, out: np.ndarray
) -> None:
    for i in range(v.shape[0]):
        x, y, z = v[i, 0] - origin[0], v[i, 1] - origin[1], v[i, 2] - origin[2]
        out[i, 0] = cos * x + sin * z
        out[i, 1] = y
        out[i, 2] = cos * z - sin * x


@dataclass
class CopyFrames:
    """Each copy's facing frame: origin ``roots`` (N, 3) on the floor, world yaw ``yaw`` (N,);
    x right, y up, z toward its participant (metres). ``cos`` and ``sin`` of the yaw are
    computed unless given."""

    roots: np.ndarray
    yaw: np.ndarray
    cos: np.ndarray = None  # type: ignore[assignment]
    sin: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.yaw)
        if self.roots.shape != (n, 3):
            raise InputError(f"CopyFrames: roots must be ({n}, 3), got {self.roots.shape}")
        if self.cos is None or self.sin is None:
            yaw = np.ascontiguousarray(self.yaw, dtype=float)
            cos, sin = np.empty(n), np.empty(n)
            cos_sin_rows(yaw, cos, sin)
            self.cos, self.sin = cos, sin

    def to_local(self, world: np.ndarray) -> np.ndarray:
        """World points (N, 3) into each copy's frame."""
        out = np.empty((len(self.yaw), 3))
        _to_local(points3(self.roots), self._cos(), self._sin(), points3(world), out)
        return out

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Points (N, 3), or one point (3,) shared by all copies, from copy frames to world."""
        n = len(self.yaw)
        out = np.empty((n, 3))
        points = points3(local)
        stride = 0 if np.ndim(local) == 1 else 1
        _to_world(points3(self.roots), self._cos(), self._sin(), points, stride, out)
        return out

    def _cos(self) -> np.ndarray:
        return np.ascontiguousarray(self.cos, dtype=float)

    def _sin(self) -> np.ndarray:
        return np.ascontiguousarray(self.sin, dtype=float)


_ROWS = types.float64[::1]


@njit(inline="always")
def into_copy_frame(
    wx: float, wy: float, wz: float, rx: float, ry: float, rz: float, cos: float, sin: float
) -> tuple[float, float, float]:
    """World point (``wx``, ``wy``, ``wz``) in the frame of a copy with origin (``rx``, ``ry``,
    ``rz``) and yaw of cosine ``cos`` and sine ``sin`` (as :meth:`CopyFrames.to_local`)."""
    dx, dz = wx - rx, wz - rz
    return cos * dx - sin * dz, wy - ry, sin * dx + cos * dz


@njit(
    types.void(POINTS, _ROWS, _ROWS, POINTS, POINTS),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _to_local(
    roots: np.ndarray, cos: np.ndarray, sin: np.ndarray, world: np.ndarray, out: np.ndarray
) -> None:
    # Flat views, indexed 3 i + axis: numba then vectorises the loop (not with [i, axis]).
    r, w, o = roots.ravel(), world.ravel(), out.ravel()
    for i in range(out.shape[0]):
        o[3 * i], o[3 * i + 1], o[3 * i + 2] = into_copy_frame(
            w[3 * i],
            w[3 * i + 1],
            w[3 * i + 2],
            r[3 * i],
            r[3 * i + 1],
            r[3 * i + 2],
            cos[i],
            sin[i],
        )


@njit(
    types.void(POINTS, _ROWS, _ROWS, POINTS, types.intp, POINTS),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _to_world(
    roots: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    local: np.ndarray,
    stride: int,
    out: np.ndarray,
) -> None:
    """``stride`` 1: row i of ``local`` is copy i's; 0: its one row is every copy's."""
    r, p, o = roots.ravel(), local.ravel(), out.ravel()
    for i in range(out.shape[0]):
        c, s = cos[i], sin[i]
        j = 3 * i * stride
        x, y, z = p[j], p[j + 1], p[j + 2]
        o[3 * i] = r[3 * i] + (c * x + s * z)
        o[3 * i + 1] = r[3 * i + 1] + y
        o[3 * i + 2] = r[3 * i + 2] + (c * z - s * x)


@dataclass
class ParticipantRows:
    """What the participants sent, in the controller's row order (world frame, metres).

    Attributes:
        head, right_hand: (N, 3).
        roots: (N, 3) where each one's copy stands (floor).
        head_rotation: (N, 4) (x, y, z, w), NaN rows where not sent; ``None`` if nobody did.
        left_shoulder, right_shoulder: (N, 3), NaN rows where not sent; ``None`` if nobody did.
        interaction: (N,) int8 indices into
            :data:`~fanfive.control.participants.table.INTERACTION_KINDS` (``-1``: default);
            ``None`` when nobody chose.
    """

    head: np.ndarray
    right_hand: np.ndarray
    roots: np.ndarray
    head_rotation: np.ndarray | None = None
    left_shoulder: np.ndarray | None = None
    right_shoulder: np.ndarray | None = None
    interaction: np.ndarray | None = None


@dataclass
class FrameContext:
    """What every interaction sees in one frame (row-aligned arrays, world frame unless said).

    Attributes:
        t: seconds; dt: seconds since the previous frame (0 on the first).
        ids: participant ids in row order.
        performer: the performer in their body frame.
        copies: each copy's facing frame (after this frame's turn).
        participant_head, participant_right_hand: (N, 3) metres.
        participants: everything the participants sent (``None``: only head and hand).
    """

    t: float
    dt: float
    ids: tuple[str, ...]
    performer: PerformerFrame
    copies: CopyFrames
    participant_head: np.ndarray
    participant_right_hand: np.ndarray
    participants: ParticipantRows | None = None

    @lazy
    def participant_right_hand_local(self) -> np.ndarray:
        """(N, 3) each participant's right hand in their copy's frame, metres."""
        return self.copies.to_local(self.participant_right_hand)


class Interaction(ABC):
    """One kind of body interaction driving one limb of every copy.

    Subclasses set ``kind`` (the event kind written to events.csv) and ``limb`` (one of
    :data:`LIMBS`); two interactions in one controller must drive different limbs.
    """

    kind: str
    limb: str

    @abstractmethod
    def reset(self) -> None:
        """Forget every participant."""

    @abstractmethod
    def apply(self, change: Membership, ctx: FrameContext) -> None:
        """Drop left rows, append ``change.n_joined`` rows (the last rows of ``ctx``)."""

    @abstractmethod
    def targets(self, ctx: FrameContext) -> np.ndarray:
        """Effector targets (N, 3) of the limb, metres, each in its copy's frame."""

    @abstractmethod
    def events(self, ctx: FrameContext, reached: np.ndarray) -> ContactEvents:
        """Events of this frame given where the effectors got to, (N, 3) copy frames."""

    def look_at(self, participants: ParticipantRows) -> np.ndarray | None:
        """(N, 3) world points each copy's head looks at this frame, or ``None`` (the
        participant's head; the body always turns toward the participant's head). Called
        before :meth:`apply`, after the rows of this frame are known."""
        return None

    def row_interactions(self) -> np.ndarray | None:
        """(N,) int8 indices into :data:`~fanfive.control.participants.table.INTERACTION_KINDS`:
        what each row's limb does this frame; ``None`` if this interaction has no such choice."""
        return None

    def finish(self, t: float, ids: tuple[str, ...]) -> ContactEvents:
        """Events still open at the end of a run at ``t`` (episodes cut short), closed now."""
        return ContactEvents.none()


class HandInteraction(ABC):
    """One kind of interaction of a copy's right hand with its participant, for the rows
    whose participant chose it (a plug-in of :class:`~.chosen.ChosenInteractions`).

    Each frame, for its rows (:data:`Rows`): the point on the participant it aims at
    (:attr:`aim`) is made for every kind's rows in one pass, is what the copy looks at where
    :attr:`looks_at_aim` (else the participant's face) and is handed over (:meth:`aimed`);
    then :meth:`goal` (what the shared, speed-limited minimum-jerk tracker follows, copy
    frames), :meth:`compose` (the hand target: the tracked point plus what the performer's own
    hand drives exactly, at the performer's speed), :meth:`events` (given where IK got the
    hand).
    :meth:`goal` and :meth:`compose` write their rows of arrays of every row, and
    :meth:`events` reads its rows of one, so that the plug-ins side by side need no gathers
    and scatters of their own.
    Per-row state is row-aligned with the whole table (:meth:`apply`), whichever rows use it;
    :meth:`enter` and :meth:`leave` tell it which rows start and stop using it.

    Subclasses set ``kind`` (the wire name, one of
    :data:`~fanfive.control.participants.table.INTERACTION_KINDS`) and ``event_kind`` (the kind
    in events.csv), and may set ``aim`` and ``looks_at_aim``.
    """

    kind: str
    event_kind: str
    aim: str | None = None
    """What on the participant the hand goes to (one of
    :data:`~.participant_body.AIMS`; ``None``: none of them), handed to :meth:`aimed`."""
    looks_at_aim = False
    """Whether the copy looks at :attr:`aim` (else at the participant's face). (The body turns
    toward the participant's head whatever the interaction, so the right hand stays on the
    participant's left, within reach.)"""

    @abstractmethod
    def reset(self) -> None:
        """Forget every row."""

    @abstractmethod
    def apply(self, change: Membership) -> None:
        """Drop left rows (closing nothing: a participant who left has no event pending that
        :meth:`leave` did not close), append ``change.n_joined`` fresh rows."""

    def observe(self, ctx: FrameContext, signals: PerformerSignals) -> None:
        """Called every frame, whether or not any row uses this interaction, with the
        performer's triggers of this frame."""
        return None

    @abstractmethod
    def enter(self, rows: np.ndarray) -> None:
        """Rows (indices) that start using this interaction: their state starts fresh."""

    def leave(self, rows: np.ndarray, t: float, ids: tuple[str, ...]) -> ContactEvents:
        """Rows (indices) that stop using it at ``t`` (another choice, or leaving): their open
        episodes, closed now."""
        return ContactEvents.none()

    def aimed(self, world: np.ndarray) -> None:
        """This frame's :attr:`aim` of the rows of this kind, ``world`` (N, 3) world frame
        (other rows: anything; an array valid for this frame), before :meth:`goal`. Only
        called for a plug-in with an aim."""
        return None

    @abstractmethod
    def goal(self, ctx: FrameContext, rows: Rows, out: np.ndarray) -> np.ndarray:
        """What the hand tracker of ``rows`` follows, copy frames, metres: written to those
        rows of ``out`` (N, 3), which is returned; or, serving every row, an array (N, 3) of
        the plug-in's own may be returned instead (read, not changed)."""

    @abstractmethod
    def compose(self, ctx: FrameContext, rows: Rows, tracked: np.ndarray, out: np.ndarray) -> None:
        """The hand targets of ``rows`` from the tracked points (``tracked`` (N, 3), every
        row), copy frames: written to those rows of ``out`` (N, 3)."""

    @abstractmethod
    def events(self, ctx: FrameContext, rows: Rows, reached: np.ndarray) -> ContactEvents:
        """Events of ``rows`` this frame given where the hands got to (``reached`` (N, 3),
        every row), copy frames."""
