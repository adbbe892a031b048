"""The skeleton's compiled kinematics against scipy's rotations, bone by bone."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.skeleton import N_BONES, PARENTS, Skeleton


def _reference(skeleton: Skeleton, root: np.ndarray, local: np.ndarray):
    """World rotations (J, 4) and joints (J, 3) of one pose, the module docstring's recursion
    with scipy: G[j] = G[parent] L[j], p[j] = p[parent] + G[parent] offset[j]."""
    world = [Rotation.from_quat(local[0])]
    joints = [root]
    for j in range(1, N_BONES):
        parent = world[PARENTS[j]]
        world.append(parent * Rotation.from_quat(local[j]))
        joints.append(joints[PARENTS[j]] + parent.apply(np.array(skeleton.offsets[j])))
    return np.stack([r.as_quat() for r in world]), np.stack(joints)


def test_world_rotations_and_joints_match_scipy_over_leading_axes() -> None:
    rng = np.random.default_rng(2)
    skeleton = Skeleton.from_height(1.72)
    local = quat.normalize(rng.normal(size=(3, 5, N_BONES, 4)))
    roots = rng.normal(size=(3, 5, 3))
    world = skeleton.world_rotations(local)
    joints = skeleton.forward_kinematics(roots, world)
    assert world.shape == local.shape and joints.shape == (3, 5, N_BONES, 3)
    for a in range(3):
        for b in range(5):
            want_world, want_joints = _reference(skeleton, roots[a, b], local[a, b])
            # One rotation, either sign of its quaternion.
            dot = np.abs(np.einsum("jk,jk->j", world[a, b], want_world))
            np.testing.assert_allclose(dot, 1.0, atol=1e-12)
            np.testing.assert_allclose(joints[a, b], want_joints, atol=1e-12)
    one = skeleton.forward_kinematics(roots[0, 0], skeleton.world_rotations(local[0, 0]))
    np.testing.assert_array_equal(one, joints[0, 0])


def test_rest_pose_joints_are_the_rest_positions() -> None:
    skeleton = Skeleton.from_height(1.6)
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (N_BONES, 1))
    rest = skeleton.rest_positions()
    joints = skeleton.forward_kinematics(rest[0], skeleton.world_rotations(identity))
    np.testing.assert_allclose(joints, rest, atol=1e-12)
    frames = skeleton.forward_kinematics(rest[0], np.broadcast_to(identity, (4, N_BONES, 4)))
    np.testing.assert_allclose(frames, np.broadcast_to(rest, (4, N_BONES, 3)), atol=1e-12)
