"""The IK's elbow and knee models fitted where they are used: on the IK's own inputs through the
user's path.

:data:`fanfive.pose.body.limb_swivel.MARKER_ARM_WEIGHTS` is the ridge fit
(:func:`fit_arm_weights`) of the elbows' swivel to the features the IK computes when it solves
a performance through :func:`fanfive.pose.body.solve.solve_points` — the skeleton, the hands'
mountings and the markers' places as the body calibration measured them, the markers on the
skin — rather than to features made from a true skeleton and true rotations, which no user has
(the hand rotations a calibrated mounting gives differ from the true bones' by the wrist's
posture in the calibration window against later, 13-21 degrees on LaFAN1's actor, and the
calibrated skeleton is not the true one).
:data:`~fanfive.pose.body.limb_swivel.POSITION_ARM_WEIGHTS` and ``POSITION_LEG_WEIGHTS``
(:func:`fit_position_weights`) are the same for markers without rotations, from the ends'
places alone. The target is each true middle joint's direction across
the IK's own root-to-end line.

The split: :data:`FIT_BODIES` tuning bodies (:func:`~.body_motion.make_bodies`, seeds apart
from every held-out body), each starting with every calibration kind, on the frames
:func:`~.body_motion.swivel_fit_frames` keeps (the clip's first half without the kinds of
motion held out from every fit). ``fanfive body-accuracy`` reports held-out bodies and motions.
"""

from __future__ import annotations

import numpy as np

from fanfive.capture.points import LEFT_FOOT, LEFT_HAND, RIGHT_FOOT, RIGHT_HAND
from fanfive.pose.body import limb_swivel
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.ik import marker_joints
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.rig import FORWARD, Rig
from fanfive.pose.body.skeleton import BONE
from fanfive.pose.body.solve import solve_points

from .body_motion import (
    CALIBRATION_KINDS,
    BodyShape,
    Clip,
    make_bodies,
    motion_kinds,
    perform,
    swivel_fit_frames,
)

FIT_BODIES = 8
"""Tuning bodies the models are fitted on."""

SwivelRows = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""Per row (N): the model's inputs, the true swivel (unit, (N, 3)), and the row's rest inputs
and rest swivel (see :func:`limb_rows`)."""


LIMBS = {
    "arms": ("UpperChest", (LEFT_HAND, RIGHT_HAND), ("UpperArm", "LowerArm"), 0),
    "legs": ("Hips", (LEFT_FOOT, RIGHT_FOOT), ("UpperLeg", "LowerLeg"), 2),
}
"""Per pair of limbs: the bone whose frame the IK's models use, the end points, the root and
middle bones, and the first limb's index in the rig."""


def limb_rows(
    clip: Clip,
    body: BodyShape,
    kind: str,
    fit: np.ndarray,
    rotations: bool = True,
    limbs: str = "arms",
) -> SwivelRows:
    """Both ``limbs``' rows (left, then right, each mirrored to a right limb in the frame of
    the solved bone of :data:`LIMBS`) of ``body`` performing ``clip`` from calibration
    ``kind``, through the user's path, on the performance's samples of the clip's frames
    ``fit`` (T_clip,). With the markers' ``rotations``: the swivel model's features (N,
    N_FEATURES), the true middle joints' swivels, the rest features and rest swivels (what
    :func:`fit_arm_weights` fits); without (a pose model's case): the ends' places over the
    reach (N, 3), the swivels, the rest places and the posture (what
    :func:`fit_position_weights` fits)."""
    frame_bone, points, (upper, lower), first = LIMBS[limbs]
    p = perform(clip, body, kind, rotations)
    cal = solve_points(p.points, head_place=parse_head_marker(body.head_marker)).calibration
    skeleton = cal.skeleton
    solved = cal.solver().solve_track(p.points)
    world = skeleton.world_rotations(solved.local_rotations)
    rig = Rig(skeleton)
    bone_q = quat.multiply(p.points.rotations, cal.mounting)  # NaN without rotations
    ends = marker_joints(skeleton, p.points.positions, bone_q, cal.marker_offsets)
    used = (p.clip_frame >= 0) & fit[np.maximum(p.clip_frame, 0)]
    to_frame = quat.conjugate(world[:, BONE[frame_bone]])
    parts: list[list[np.ndarray]] = [[], [], [], []]
    for k, (side, point) in enumerate(zip(("Left", "Right"), points, strict=True), first):
        mirror = rig.mirror[k]
        root = solved.joint_positions[:, BONE[side + upper]]
        to_end = quat.rotate(to_frame, ends[:, point] - root) * mirror
        mid = quat.rotate(to_frame, p.joints[:, BONE[side + lower]] - root) * mirror
        along = to_end / np.linalg.norm(to_end, axis=1, keepdims=True)
        across = mid - np.sum(mid * along, axis=1, keepdims=True) * along
        ok = used & np.all(np.isfinite(to_end), axis=1) & np.all(np.isfinite(across), axis=1)
        if rotations:
            end_q = quat.multiply(to_frame, bone_q[:, point])
            axis = quat.rotate(end_q, rig.end_axis[k]) * mirror
            ok &= np.all(np.isfinite(axis), axis=1)
            forward = quat.rotate(end_q, FORWARD) * mirror
            inputs = limb_swivel.features(to_end[ok], rig.reach[k], axis[ok], forward[ok])
            rest, rest_swivel = rig.rest_swivel_features[k], rig.rest_swivel[k]
        else:
            inputs = to_end[ok] / rig.reach[k]
            rest, rest_swivel = rig.rest_swivel_features[k, :3], rig.posture[k] * mirror
        parts[0].append(inputs)
        parts[1].append(across[ok] / np.linalg.norm(across[ok], axis=1, keepdims=True))
        parts[2].append(np.broadcast_to(rest, inputs.shape))
        parts[3].append(np.broadcast_to(rest_swivel, (len(inputs), 3)))
    f, s, rf, rs = (np.concatenate(x) for x in parts)
    return f, s, rf, rs


def fit_rows(
    clip: Clip, bodies: int = FIT_BODIES, rotations: bool = True, limbs: str = "arms"
) -> list[SwivelRows]:
    """:func:`limb_rows` of each tuning body and calibration kind (bodies outer)."""
    fit = swivel_fit_frames(motion_kinds(clip))
    tuning = make_bodies(bodies, False)
    return [
        limb_rows(clip, b, kind, fit, rotations, limbs)
        for b in tuning
        for kind in CALIBRATION_KINDS
    ]


def fit_position_weights(
    rows: list[SwivelRows], ridge: float = limb_swivel.POSITION_RIDGE
) -> np.ndarray:
    """(3, 3) :data:`~fanfive.pose.body.limb_swivel.POSITION_ARM_WEIGHTS` (or ``_LEG_``) fitted
    to ``rows`` (:func:`fit_rows` without ``rotations``): ridge least squares of
    ``(place - rest) @ W ~ swivel - posture``."""
    place, swivel, rest, posture = (np.concatenate(x) for x in zip(*rows, strict=True))
    x = place - rest
    return np.linalg.solve(x.T @ x + ridge * np.eye(3), x.T @ (swivel - posture))


def fit_arm_weights(
    rows: list[SwivelRows], ridge: float = limb_swivel.MARKER_ARM_RIDGE
) -> np.ndarray:
    """(N_FEATURES, 3) the arms' weights fitted to ``rows`` (:func:`fit_rows`)."""
    f, s, rf, rs = (np.concatenate(x) for x in zip(*rows, strict=True))
    return limb_swivel.fit_weights(f, s, rf, rs, n_used=limb_swivel.N_ARM_FEATURES, ridge=ridge)
