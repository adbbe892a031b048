"""A copy of the avatar drawn as a capsule per bone, for every browser participant at once.

:func:`copy_joints` gives each copy's skeleton joints in the world: the performer's pose
re-rooted at the copy's spot and turned to its facing, with the interaction's right arm in
place of the performer's. :func:`bone_instances` turns those into one cylinder instance per bone
(midpoint, rotation of the unit cylinder's +y onto the bone, radius and length), in three.js's
frame, ready for viser's batched meshes.
"""

from __future__ import annotations

import numpy as np

from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.interaction import PerformerFrame, rotate_yaw
from fanfive.control.controller.limbs import ARM_BONES
from fanfive.pose.body.skeleton import BONE, BONE_NAMES, PARENTS

from .three_frame import to_three

BONES: tuple[tuple[int, int], ...] = tuple((p, j) for j, p in enumerate(PARENTS) if p >= 0)
"""(parent joint, joint) of every drawn bone, ``BONE_NAMES`` indices."""
_THICK = {"Spine": 0.11, "Chest": 0.12, "UpperChest": 0.12, "Neck": 0.05, "Head": 0.09}
RADII = np.array([_THICK.get(BONE_NAMES[j], 0.045) for _, j in BONES])
"""Each drawn bone's capsule radius, metres (torso and head thicker than the limbs)."""
_RIGHT_ARM = [BONE[b] for b in ARM_BONES["right_arm"]]


def copy_joints(copies: CopyPoses, rows: np.ndarray | None = None) -> np.ndarray:
    """(N, J, 3) joints of the copies in ``rows`` (default all), metres, world frame."""
    rows = np.arange(len(copies)) if rows is None else np.asarray(rows)
    yaw = copies.body_yaw[rows]
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    body = np.broadcast_to(copies.performer.joints, (len(rows), *copies.performer.joints.shape))
    joints = copies.roots[rows, None, :] + rotate_yaw(body, cos, sin)
    arm = copies.limbs.get("right_arm")
    if arm is not None:
        joints[:, _RIGHT_ARM] = arm.positions[rows]
    return joints


def unit_cylinder(segments: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and faces (F, 3) of a closed cylinder of radius 1 and height 1 along +y,
    centred on the origin."""
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([np.cos(a), np.zeros(segments), np.sin(a)], axis=1)
    half = np.array([0.0, 0.5, 0.0])
    vertices = np.concatenate([ring - half, ring + half, [-half, half]])
    k = np.arange(segments)
    n = (k + 1) % segments
    bottom, top = 2 * segments, 2 * segments + 1
    faces = np.concatenate(
        [
            np.stack([k, segments + k, n], 1),
            np.stack([n, segments + k, segments + n], 1),
            np.stack([np.full(segments, bottom), k, n], 1),
            np.stack([np.full(segments, top), segments + n, segments + k], 1),
        ]
    )
    return vertices.astype(np.float32), faces.astype(np.uint32)


def bone_instances(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cylinder instances for joints (N, J, 3) (world frame): positions (N, B, 3) and rotations
    (N, B, 4) as viser's (w, x, y, z), both in three.js's frame, and scales (N, B, 3)."""
    three = to_three(joints)
    parent, child = (np.array(c) for c in zip(*BONES, strict=True))
    a, b = three[:, parent], three[:, child]
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(length, 1e-9)[..., None]
    # the rotation taking +y onto u: half-way quaternion (1 + y.u, y x u), normalised
    w = 1.0 + u[..., 1]
    axis = np.stack([u[..., 2], np.zeros_like(w), -u[..., 0]], axis=-1)
    q = np.concatenate([w[..., None], axis], axis=-1)
    flipped = w < 1e-9  # u is -y: any half turn about a horizontal axis
    q[flipped] = (0.0, 1.0, 0.0, 0.0)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    r = np.broadcast_to(RADII, length.shape)
    scales = np.stack([r, length, r], axis=-1)
    return (a + b) / 2, q, scales


def instance_rgb(colour: tuple[int, int, int]) -> np.ndarray:
    """A colour (sRGB, 0-255, as every other viser colour) for viser's batched-mesh instances,
    which three.js takes as linear RGB: sent as it is, (235, 130, 70) shows as a washed-out
    (245, 189, 143) before lighting. (3,) uint8."""
    c = np.asarray(colour, dtype=float) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)  # IEC 61966-2-1
    return np.round(255.0 * linear).astype(np.uint8)


def performer_joints(performer: PerformerFrame) -> np.ndarray:
    """(J, 3) the performer's own joints, metres, world frame."""
    c, s = np.cos(performer.yaw), np.sin(performer.yaw)
    return performer.origin + rotate_yaw(performer.joints, c, s)
