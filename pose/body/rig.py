"""A skeleton's rest-pose quantities that every IK solve needs, computed once: the public
rig the batch solver (:mod:`.ik`) and the per-frame kernel (:mod:`.ik_frame`) share, and the
posture model's constants.

Metres, the skeleton's rest pose (T-pose facing +z), Unity bone names.
"""

from __future__ import annotations

import numpy as np

from . import limb_swivel
from . import quaternion as quat
from .skeleton import BONE, Skeleton

FORWARD = np.array([0.0, 0.0, 1.0])
"""The rest pose's facing, world +z."""
SPINE_BEND_SHARE = np.array([0.35, 0.35, 0.30])
"""Fractions of the spine's bend taken by Spine, Chest and UpperChest."""
CLAVICLE_SHARE = 0.25
"""Fraction of the turn from the rest arm direction toward the hand taken by the clavicle."""
RELAXED_ARM_REACH = 0.97
"""A missing hand hangs this fraction of the arm's length below its shoulder."""
CLAVICLE_HINT_SHARE = 0.5
"""Of the turn that would put a shoulder joint on the line from its clavicle's base to the
shoulder's hint, the share a solve with hints takes. Compared on the tuning bodies (a pose
model's points with simulated, filtered hints): 0.5 brings the shoulders from 4.1 / 4.6 cm
median (after a T-pose / without a pose) to 2.8 / 2.9, the elbows from 3.8 / 4.2 to 3.1 / 3.2
and their p95 from 9.4 / 9.6 to 8.1 / 8.0; the whole turn, 2.8 cm shoulders but p95 elbows
8.9 / 8.5 (the hints' own noise)."""
HIP_HINTS_WEIGHT = 3.0
"""How much the hinted hips' facing (the perpendicular of their line) counts against the other
evidence (:func:`~.ik._heading`), each a unit vector, where the waist's rotation is unknown.
Compared on the tuning bodies (positions with simulated, filtered hints): 3 as good as the hips
alone (elbows 3.5 / 3.8 cm median after a T-pose / without a pose, knees 3.3 / 3.4), and the
limbs' evidence still counts where the hips' short line is noisy or wrong."""
# Natural swivel directions in the torso's frame (x right, y up, z forward, facing +z): the
# elbow points out and down (a little forward), the knee forward. "Out" is signed per side
# below. Like any smooth choice, the elbow's has a direction of the hand (along it) where the
# swivel turns quickly: here a hand straight out-and-down from the shoulder. The numbers were
# compared on LaFAN1's test.bvh (tests/test_ik.py).
ELBOW_POSTURE = np.array([1.2, -1.0, 0.2])
KNEE_POSTURE = np.array([0.0, 0.0, 1.0])

ARM_CHAIN = ("Shoulder", "UpperArm", "LowerArm", "Hand")
"""An arm's bones from the clavicle out (prefixed Left / Right)."""
LEG_CHAIN = ("UpperLeg", "LowerLeg", "Foot", "Toes")
"""A leg's bones from the hip down (prefixed Left / Right)."""


class Rig:
    """Rest-pose quantities of one skeleton that every solve needs, computed once."""

    def __init__(
        self, skeleton: Skeleton, arm_weights: np.ndarray | None = None, arm_rotations: bool = True
    ) -> None:
        """``arm_weights``: the arms' swivel model (default
        :data:`~fanfive.pose.body.limb_swivel.ARM_WEIGHTS`, for the bones' own rotations);
        ``arm_rotations``: whether the hands' rotations say where the elbows point."""
        self.arm_rotations = arm_rotations
        o = skeleton.offsets
        rest = skeleton.rest_positions()
        self.skeleton = skeleton
        self.offsets = o
        self.rest = rest
        self.hips_to_head = rest[BONE["Head"]] - rest[BONE["Hips"]]
        self.hips_to_mid_feet = 0.5 * (rest[BONE["LeftFoot"]] + rest[BONE["RightFoot"]]) - rest[0]
        self.hips_to_feet = rest[[BONE["LeftFoot"], BONE["RightFoot"]]] - rest[0]
        self.spine_to_neck = rest[BONE["Neck"]] - rest[BONE["Spine"]]
        self.shoulder_line = rest[BONE["LeftUpperArm"]] - rest[BONE["RightUpperArm"]]
        """The left shoulder joint from the right, rest pose: what shoulder hints turn."""
        self.neck_length = float(np.linalg.norm(o[BONE["Head"]]))
        self.spine_length = float(np.linalg.norm(self.spine_to_neck))
        side = ("Left", "Right")
        arm = [[BONE[s + b] for b in ARM_CHAIN] for s in side]
        leg = [[BONE[s + b] for b in LEG_CHAIN] for s in side]
        self.arm = np.array(arm)
        self.leg = np.array(leg)
        # Limb order everywhere below: left arm, right arm, left leg, right leg.
        self.limb_upper = np.array([arm[0][1], arm[1][1], leg[0][0], leg[1][0]])
        self.limb_lower = np.array([arm[0][2], arm[1][2], leg[0][1], leg[1][1]])
        self.limb_end = np.array([arm[0][3], arm[1][3], leg[0][2], leg[1][2]])
        self.l1 = np.linalg.norm(o[self.limb_lower], axis=-1)
        self.l2 = np.linalg.norm(o[self.limb_end], axis=-1)
        upper_dir = o[self.limb_lower]
        left_elbow = ELBOW_POSTURE * np.array([-1.0, 1.0, 1.0])
        self.posture = np.stack((left_elbow, ELBOW_POSTURE, KNEE_POSTURE, KNEE_POSTURE))
        # Each limb's rest swivel is the posture model's at rest, so the rest pose solves to
        # identity rotations.
        rest_axis = quat.unit(rest[self.limb_end] - rest[self.limb_upper])
        rest_side = quat.unit(quat.perpendicular(self.posture, rest_axis))
        lower_dir = o[self.limb_end]
        self.rest_limb_dirs = np.concatenate((upper_dir, lower_dir))
        self.rest_limb_sides = np.tile(rest_side, (2, 1))
        # The swivel model of a known hand or foot (fanfive.pose.body.limb_swivel): the end bone's
        # rest axis, the mirror that makes a left limb a right one, the rest inputs and swivels.
        self.end_axis = quat.unit(lower_dir)
        self.mirror = np.array([[-1.0, 1.0, 1.0], [1.0, 1.0, 1.0]] * 2)
        self.reach = self.l1 + self.l2
        self.rest_swivel_features = limb_swivel.features(
            (rest[self.limb_end] - rest[self.limb_upper]) * self.mirror,
            self.reach,
            self.end_axis * self.mirror,
            np.broadcast_to(FORWARD, (4, 3)),
        )
        self.rest_swivel = rest_side * self.mirror
        arm_w = limb_swivel.ARM_WEIGHTS if arm_weights is None else arm_weights
        leg_w = limb_swivel.LEG_WEIGHTS
        self.swivel_weights = np.stack((arm_w, arm_w, leg_w, leg_w))
        # Without the end's rotation: the posture moved with the end's place (right-limb frame;
        # limb_swivel.POSITION_ARM_WEIGHTS), as one affine map per limb, offset + t @ W.
        arm_p, leg_p = limb_swivel.POSITION_ARM_WEIGHTS, limb_swivel.POSITION_LEG_WEIGHTS
        self.position_weights = np.stack((arm_p, arm_p, leg_p, leg_p))
        self.position_offset = self.posture * self.mirror - np.einsum(
            "lf,lfd->ld", self.rest_swivel_features[:, :3], self.position_weights
        )
        base = rest[self.arm[:, 0]]
        self.rest_reach = rest[self.arm[:, 3]] - base
        self.clavicle_length = np.linalg.norm(o[self.arm[:, 1]], axis=-1)
        self.clavicle_bend = np.arccos(
            np.clip(
                np.sum(quat.unit(self.rest_reach) * quat.unit(o[self.arm[:, 1]]), axis=-1), -1, 1
            )
        )
        self.relaxed_hand = np.stack(
            [np.array([0.0, -RELAXED_ARM_REACH * (self.l1[k] + self.l2[k]), 0.0]) for k in range(2)]
        )
        self.spine_shares = np.cumsum(SPINE_BEND_SHARE)
        self.clavicle_share = CLAVICLE_SHARE
