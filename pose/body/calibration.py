"""Pieces of a body calibration: marker mounting from a held pose, a skeleton from a T-pose.

Markers' rotations are the markers' axes, not the bones': :func:`measure_mounting` finds, per
point, the fixed turn from one to the other, taking the bones in the calibration pose to be in
their rest orientation (hands swung with their arms); :func:`mean_rotation` averages such turns.
From a whole-body T-pose with every joint known (a motion-capture clip's first frame),
:func:`skeleton_from_tpose` takes every offset as it is. The calibration a user's path runs,
from whatever the performer does, is :func:`fanfive.pose.body.body_calibration.calibrate_body`.
"""

from __future__ import annotations

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import (
    LEFT_HAND,
    RIGHT_HAND,
    WAIST,
    PointsTrack,
)

from . import quaternion as quat
from .skeleton import BONE, Skeleton

T_POSE_SPAN_RATIO = 0.85
"""A wrist-to-wrist span above this fraction of the head height counts as a T-pose (the
average adult's T-pose span is 0.96 of it, a 45° A-pose's about 0.72)."""


def measure_mounting(track: PointsTrack, skeleton: Skeleton) -> np.ndarray:
    """Per point, the rotation ``m`` with ``bone = marker * m`` (6, 4), from a calibration pose.

    During a T- or A-pose every bone is taken to be at its rest orientation, turned to face the
    way the pose faces (the perpendicular of the hands' line, the T/A-pose's most symmetric
    feature); each hand also swings with its arm from the rest direction to the measured one
    (shoulder to wrist, the shoulder where the rest skeleton puts it). A marker worn at any
    angle then reports its bone's rotation. Rows stay NaN for points whose rotation is never
    known in the track, or when a hand is never seen.
    """
    seen = np.all(np.isfinite(track.positions), axis=-1)
    both_hands = seen[:, LEFT_HAND] & seen[:, RIGHT_HAND] & seen[:, WAIST]
    if not np.any(both_hands):
        return np.full((6, 4), np.nan)
    p = np.median(track.positions[both_hands], axis=0)
    left = p[LEFT_HAND] - p[RIGHT_HAND]
    forward = quat.cross(np.array([0.0, 1.0, 0.0]), left)
    forward[1] = 0.0
    heading = quat.between(np.array([0.0, 0.0, 1.0]), forward)
    rest = skeleton.rest_positions()
    bones = np.broadcast_to(heading, (6, 4)).copy()
    for point, side in ((LEFT_HAND, "Left"), (RIGHT_HAND, "Right")):
        shoulder = rest[BONE[side + "UpperArm"]] - rest[BONE["Hips"]]
        reach = quat.rotate(quat.conjugate(heading), p[point] - p[WAIST]) - shoulder
        rest_reach = rest[BONE[side + "Hand"]] - rest[BONE[side + "UpperArm"]]
        bones[point] = quat.multiply(heading, quat.between(rest_reach, reach))
    return mean_rotation(quat.multiply(quat.conjugate(track.rotations), bones))


def mean_rotation(offsets: np.ndarray) -> np.ndarray:
    """(P, 4) the mean over samples of each column of rotations ``offsets`` (T, P, 4), NaN
    where unknown: a chordal mean on one hemisphere (fine for small spreads); NaN rows for
    columns never known."""
    known = np.all(np.isfinite(offsets), axis=-1, keepdims=True)
    offsets = np.where(known, offsets, 0.0)
    reference = offsets[np.argmax(known[..., 0], axis=0), np.arange(offsets.shape[1])]
    offsets = np.where(np.sum(offsets * reference, axis=-1, keepdims=True) < 0, -offsets, offsets)
    total = np.sum(offsets, axis=0)
    length = np.linalg.norm(total, axis=-1, keepdims=True)
    return np.where(length > 1e-9, total / np.maximum(length, 1e-9), np.nan)


def skeleton_from_tpose(joint_positions: np.ndarray) -> tuple[Skeleton, np.ndarray]:
    """Skeleton whose rest pose is a measured whole-body T-pose (J, 3), world metres.

    The pose may face any way: its heading (from the line between the hip joints) is turned
    to +z and its Hips joint is put over the origin at its measured height. Returns the
    skeleton and the heading removed (a quaternion about y, T-pose frame -> world).
    """
    p = np.asarray(joint_positions, dtype=float)
    left = p[BONE["LeftUpperLeg"]] - p[BONE["RightUpperLeg"]]
    forward = quat.cross(np.array([0.0, 1.0, 0.0]), left)
    forward[1] = 0.0
    if np.linalg.norm(forward) < 1e-6:
        raise InputError("T-pose: the hip joints coincide, cannot tell which way it faces")
    heading = quat.between(np.array([0.0, 0.0, 1.0]), forward)
    rest = quat.rotate(quat.conjugate(heading), p - p[BONE["Hips"]])
    rest[:, 1] += p[BONE["Hips"], 1]
    return Skeleton.from_rest_positions(rest), heading
