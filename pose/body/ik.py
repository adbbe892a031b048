"""Six points -> a full humanoid pose, every frame, analytically (no iterative optimiser).

Order of the solve (all vectorised over a leading batch axis of frames or performers):

1. Hips: position from the waist point; orientation from the waist rotation when known, else a
   heading (yaw only, pelvis upright) from the evidence at hand: the head's rotation, the feet's
   rotations, the line between the feet and the line between the hands.
2. Spine: the Spine joint is fixed by the hips. The chain up to the Neck joint is treated as one
   virtual bone and the Neck->Head offset as a second, so a two-bone solve (bending backward, as
   a spine curls) places the Neck joint; the bend is shared out over Spine, Chest and UpperChest,
   the Neck joint is placed again for the length of the curled chain, a rigid turn at the Spine
   joint puts it there exactly, and the Neck aims at the head point. (A second round of the
   sharing moves the Chest joint by at most 0.8 mm on LaFAN1's test.bvh, so there is one.)
3. Arms and legs: analytic two-bone IK (:func:`solve_two_bone`). The clavicle turns a fraction of
   the way toward the hand, more when the hand is otherwise out of reach. The swivel (where the
   elbow or knee points) comes from a natural posture model in the torso's frame; when the
   hand's or foot's rotation is known, from a linear model of the end's place and rotation
   instead (:mod:`fanfive.pose.body.limb_swivel`). Both depend smoothly on the targets, so elbows
   and knees do not flip between frames.
4. A point not seen (NaN) gets a natural stand-in: a missing hand hangs relaxed, a missing foot
   stands under its hip, a missing head sits upright over the hips, a missing waist is placed
   from the head or the feet. No NaN reaches the output.

A point's rotation is the world rotation of its bone relative to the rest pose (see
:mod:`fanfive.pose.body.skeleton`). Targets farther than a limb can reach are reached as closely as
the bones allow: the limb points straight at them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import (
    HEAD,
    LEFT_FOOT,
    LEFT_HAND,
    N_POINTS,
    RIGHT_FOOT,
    RIGHT_HAND,
    WAIST,
    PointsTrack,
    SixPoints,
)

from . import limb_swivel
from . import quaternion as quat
from .joint_hints import HIP_HINTS, MID_HINTS, SHOULDER_HINTS, HintsTrack
from .rig import CLAVICLE_HINT_SHARE, FORWARD, HIP_HINTS_WEIGHT, Rig
from .skeleton import (
    BONE,
    N_BONES,
    POINT_BONES,
    PoseTrack,
    Skeleton,
    SkeletonPose,
    local_rotations,
)

if TYPE_CHECKING:
    from .ik_frame import FrameSolver

UP = np.array([0.0, 1.0, 0.0])
FACING_CAMERA = np.array([0.0, 0.0, -1.0])
"""Heading assumed when nothing tells it: facing the default camera (world -z)."""

_EPS = 1e-9


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(axis=-1, keepdims=True)


def _triangle_sine(l1: np.ndarray | float, l2: np.ndarray | float, d: np.ndarray) -> np.ndarray:
    """Sine of the angle at the root of the triangle with sides ``l1`` (root-mid), ``l2``
    (mid-end) and ``d`` (root-end, within ``|l1 - l2|..l1 + l2``), from its area."""
    product = (l1 + l2 - d) * (d + l1 - l2) * (d - l1 + l2) * (l1 + l2 + d)
    return np.minimum(np.sqrt(np.maximum(product, 0.0)) / (2.0 * l1 * d), 1.0)


def _two_bone(
    root: np.ndarray,
    target: np.ndarray,
    pole: np.ndarray,
    l1: np.ndarray | float,
    l2: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mid joint, end joint and the unit swivel direction (perpendicular to root->end)."""
    l1 = np.asarray(l1, dtype=float)[..., None] if np.ndim(l1) else float(l1)
    l2 = np.asarray(l2, dtype=float)[..., None] if np.ndim(l2) else float(l2)
    reach = target - root
    d = quat.norm(reach)
    axis = reach / np.maximum(d, _EPS)
    if (d <= _EPS).any():
        axis = np.where(d > _EPS, axis, quat.unit(pole))
    side = quat.perpendicular(pole, axis)
    free = _dot(side, side) <= 1e-12
    if free.any():
        # A pole along the reach leaves the swivel free: any perpendicular direction will do.
        helper = np.eye(3)[np.argmin(np.abs(axis), axis=-1)]
        side = np.where(free, quat.cross(axis, helper), side)
    side = quat.unit(side)
    dc = np.clip(d, np.abs(l1 - l2) + 1e-9, l1 + l2)
    cos_a = np.clip((l1 * l1 + dc * dc - l2 * l2) / (2.0 * l1 * dc), -1.0, 1.0)
    # The sine from the triangle's area (Heron), not sqrt(1 - cos^2): a limb at (or near) full
    # stretch gets its small sine accurately instead of the square root of a rounding error.
    sin_a = _triangle_sine(l1, l2, dc)
    mid = root + l1 * (cos_a * axis + sin_a * side)
    return mid, root + dc * axis, side


def solve_two_bone(
    root: np.ndarray,
    target: np.ndarray,
    pole: np.ndarray,
    l1: np.ndarray | float,
    l2: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic two-bone IK for many limbs at once (e.g. one arm per participant).

    Args:
        root: (N, 3) fixed joint (shoulder, hip), metres.
        target: (N, 3) where the end joint (wrist, ankle) should go.
        pole: (N, 3) direction the middle joint (elbow, knee) should point to; only its part
            perpendicular to root->target matters. Parallel to it, a fixed perpendicular is used.
        l1, l2: bone lengths (scalars or (N,)), metres.

    Returns:
        mid (N, 3) and end (N, 3). ``end`` equals ``target`` when it is within reach, otherwise
        the nearest reachable point on the line root->target (straight limb, or fully folded
        for a target closer than ``|l1 - l2|``). Leading axes other than N broadcast too.
    """
    mid, end, _ = _two_bone(
        np.asarray(root, float), np.asarray(target, float), np.asarray(pole, float), l1, l2
    )
    return mid, end


def _yaw(forward: np.ndarray) -> np.ndarray:
    """Rotations about world y turning +z to the horizontal part of ``forward``."""
    f = forward * np.array([1.0, 0.0, 1.0])
    f = np.where(_dot(f, f) > 1e-12, f, FACING_CAMERA)
    return quat.between(np.broadcast_to(FORWARD, f.shape), f)


def _shoulders_turned(
    upper_chest: np.ndarray, to_neck: np.ndarray, line: np.ndarray, hinted: np.ndarray
) -> np.ndarray:
    """The UpperChest rotations (N, 4) twisted about their bone (the line to the Neck joint,
    ``to_neck`` (3,) in its rest frame, which the twist leaves in place) so that the shoulder
    line (``line`` (3,): left shoulder joint from the right, rest frame) points, across the
    bone, along the hinted one (``hinted`` (N, 2, 3): left and right shoulders, world); rows
    whose hints are not both seen, or would turn it by 90 degrees or more, as they were."""
    n = len(upper_chest)
    axis = quat.unit(quat.rotate(upper_chest, np.broadcast_to(to_neck, (n, 3))))
    have = quat.rotate(upper_chest, np.broadcast_to(line, (n, 3)))
    want = np.nan_to_num(hinted[:, 0] - hinted[:, 1])
    have = have - _dot(have, axis) * axis
    want = want - _dot(want, axis) * axis
    turn = np.isfinite(hinted).all(axis=(1, 2)) & (_dot(have, want)[:, 0] > _EPS)
    twist = quat.between(have, _where(turn, want, have))
    return _where(turn, quat.multiply(twist, upper_chest), upper_chest)


def _where(mask: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where(mask[..., None], a, b)


def _unless(mask: np.ndarray, given: np.ndarray, stand_in: Callable[[], np.ndarray]) -> np.ndarray:
    """``given`` where ``mask``, else ``stand_in()``, which is only computed if some row needs
    it (one live frame with every point seen skips all the stand-ins)."""
    if mask.all():
        return given
    return _where(mask, given, stand_in())


def _heading(seen: np.ndarray, known: np.ndarray, pz: np.ndarray, qn: np.ndarray) -> np.ndarray:
    """Unnormalised facing evidence (N, 3) for hips whose rotation is unknown: the head's and
    feet's forward axes when their rotations are known, and from positions the perpendiculars
    of the foot-to-foot and hand-to-hand lines and how far the hands and the head are ahead of
    the waist (hands work in front of the body). The position weights were compared on LaFAN1's
    test.bvh: this mix errs by a median 10 degrees there, the feet's line alone by 41."""
    ahead = quat.rotate(qn, FORWARD)
    feet = (seen[:, LEFT_FOOT] & seen[:, RIGHT_FOOT])[:, None]
    hands = (seen[:, LEFT_HAND] & seen[:, RIGHT_HAND])[:, None]
    waist = seen[:, WAIST, None]
    hands_ahead = 0.5 * (pz[:, LEFT_HAND] + pz[:, RIGHT_HAND]) - pz[:, WAIST]
    head_ahead = pz[:, HEAD] - pz[:, WAIST]
    return (
        np.where(known[:, HEAD, None], ahead[:, HEAD], 0.0)
        + 0.5 * np.where(known[:, LEFT_FOOT, None], ahead[:, LEFT_FOOT], 0.0)
        + 0.5 * np.where(known[:, RIGHT_FOOT, None], ahead[:, RIGHT_FOOT], 0.0)
        + 0.5 * np.where(feet, quat.cross(UP, pz[:, LEFT_FOOT] - pz[:, RIGHT_FOOT]), 0.0)
        + 0.5 * np.where(hands, quat.cross(UP, pz[:, LEFT_HAND] - pz[:, RIGHT_HAND]), 0.0)
        + np.where(hands & waist, hands_ahead, 0.0)
        + np.where(seen[:, HEAD, None] & waist, head_ahead, 0.0)
    )


def _stand_in_hips(r: Rig, seen: np.ndarray, pz: np.ndarray, hips_q: np.ndarray) -> np.ndarray:
    """Hips (N, 3) for a missing waist: below the head, else above the feet, else above the one
    foot seen, else the rest."""
    from_head = pz[:, HEAD] - quat.rotate(hips_q, r.hips_to_head)
    turn = _yaw(quat.rotate(hips_q, FORWARD))
    from_feet = 0.5 * (pz[:, LEFT_FOOT] + pz[:, RIGHT_FOOT]) - quat.rotate(turn, r.hips_to_mid_feet)
    from_left = pz[:, LEFT_FOOT] - quat.rotate(turn, r.hips_to_feet[0])
    from_right = pz[:, RIGHT_FOOT] - quat.rotate(turn, r.hips_to_feet[1])
    feet = seen[:, LEFT_FOOT] & seen[:, RIGHT_FOOT]
    rest = np.broadcast_to(r.rest[0], from_head.shape)
    one_foot = _where(seen[:, LEFT_FOOT], from_left, _where(seen[:, RIGHT_FOOT], from_right, rest))
    return _where(seen[:, HEAD], from_head, _where(feet, from_feet, one_foot))


def swivel_rest(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """The limb swivel model's rest features (4, N_FEATURES) and rest swivel directions (4, 3)
    of the left arm, right arm, left leg and right leg (each as a right limb,
    :mod:`fanfive.pose.body.limb_swivel`), as the IK uses them for ``skeleton``: what
    :func:`fanfive.pose.body.limb_swivel.fit_weights` needs besides the motion."""
    r = Rig(skeleton)
    return r.rest_swivel_features, r.rest_swivel


def solve_batch(
    skeleton: Skeleton,
    positions: np.ndarray,
    rotations: np.ndarray,
    rig: Rig | None = None,
    marker_offsets: np.ndarray | None = None,
    hints: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full pose for a batch of six-point samples.

    Args:
        positions: (N, 6, 3) metres, world frame, NaN where not seen.
        rotations: (N, 6, 4) quaternions (x, y, z, w), NaN where unknown.
        marker_offsets: (6, 3) each joint relative to its marker in the bone's rest frame
            (:mod:`fanfive.pose.body.marker_placement`); a point whose rotation is known moves
            by its offset turned with it, one whose rotation is unknown by its offset turned
            with its bone as a first solve places it (then the pose is solved again).
        hints: (N, 8, 3) joint hints (:data:`~.joint_hints.HINT_BONES` order,
            :meth:`~.joint_hints.HintsTrack.usable_positions`), NaN where not seen: a hinted
            elbow or knee is where the swivel points instead of the models' way; both
            shoulders hinted twist the UpperChest so that its shoulder line points along
            theirs, and turn each clavicle part of the way toward its shoulder's hint
            (:data:`~.rig.CLAVICLE_HINT_SHARE`); both hips hinted turn the hips toward their
            facing when the waist's rotation is unknown.

    Returns:
        root positions (N, 3), world rotations (N, J, 4), joint positions (N, J, 3).
    """
    r = rig if rig is not None else Rig(skeleton)
    seen, known, qn, pz = _points(positions, rotations)
    if marker_offsets is not None and np.any(marker_offsets):
        pz = _marker_joints(r, seen, known, qn, pz, np.asarray(marker_offsets, float), hints)
    return _solve_joints(r, seen, known, qn, pz, hints)


def marker_joints(
    skeleton: Skeleton,
    positions: np.ndarray,
    rotations: np.ndarray,
    marker_offsets: np.ndarray,
    rig: Rig | None = None,
    hints: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 6, 3) the joints the markers at ``positions`` (N, 6, 3) with bone rotations
    ``rotations`` (N, 6, 4) are worn on, as :func:`solve_batch` places them (with the same
    ``hints``); NaN where a point is not seen."""
    r = rig if rig is not None else Rig(skeleton)
    seen, known, qn, pz = _points(positions, rotations)
    joints = _marker_joints(r, seen, known, qn, pz, np.asarray(marker_offsets, float), hints)
    return np.where(seen[..., None], joints, np.nan)


def _points(
    positions: np.ndarray, rotations: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which points are seen (N, 6), which rotations known (N, 6), the rotations made unit
    (identity where unknown) and the positions (zero where not seen)."""
    p = np.asarray(positions, dtype=float)
    q = np.asarray(rotations, dtype=float)
    seen = np.all(np.isfinite(p), axis=-1)
    qz = np.where(np.isfinite(q), q, 0.0)
    length = quat.norm(qz)
    known = np.all(np.isfinite(q), axis=-1) & (length[..., 0] > 1e-6)  # a zero quaternion: unknown
    qn = np.where(known[..., None], qz / np.maximum(length, 1e-6), quat.IDENTITY)
    pz = np.where(seen[..., None], p, 0.0)
    return seen, known, qn, pz


def _marker_joints(
    r: Rig,
    seen: np.ndarray,
    known: np.ndarray,
    qn: np.ndarray,
    pz: np.ndarray,
    off: np.ndarray,
    hints: np.ndarray | None,
) -> np.ndarray:
    """Each point moved from its marker to its joint: by its offset ``off`` (6, 3) turned with
    its bone; a bone whose rotation is unknown turned as a first solve places it."""
    pz = np.where((seen & known)[..., None], pz + quat.rotate(qn, off), pz)
    guessed = seen & ~known & np.any(off != 0.0, axis=-1)
    if not guessed.any():
        return pz
    world = _solve_joints(r, seen, known, qn, pz, hints)[1]
    return np.where(guessed[..., None], pz + quat.rotate(world[:, POINT_BONES], off), pz)


def _solve_joints(
    r: Rig,
    seen: np.ndarray,
    known: np.ndarray,
    qn: np.ndarray,
    pz: np.ndarray,
    hints: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`solve_batch` for points that are their joints: ``seen`` (N, 6), ``known`` (N, 6)
    rotations ``qn`` (N, 6, 4) made unit (identity where unknown), positions ``pz`` (N, 6, 3)
    (zero where not seen)."""
    o = r.offsets
    skeleton = r.skeleton
    n = pz.shape[0]
    world = np.empty((n, N_BONES, 4))

    # 1. Hips.
    def facing() -> np.ndarray:
        heading = _heading(seen, known, pz, qn)
        if hints is None:
            return _yaw(heading)
        line = quat.cross(UP, hints[:, HIP_HINTS[0]] - hints[:, HIP_HINTS[1]])
        hinted = np.isfinite(line).all(axis=-1, keepdims=True)
        level = np.array([1.0, 0.0, 1.0])
        both = quat.unit(heading * level) + HIP_HINTS_WEIGHT * quat.unit(
            np.where(hinted, line, 0.0) * level
        )
        return _yaw(np.where(hinted, both, heading))

    hips_q = _unless(known[:, WAIST], qn[:, WAIST], facing)
    world[:, 0] = hips_q
    hips = _unless(seen[:, WAIST], pz[:, WAIST], lambda: _stand_in_hips(r, seen, pz, hips_q))

    # 2. Spine.
    spine = hips + quat.rotate(hips_q, o[BONE["Spine"]])
    head = _unless(seen[:, HEAD], pz[:, HEAD], lambda: hips + quat.rotate(hips_q, r.hips_to_head))
    hips_inv = quat.conjugate(hips_q)
    target_local = quat.rotate(hips_inv, head - spine)
    back = np.broadcast_to(-FORWARD, (n, 3))
    zero = np.zeros((n, 3))
    shares = r.spine_shares
    chain = [BONE["Chest"], BONE["UpperChest"], BONE["Neck"]]
    # Place the Neck joint as if the chain below it were rigid, share that bend out, measure how
    # much the now curled chain shortened, and place the Neck joint again for that length.
    neck_want, _, _ = _two_bone(zero, target_local, back, r.spine_length, r.neck_length)
    bend = quat.between(np.broadcast_to(r.spine_to_neck, (n, 3)), neck_want)
    cumulative = quat.power(bend[:, None, :], shares[None, :])
    neck_have = quat.rotate(cumulative, o[chain]).sum(axis=1)
    curled = quat.norm(neck_have)[:, 0]
    neck_want, _, _ = _two_bone(zero, target_local, back, curled, r.neck_length)
    fix = quat.between(neck_have, neck_want)
    spine_locals = np.concatenate(
        (cumulative[:, :1], quat.multiply(quat.conjugate(cumulative[:, :-1]), cumulative[:, 1:])),
        axis=1,
    )
    spine_locals[:, 0] = quat.multiply(fix, spine_locals[:, 0])
    g = hips_q
    for k, bone in enumerate((BONE["Spine"], BONE["Chest"], BONE["UpperChest"])):
        g = quat.multiply(g, spine_locals[:, k])
        world[:, bone] = g
    upper_chest = world[:, BONE["UpperChest"]]
    if hints is not None:
        upper_chest = _shoulders_turned(
            upper_chest, o[BONE["Neck"]], r.shoulder_line, hints[:, SHOULDER_HINTS]
        )
        world[:, BONE["UpperChest"]] = upper_chest
    neck = spine + quat.rotate(hips_q, quat.rotate(fix, neck_have))
    neck_q = quat.multiply(
        quat.between(quat.rotate(upper_chest, o[BONE["Head"]]), head - neck), upper_chest
    )
    world[:, BONE["Neck"]] = neck_q
    world[:, BONE["Head"]] = _unless(known[:, HEAD], qn[:, HEAD], lambda: neck_q)
    chest_pos = neck - quat.rotate(upper_chest, o[BONE["Neck"]])

    # 3. Limbs, all four in one batch: left arm, right arm, left leg, right leg.
    clavicle_base = chest_pos[:, None] + quat.rotate(upper_chest[:, None], o[r.arm[:, 0]][None])
    hand_idx = np.array([LEFT_HAND, RIGHT_HAND])
    hand_seen = seen[:, hand_idx]
    hands = _unless(
        hand_seen,
        pz[:, hand_idx],
        lambda: (
            clavicle_base
            + quat.rotate(upper_chest[:, None], o[r.arm[:, 1]][None] + r.relaxed_hand[None])
        ),
    )
    uc_inv = quat.conjugate(upper_chest)[:, None]
    rest_arm = o[r.arm[:, 1]][None]
    to_hand = quat.rotate(uc_inv, hands - clavicle_base)
    # Turn from the rest hand direction (seen from the clavicle's base) toward the hand; a hand
    # out of reach turns it further, up to the whole way (arm in line with the clavicle, give
    # or take its rest angle ``r.clavicle_bend``).
    full = quat.to_rotvec(quat.between(np.broadcast_to(r.rest_reach, to_hand.shape), to_hand))
    theta = quat.norm(full)[..., 0]
    reach = r.l1[:2] + r.l2[:2]
    dist = quat.norm(to_hand)[..., 0]
    clav = r.clavicle_length
    need_cos = (dist * dist + clav * clav - reach * reach) / np.maximum(2.0 * clav * dist, _EPS)
    needed = theta + r.clavicle_bend - np.arccos(np.clip(need_cos, -1.0, 1.0))
    angle = np.minimum(np.maximum(r.clavicle_share * theta, needed), theta)
    clavicle_local = quat.from_rotvec(full * (angle / np.maximum(theta, _EPS))[..., None])
    clavicle_q = quat.multiply(upper_chest[:, None], clavicle_local)
    if hints is not None:
        # Hinted shoulders: each clavicle turned part of the way toward its hint.
        want = hints[:, SHOULDER_HINTS] - clavicle_base
        have = quat.rotate(clavicle_q, np.broadcast_to(rest_arm, clavicle_base.shape))
        hinted = np.isfinite(want).all(axis=-1)
        turn = quat.between(have, np.where(hinted[..., None], want, have))
        toward = quat.multiply(quat.power(turn, CLAVICLE_HINT_SHARE), clavicle_q)
        clavicle_q = np.where(hinted[..., None], toward, clavicle_q)
    world[:, r.arm[:, 0]] = clavicle_q
    shoulders = clavicle_base + quat.rotate(clavicle_q, rest_arm)

    foot_idx = np.array([LEFT_FOOT, RIGHT_FOOT])
    hip_joints = hips[:, None] + quat.rotate(hips_q[:, None], o[r.leg[:, 0]][None])

    def heading() -> np.ndarray:
        """(N, 2, 4) the hips' yaw for both feet: a missing foot stands flat, facing ahead."""
        return np.broadcast_to(_yaw(quat.rotate(hips_q, FORWARD))[:, None], (n, 2, 4))

    feet = _unless(
        seen[:, foot_idx],
        pz[:, foot_idx],
        lambda: hip_joints + quat.rotate(heading(), r.rest[r.leg[:, 2]] - r.rest[r.leg[:, 0]]),
    )

    roots = np.concatenate((shoulders, hip_joints), axis=1)
    targets = np.concatenate((hands, feet), axis=1)
    end_idx = np.concatenate((hand_idx, foot_idx))
    end_known = known[:, end_idx] & seen[:, end_idx]
    end_known[:, :2] &= r.arm_rotations
    frames = np.concatenate(
        (
            np.broadcast_to(upper_chest[:, None], (n, 2, 4)),
            np.broadcast_to(hips_q[:, None], (n, 2, 4)),
        ),
        axis=1,
    )
    # Each end from its root in its limb's frame, the limb mirrored to a right one: what both
    # models below read. Without the end's rotation the elbow or knee points where the
    # posture moved with the end's place says (rig.position_weights).
    local = quat.rotate(quat.conjugate(frames), targets - roots) * r.mirror
    place = local / r.reach[:, None]
    posture = r.position_offset + np.einsum("nlf,lfd->nld", place, r.position_weights)
    posture = quat.rotate(frames, posture * r.mirror)
    axis = quat.unit(targets - roots)
    pole = quat.unit(quat.perpendicular(posture, axis))
    if end_known.any():
        # The swivel model of a known hand or foot, each limb mirrored to a right one in its
        # frame (fanfive.pose.body.limb_swivel).
        end_rot = quat.multiply(quat.conjugate(frames), qn[:, end_idx])
        f = limb_swivel.features(
            local,
            r.reach,
            quat.rotate(end_rot, r.end_axis) * r.mirror,
            quat.rotate(end_rot, FORWARD) * r.mirror,
        )
        f = f - r.rest_swivel_features
        swivel = r.rest_swivel + np.einsum("nlf,lfd->nld", f, r.swivel_weights)
        pole = np.where(end_known[..., None], quat.rotate(frames, swivel * r.mirror), pole)
    if hints is not None:
        mid_hints = hints[:, MID_HINTS]
        hinted = np.all(np.isfinite(mid_hints), axis=-1, keepdims=True)
        pole = np.where(hinted, np.where(hinted, mid_hints, 0.0) - roots, pole)
    mids, ends, side = _two_bone(roots, targets, pole, r.l1[None], r.l2[None])
    bones = quat.aligning(
        r.rest_limb_dirs,
        r.rest_limb_sides,
        np.concatenate((mids - roots, ends - mids), axis=1),
        np.concatenate((side, side), axis=1),
    )
    upper_q, lower_q = bones[:, :4], bones[:, 4:]
    world[:, r.limb_upper] = upper_q
    world[:, r.limb_lower] = lower_q
    end_q = _unless(
        end_known,
        qn[:, end_idx],
        lambda: np.concatenate((lower_q[:, :2], heading()), axis=1),
    )
    world[:, r.limb_end] = end_q
    world[:, r.leg[:, 3]] = end_q[:, 2:]

    joints = skeleton.forward_kinematics(hips, world)
    return hips, world, joints


def load_frame_kernel() -> type[FrameSolver]:
    """:class:`~fanfive.pose.body.ik_frame.FrameSolver`, importing its module: numba compiles the
    single-frame kernel (about 5 s, once after installing) or loads it from its cache (about
    0.3 s). A live loop calls this before capture starts, so no live frame waits for it."""
    from .ik_frame import FrameSolver

    return FrameSolver


class PoseSolver:
    """Solves six points into :class:`SkeletonPose` s for one skeleton (stateless per frame:
    the object only caches the skeleton's rest-pose quantities).

    ``mounting`` (6, 4), when given, turns each point's measured rotation (a marker's axes) into
    its bone's: ``bone = rotation * mounting[i]``; a NaN row ignores that point's rotation. See
    :func:`fanfive.pose.body.calibration.measure_mounting`. Without it the rotations are taken
    as the bones' own (relative to the rest pose). ``marker_offsets`` (6, 3), when given, is
    where each joint sits relative to its marker (:mod:`fanfive.pose.body.marker_placement`);
    without it the points are the joints.

    Joint hints (:mod:`fanfive.pose.body.joint_hints`), when given to a solve, point the elbows
    and knees at the hinted ones where those are seen with enough confidence, turn the chest
    (and, without the waist's rotation, the pelvis) to face as the hinted shoulders (and hips)
    do, and pull the clavicles toward the hinted shoulders (:func:`solve_batch`).

    ``arm_weights``: the arms' swivel model (default
    :data:`~fanfive.pose.body.limb_swivel.ARM_WEIGHTS`, fitted to the bones' own rotations; a
    body calibration's solver passes
    :data:`~fanfive.pose.body.limb_swivel.MARKER_ARM_WEIGHTS`, fitted to what it measures);
    without ``arm_rotations`` the elbows are placed as if the hands' rotations were unknown
    (the hands still turn as measured).
    """

    def __init__(
        self,
        skeleton: Skeleton,
        mounting: np.ndarray | None = None,
        marker_offsets: np.ndarray | None = None,
        arm_weights: np.ndarray | None = None,
        arm_rotations: bool = True,
    ) -> None:
        self.skeleton = skeleton
        self._rig = Rig(skeleton, arm_weights, arm_rotations)
        self._frame: FrameSolver | None = None
        if mounting is not None:
            mounting = np.asarray(mounting, dtype=float)
            if mounting.shape != (N_POINTS, 4):
                raise InputError(f"PoseSolver mounting must have shape ({N_POINTS}, 4)")
        if marker_offsets is not None:
            marker_offsets = np.asarray(marker_offsets, dtype=float)
            if marker_offsets.shape != (N_POINTS, 3) or not np.all(np.isfinite(marker_offsets)):
                raise InputError(f"PoseSolver marker_offsets must be finite ({N_POINTS}, 3)")
        self.mounting = mounting
        self.marker_offsets = marker_offsets

    def _bone_rotations(self, rotations: np.ndarray) -> np.ndarray:
        if self.mounting is None:
            return rotations
        return quat.multiply(rotations, self.mounting)

    def solve(self, points: SixPoints, hints: np.ndarray | None = None) -> SkeletonPose:
        """The pose for one sample: :func:`solve_batch`'s for a batch of one, computed by the
        numba-compiled kernel of :mod:`fanfive.pose.body.ik_frame`, many times faster for a single
        sample. The first call imports that module (numba, and the kernel: compiled, or loaded
        from numba's cache), so solvers used only for tracks never load numba. ``hints``:
        (8, 4) joint hints, x, y, z and confidence per row (:data:`~.joint_hints.HINT_BONES`)."""
        frame = self._frame
        if frame is None:
            frame = self._frame = load_frame_kernel()(self._rig, self.mounting, self.marker_offsets)
        return frame.solve(points, hints)

    def solve_track(self, track: PointsTrack, hints: HintsTrack | None = None) -> PoseTrack:
        """Poses for every sample of a track (one vectorised solve)."""
        root, world, joints = solve_batch(
            self.skeleton,
            track.positions,
            self._bone_rotations(track.rotations),
            self._rig,
            self.marker_offsets,
            None if hints is None else hints.usable_positions(),
        )
        return PoseTrack(track.t, root, local_rotations(world), joints)
