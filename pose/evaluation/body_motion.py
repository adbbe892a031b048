"""Bodies and motions fanfive has never seen, made from a real motion-capture clip.

1. :func:`read_clip`: a BVH clip with LaFAN1's joint names (bvhtools' ``test.bvh``) as fanfive
   bones: its T-pose skeleton (frame 0), every frame's bone rotations relative to fanfive's
   rest pose and its root positions. World frame, metres.
2. :func:`make_bodies`: skeletons of other proportions (:class:`BodyShape`: height, arm and leg
   lengths, shoulder and hip width), drawn from a seed; ``held_out`` bodies come from another
   seed range than the tuning ones, so a fixed split holds.
3. :func:`perform`: the clip's real motion retargeted onto one body (same bone rotations,
   root path scaled with the legs), starting with a calibration kind (T-pose, A-pose, arms
   down, or straight into the motion), and the six points a user's markers give: on the
   skin, offset from the joint centres, slipping with soft tissue as the pose changes (a few
   millimetres to 2 cm), each marker worn at its own angle, the head marker on the forehead,
   the crown or a cap.
4. :func:`motion_kinds`: the clip cut into windows labelled by kind of motion (walking,
   crouching, turning, standing and reaching), for splits by motion rather than by time.

Nothing here is used by the solver: it only makes test data with exact truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, WAIST, PointsTrack
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.bvh import read_bvh
from fanfive.pose.body.calibration import skeleton_from_tpose
from fanfive.pose.body.skeleton import BONE, N_BONES, POINT_BONES, Skeleton, local_rotations

LAFAN_BONES: dict[str, str] = {
    "Hips": "Hips",
    "Spine": "Spine",
    "Spine1": "Chest",
    "Spine2": "UpperChest",
    "Neck": "Neck",
    "Head": "Head",
    **{
        f"{s}{a}": f"{s}{b}"
        for s in ("Left", "Right")
        for a, b in (
            ("Shoulder", "Shoulder"),
            ("Arm", "UpperArm"),
            ("ForeArm", "LowerArm"),
            ("Hand", "Hand"),
            ("UpLeg", "UpperLeg"),
            ("Leg", "LowerLeg"),
            ("Foot", "Foot"),
            ("Toe", "Toes"),
        )
    },
}
"""LaFAN1's joint names -> Unity ``HumanBodyBones``."""

CALIBRATION_KINDS: tuple[str, ...] = ("T-pose", "A-pose", "arms down", "none")
"""How a performance starts: a still pose held, or straight into the motion."""
_ARMS_DOWN_DEG = {"T-pose": 0.0, "A-pose": 45.0, "arms down": 82.0}
HOLD_S = 3.0
"""A calibration pose is held this long, then blends into the motion over :data:`BLEND_S`."""
BLEND_S = 1.0
MOTION_START_S = 1.5
"""The clip's motion is used from here (its frame 0 is a T-pose that no user would hold)."""

HEAD_MARKER_PLACES: dict[str, tuple[float, float, float]] = {
    "forehead": (0.0, 0.095, 0.10),
    "crown": (0.0, 0.185, -0.005),
    "cap": (0.0, 0.205, 0.055),
}
"""Where a head marker is worn on the test bodies, metres from the Head joint (top of the neck)
in the head's rest frame (facing +z), for a 1.70 m adult. Deliberately not the solver's own
nominal places (:mod:`fanfive.pose.body.marker_placement`): a user's head is not ours."""
_MARKER_PLACES = np.array(
    [
        (0.0, 0.0, 0.0),  # head: from HEAD_MARKER_PLACES
        (-0.045, 0.03, -0.005),  # left hand: back of the hand (T-pose palm down)
        (0.045, 0.03, -0.005),
        (0.0, 0.085, 0.115),  # waist: belt buckle, above and in front of the hip joints' middle
        (0.0, 0.045, 0.07),  # feet: instep
        (0.0, 0.045, 0.07),
    ]
)
_PLACE_SPREAD = np.array([0.008, 0.008, 0.008, 0.012, 0.008, 0.008])
"""Per point, the standard deviation of where a body wears it about the place above, metres."""
SLIP_MAX_M = 0.02
"""Soft-tissue slip never exceeds this (markers move a few millimetres to 2 cm on the skin)."""
_SLIP_DRIVERS: tuple[tuple[str, ...], ...] = (
    ("Neck", "Head"),
    ("LeftLowerArm", "LeftHand"),
    ("RightLowerArm", "RightHand"),
    ("Spine", "LeftUpperLeg", "RightUpperLeg"),
    ("LeftLowerLeg", "LeftFoot"),
    ("RightLowerLeg", "RightFoot"),
)
"""The joints whose turns make each marker slip (the skin under it stretches with them)."""


@dataclass(frozen=True)
class Clip:
    """A motion-capture clip as fanfive bones.

    Attributes:
        skeleton: the clip's own skeleton, from its frame-0 T-pose.
        t: (T,) seconds.
        root: (T, 3) Hips joint, metres, world frame.
        world: (T, J, 4) bone rotations relative to fanfive's rest pose, world frame.
    """

    skeleton: Skeleton
    t: np.ndarray
    root: np.ndarray
    world: np.ndarray

    def joints(self) -> np.ndarray:
        """(T, J, 3) joint positions, metres."""
        return self.skeleton.forward_kinematics(self.root, self.world)


def read_clip(path: str | Path, stride: int = 1) -> Clip:
    """A BVH clip with LaFAN1's joint names, every ``stride``-th frame, as fanfive bones."""
    clip = read_bvh(path)
    missing = sorted(set(LAFAN_BONES) - set(clip.names))
    if missing:
        raise InputError(f"{path}: not a LaFAN1-named skeleton (no {', '.join(missing)})")
    order = [clip.names.index(k) for k in sorted(LAFAN_BONES, key=lambda k: BONE[LAFAN_BONES[k]])]
    p, g = clip.world_pose()
    p, g = p[:, order], g[:, order]
    skeleton, heading = skeleton_from_tpose(p[0])
    world = quat.multiply(g, quat.multiply(quat.conjugate(g[0]), heading))
    frames = slice(0, None, stride)
    t = np.arange(len(p))[frames] * clip.frame_time
    return Clip(skeleton, t, p[frames, 0], world[frames])


@dataclass(frozen=True)
class BodyShape:
    """A body's proportions relative to a clip's skeleton scaled to ``height``.

    Attributes:
        name: e.g. ``held-out 7``.
        height: metres (the clip's skeleton is scaled to it, then reshaped).
        arms, legs: each limb's length as a fraction of the height-scaled one (0.9..1.1).
        shoulders, hips: shoulder and hip width as such a fraction.
        head_marker: a key of :data:`HEAD_MARKER_PLACES`.
        seed: draws the marker places and slip of this body.
    """

    name: str
    height: float
    arms: float
    legs: float
    shoulders: float
    hips: float
    head_marker: str
    seed: int


TUNE_SEEDS = range(0, 1000)
HELD_OUT_SEEDS = range(1000, 2000)
"""Bodies drawn from these seeds: tuning bodies from the first, held-out ones from the second,
so no held-out body is ever a tuning one."""


def make_bodies(count: int, held_out: bool) -> list[BodyShape]:
    """``count`` bodies: heights 1.50-1.95 m, arms and legs +-10 %, shoulders +-15 %, hips
    +-10 % of the height-scaled proportions, head markers in turn on the forehead, crown, cap."""
    seeds = HELD_OUT_SEEDS if held_out else TUNE_SEEDS
    places = tuple(HEAD_MARKER_PLACES)
    bodies = []
    for k in range(count):
        seed = seeds[k]
        rng = np.random.default_rng(seed)
        bodies.append(
            BodyShape(
                name=f"{'held-out' if held_out else 'tune'} {k}",
                height=float(rng.uniform(1.50, 1.95)),
                arms=float(rng.uniform(0.9, 1.1)),
                legs=float(rng.uniform(0.9, 1.1)),
                shoulders=float(rng.uniform(0.85, 1.15)),
                hips=float(rng.uniform(0.9, 1.1)),
                head_marker=places[k % len(places)],
                seed=seed,
            )
        )
    return bodies


def reshaped(skeleton: Skeleton, body: BodyShape) -> Skeleton:
    """``skeleton`` scaled to ``body.height`` (its Head joint at the same fraction of it), then
    its limbs and widths stretched, its hips raised or lowered with the legs."""
    scale = body.height / skeleton.height
    o = np.array(skeleton.offsets) * scale
    leg_before = o[BONE["LeftLowerLeg"]][1] + o[BONE["LeftFoot"]][1]
    for side in ("Left", "Right"):
        for b in ("LowerArm", "Hand"):
            o[BONE[side + b]] *= body.arms
        for b in ("LowerLeg", "Foot"):
            o[BONE[side + b]] *= body.legs
        for b in ("Shoulder", "UpperArm"):
            o[BONE[side + b], 0] *= body.shoulders
        o[BONE[side + "UpperLeg"], 0] *= body.hips
    leg_after = o[BONE["LeftLowerLeg"]][1] + o[BONE["LeftFoot"]][1]
    o[0, 1] += leg_after - leg_before  # both negative: the hips move with the legs' length
    return Skeleton(o)


def _calibration_pose(kind: str, n: int) -> np.ndarray:
    """(n, J, 4) world rotations of a still calibration pose facing +z (identity: T-pose),
    with a small natural sway of the arms (about a degree)."""
    world = np.broadcast_to(quat.IDENTITY, (n, N_BONES, 4)).copy()
    down = np.radians(_ARMS_DOWN_DEG[kind])
    s = np.arange(n) / 30.0
    sway = np.radians(1.0) * np.sin(2 * np.pi * 0.3 * s)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        turn = quat.from_rotvec(np.stack([sway, sway * 0.5, sign * (down + sway)], axis=1))
        for b in ("UpperArm", "LowerArm", "Hand"):
            world[:, BONE[side + b]] = turn
    return world


def _with_start(clip: Clip, skeleton: Skeleton, kind: str) -> tuple[np.ndarray, ...]:
    """Times, root positions and world rotations of the performance: the calibration pose
    ``kind`` held and blended into the clip's motion from :data:`MOTION_START_S`; and a mask of
    the clip's sample index of each (-1 before the motion)."""
    dt = float(np.median(np.diff(clip.t)))
    first = int(np.searchsorted(clip.t, clip.t[0] + MOTION_START_S))
    root, world = clip.root[first:], clip.world[first:]
    if kind == "none":
        n = len(root)
        return np.arange(n) * dt, root, world, first + np.arange(n)
    if kind not in _ARMS_DOWN_DEG:
        raise InputError(f"calibration kind '{kind}': choose one of {', '.join(CALIBRATION_KINDS)}")
    hold, blend = round(HOLD_S / dt), round(BLEND_S / dt)
    facing = quat.rotate(world[0, 0], np.array([0.0, 0.0, 1.0]))
    facing[1] = 0.0
    heading = quat.between(np.array([0.0, 0.0, 1.0]), facing)
    still = quat.multiply(heading, _calibration_pose(kind, hold))
    still_root = np.broadcast_to(
        np.array([root[0, 0], skeleton.offsets[0, 1], root[0, 2]]), (hold, 3)
    )
    f = (0.5 - 0.5 * np.cos(np.pi * np.arange(1, blend + 1) / (blend + 1)))[:, None]
    a, b = still[-1], world[0]
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
    blended = quat.normalize(quat.slerp(a[None], b[None], np.broadcast_to(f, (blend, len(a)))))
    blend_root = still_root[-1] + f * (root[0] - still_root[-1])
    n = hold + blend + len(root)
    frame = np.full(n, -1)
    frame[hold + blend :] = first + np.arange(len(root))
    return (
        np.arange(n) * dt,
        np.concatenate((still_root, blend_root, root)),
        np.concatenate((still, blended, world)),
        frame,
    )


@dataclass(frozen=True)
class Performance:
    """One body performing one clip, and what the markers give.

    Attributes:
        skeleton: the body's true skeleton.
        joints: (T, J, 3) true joint positions, metres, world frame.
        world: (T, J, 4) true bone rotations (rest-relative).
        points: the six markers' points (positions on the skin, marker rotations).
        clip_frame: (T,) the clip's sample each one performs, -1 in the calibration pose and
            the blend out of it (those are not scored).
    """

    skeleton: Skeleton
    joints: np.ndarray
    world: np.ndarray
    points: PointsTrack
    clip_frame: np.ndarray


def perform(clip: Clip, body: BodyShape, kind: str, rotations: bool = True) -> Performance:
    """``clip``'s motion on ``body``, starting with calibration ``kind``; see the module
    docstring. Without ``rotations`` the markers give positions only (NaN rotations)."""
    skeleton = reshaped(clip.skeleton, body)
    base = clip.skeleton
    leg = skeleton.length("LeftLowerLeg") + skeleton.length("LeftFoot")
    leg_base = base.length("LeftLowerLeg") + base.length("LeftFoot")
    moved = Clip(
        base,
        clip.t,
        np.column_stack(
            (
                clip.root[:, 0] * leg / leg_base,
                skeleton.offsets[0, 1] + (clip.root[:, 1] - base.offsets[0, 1]) * leg / leg_base,
                clip.root[:, 2] * leg / leg_base,
            )
        ),
        clip.world,
    )
    t, root, world, clip_frame = _with_start(moved, skeleton, kind)
    joints = skeleton.forward_kinematics(root, world)
    rng = np.random.default_rng(body.seed)
    size = body.height / 1.70
    places = _MARKER_PLACES.copy()
    places[0] = HEAD_MARKER_PLACES[body.head_marker]
    places = places * size + rng.normal(size=(N_POINTS, 3)) * _PLACE_SPREAD[:, None]
    local = local_rotations(world)
    bone_q = world[:, POINT_BONES]
    slip = np.zeros((len(t), N_POINTS, 3))
    slip_turn = np.zeros((len(t), N_POINTS, 3))
    for i, drivers in enumerate(_SLIP_DRIVERS):
        for name in drivers:
            bend = quat.to_rotvec(local[:, BONE[name]])
            slip[:, i] += bend @ rng.normal(scale=0.009, size=(3, 3))
            slip_turn[:, i] += bend @ rng.normal(scale=np.radians(3.0), size=(3, 3))
    length = np.linalg.norm(slip, axis=-1, keepdims=True)
    slip *= np.minimum(1.0, SLIP_MAX_M / np.maximum(length, 1e-12))
    slip += rng.normal(scale=0.001, size=slip.shape)
    # Each marker's anchor: its bone's joint; the waist's the hip joints' middle (anatomy, not
    # a skeleton's convention of where its root sits).
    anchors = joints[:, POINT_BONES].copy()
    anchors[:, WAIST] = 0.5 * (joints[:, BONE["LeftUpperLeg"]] + joints[:, BONE["RightUpperLeg"]])
    positions = anchors + quat.rotate(bone_q, places + slip)
    worn = quat.from_rotvec(rng.normal(scale=np.radians(12.0), size=(N_POINTS, 3)))
    marker_q = quat.multiply(
        quat.multiply(bone_q, quat.from_rotvec(slip_turn)), quat.conjugate(worn)
    )
    if not rotations:
        marker_q = np.full_like(marker_q, np.nan)
    points = PointsTrack(t, positions, marker_q, np.ones((len(t), N_POINTS)))
    return Performance(skeleton, joints, world, points, clip_frame)


MOTION_WINDOW_S = 4.0
MOTION_KINDS: tuple[str, ...] = ("walking", "crouching", "turning", "standing and reaching")
HELD_OUT_KINDS: tuple[str, ...] = ("crouching", "turning")
"""Kinds of motion no fit of fanfive's ever saw (the limb swivel model is fitted on the other
kinds' windows of the clip's first half): scored on their own."""


def motion_kinds(clip: Clip) -> np.ndarray:
    """(T,) each sample's kind of motion, an index into :data:`MOTION_KINDS`, by windows of
    :data:`MOTION_WINDOW_S`: crouching when the hips drop below 85 % of their standing height,
    else turning when the hips turn more than 120 degrees, else walking when they travel
    faster than 0.6 m/s, else standing and reaching."""
    dt = float(np.median(np.diff(clip.t)))
    w = max(1, round(MOTION_WINDOW_S / dt))
    facing = quat.rotate(clip.world[:, 0], np.array([0.0, 0.0, 1.0]))
    yaw = np.unwrap(np.arctan2(facing[:, 0], facing[:, 2]))
    standing = clip.skeleton.offsets[0, 1]
    kinds = np.empty(len(clip.t), int)
    for s in range(0, len(clip.t), w):
        seg = slice(s, s + w)
        speed = np.linalg.norm(np.diff(clip.root[seg][:, [0, 2]], axis=0), axis=1).sum() / (
            max(len(clip.t[seg]) - 1, 1) * dt
        )
        if clip.root[seg, 1].min() < 0.85 * standing:
            kinds[seg] = 1
        elif np.ptp(yaw[seg]) > np.radians(120.0):
            kinds[seg] = 2
        elif speed > 0.6:
            kinds[seg] = 0
        else:
            kinds[seg] = 3
    return kinds


def swivel_fit_frames(kinds: np.ndarray) -> np.ndarray:
    """(T,) the frames of a clip (all of them, ``kinds`` from :func:`motion_kinds`) that the
    limb swivel model (:mod:`fanfive.pose.body.limb_swivel`) is fitted on: the first half,
    after the T-pose frame, except every window of a kind in :data:`HELD_OUT_KINDS`."""
    n = len(kinds)
    frames = np.zeros(n, bool)
    frames[1 : n // 2] = True
    return frames & ~np.isin(kinds, [MOTION_KINDS.index(k) for k in HELD_OUT_KINDS])
