"""Body proportions from a calibration pose: a few seconds of T-pose or A-pose.

From the six points alone (:func:`measure_body`, :func:`calibrate_skeleton`): the performer
stands still, feet on the floor, arms out (T) or down at about 45° (A). Measured, as medians
over the frames where all six points are seen:

* head height (Head joint above the floor) -> overall scale of the average-proportion template;
* waist height -> Hips height; leg length (hip joint to ankle) = waist - ankle height - the
  template's hip-joint drop;
* shoulder height: the hands' height in a T-pose (wrists level with the shoulders; a span
  over :data:`T_POSE_SPAN_RATIO` of the head height), otherwise the template's shoulder height
  for that head height;
* arm length (shoulder joint to wrist) from each hand to its estimated shoulder joint; arm span
  (wrist to wrist) is reported as measured.

Markers' rotations are the markers' axes, not the bones': :func:`measure_mounting` finds, per
point, the fixed turn from one to the other, taking the bones in the calibration pose to be in
their rest orientation (hands swung with their arms).

From a whole-body T-pose with every joint known (a motion-capture clip's first frame),
:func:`skeleton_from_tpose` takes every offset as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import (
    HEAD,
    LEFT_FOOT,
    LEFT_HAND,
    RIGHT_FOOT,
    RIGHT_HAND,
    WAIST,
    PointsTrack,
)

from . import quaternion as quat
from .skeleton import BONE, Skeleton

T_POSE_SPAN_RATIO = 0.85
"""A wrist-to-wrist span above this fraction of the head height counts as a T-pose (the
average adult's T-pose span is 0.96 of it, a 45° A-pose's about 0.72)."""

_ARM_BONES = ("LowerArm", "Hand")
_LEG_BONES = ("LowerLeg", "Foot")
_TORSO_BONES = ("Spine", "Chest", "UpperChest", "Neck", "Head")


@dataclass(frozen=True)
class BodyMeasurements:
    """Proportions measured from a calibration pose, metres.

    Attributes:
        head_height: Head joint above the floor.
        waist_height: Hips joint above the floor.
        shoulder_height: shoulder (UpperArm) joints above the floor.
        leg_length: hip joint to ankle, straight leg (thigh plus shin).
        arm_length: shoulder joint to wrist, straight arm (upper arm plus forearm).
        arm_span: wrist to wrist as measured (equals the T-pose span; shorter in an A-pose).
        t_pose: whether the hands were level with the shoulders.
    """

    head_height: float
    waist_height: float
    shoulder_height: float
    leg_length: float
    arm_length: float
    arm_span: float
    t_pose: bool

    def __post_init__(self) -> None:
        for name in ("head_height", "waist_height", "shoulder_height", "leg_length", "arm_length"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"calibration pose: {name} {value:.3f} m is not a body length")
        if not self.waist_height < self.shoulder_height < self.head_height:
            raise InputError("calibration pose: expected waist < shoulders < head (standing?)")


def measure_body(track: PointsTrack, template: Skeleton | None = None) -> BodyMeasurements:
    """Measure a T- or A-pose from six points (world frame, metres, floor at y = 0).

    ``template`` gives the proportions not measured (default: the average adult at the
    measured head height). Frames with any point missing are ignored.
    """
    all_seen = np.all(np.isfinite(track.positions), axis=(1, 2))
    if not np.any(all_seen):
        raise InputError("calibration pose: no frame where all six points are seen")
    p = np.median(track.positions[all_seen], axis=0)
    head_height = float(p[HEAD, 1])
    if template is None:
        template = Skeleton.from_height(float(np.clip(head_height / 0.875, 0.5, 2.5)))
    rest = template.rest_positions()
    scale = head_height / rest[BONE["Head"], 1]
    ankle = 0.5 * (p[LEFT_FOOT, 1] + p[RIGHT_FOOT, 1])
    hip_drop = (rest[BONE["Hips"], 1] - rest[BONE["LeftUpperLeg"], 1]) * scale
    leg_length = float(p[WAIST, 1] - ankle - hip_drop)
    template_shoulder = float(rest[BONE["LeftUpperArm"], 1] * scale)
    hands_height = 0.5 * float(p[LEFT_HAND, 1] + p[RIGHT_HAND, 1])
    arm_span = float(np.linalg.norm(p[LEFT_HAND] - p[RIGHT_HAND]))
    t_pose = arm_span > T_POSE_SPAN_RATIO * head_height
    shoulder_height = hands_height if t_pose else template_shoulder
    left = p[LEFT_HAND] - p[RIGHT_HAND]
    left[1] = 0.0
    left /= max(float(np.linalg.norm(left)), 1e-9)
    half_width = abs(float(rest[BONE["LeftUpperArm"], 0])) * scale
    centre = 0.5 * (p[HEAD] + p[WAIST])
    centre[1] = shoulder_height
    arms = [
        np.linalg.norm(p[LEFT_HAND] - (centre + half_width * left)),
        np.linalg.norm(p[RIGHT_HAND] - (centre - half_width * left)),
    ]
    return BodyMeasurements(
        head_height=head_height,
        waist_height=float(p[WAIST, 1]),
        shoulder_height=float(shoulder_height),
        leg_length=leg_length,
        arm_length=float(np.mean(arms)),
        arm_span=arm_span,
        t_pose=bool(t_pose),
    )


def skeleton_from_measurements(m: BodyMeasurements, template: Skeleton | None = None) -> Skeleton:
    """The template skeleton stretched to the measurements: legs to ``leg_length``, torso so
    the Head joint and shoulders sit at their heights, arms to ``arm_length``."""
    if template is None:
        template = Skeleton.from_height(float(np.clip(m.head_height / 0.875, 0.5, 2.5)))
    o = np.array(template.offsets)
    rest = template.rest_positions()
    scale = m.head_height / rest[BONE["Head"], 1]
    o *= scale
    rest = rest * scale
    for side in ("Left", "Right"):
        legs = [BONE[side + b] for b in _LEG_BONES]
        o[legs] *= m.leg_length / np.sum(np.linalg.norm(o[legs], axis=1))
        arms = [BONE[side + b] for b in _ARM_BONES]
        o[arms] *= m.arm_length / np.sum(np.linalg.norm(o[arms], axis=1))
    o[0, 1] = m.waist_height
    torso = [BONE[b] for b in _TORSO_BONES]
    o[torso, 1] *= (m.head_height - m.waist_height) / np.sum(o[torso, 1])
    # Shoulders: move the clavicles' vertical offset so the shoulder joints sit at their height.
    skeleton = Skeleton(o)
    rise = m.shoulder_height - skeleton.rest_positions()[BONE["LeftUpperArm"], 1]
    for side in ("Left", "Right"):
        o[BONE[side + "Shoulder"], 1] += rise
    return Skeleton(o)


def calibrate_skeleton(track: PointsTrack) -> Skeleton:
    """A performer's skeleton from a T- or A-pose recording of the six points."""
    return skeleton_from_measurements(measure_body(track))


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
