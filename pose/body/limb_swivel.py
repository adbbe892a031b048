"""Where the elbow or knee points when the hand's or foot's rotation is known: a linear model.

The middle joint of a limb lies on a circle about the root->end line (shoulder->wrist,
hip->ankle); which point of it is the limb's one free choice. A known end rotation says where
the lower bone most likely is (wrist and ankle bend little, so the forearm or shin runs roughly
along the end bone's own rest axis to it; the foot's forward axis also shows the knee's plane),
and the end's place relative to the root says how the limb is held. The model is linear in
those, for a RIGHT limb in its frame (the UpperChest's for arms, the Hips' for legs; x right,
y up, z forward; a left limb is mirrored in x):

    features = [to_end / reach, axis, axis_perp / sqrt(|axis_perp|^2 + d^2), forward]

with ``to_end`` the root->end vector, ``reach`` the straight limb's length, ``axis`` the unit
direction of the end bone's rest axis to its parent (LowerArm->Hand, LowerLeg->Foot) turned by
the end's rotation, ``axis_perp`` its part perpendicular to ``to_end``, ``d`` =
:data:`SOFT_UNIT` (so those three are the unit swivel of a neutral wrist or ankle without its
singularity when the axis runs along the reach) and ``forward`` the end's world +z turned by
its rotation. The swivel direction (same frame; only its part perpendicular to ``to_end``
matters) is

    swivel = rest_swivel + (features - rest_features) @ weights

so the rest pose (T-pose, ends unturned) keeps the rest swivel and solves to the rest pose
exactly, for any skeleton. Arms do not use ``forward`` (its rows of :data:`ARM_WEIGHTS` are
zero): a hand's forward axis depends on the wrist's twist in the calibration pose, which
differs from one performer to the next; the forearm axis does not.

:data:`ARM_WEIGHTS` and :data:`LEG_WEIGHTS` are the ridge least-squares fits
(:func:`fit_weights`) to the real elbows and knees of the FIRST half of LaFAN1's ``test.bvh``
(bvhtools 1.6.0, frames 1-3591, both sides), with the roots and the limbs' frames as fanfive's
IK places them; tests/test_ik.py refits them and checks the held-out second half.
"""

from __future__ import annotations

import numpy as np

SOFT_UNIT = 0.05
"""Below this length (about the sine of 3 degrees) the axis' perpendicular part fades
linearly instead of being made unit."""
N_FEATURES = 12
N_ARM_FEATURES = 9
"""Arms use the first nine features (not the hand's forward axis)."""
RIDGE = 1e-3
"""Ridge weight of :func:`fit_weights` (features are of order 1; it only keeps the fit tame)."""

ARM_WEIGHTS = np.array(
    [
        [0.7238, -0.3954, 0.2869],
        [-0.1395, 0.0994, 1.5196],
        [-0.3311, -0.6485, -0.2265],
        [-0.9306, 0.0033, -0.6087],
        [-0.1033, -0.2327, -0.3573],
        [0.3359, 0.4134, -0.5614],
        [-0.1396, -0.0475, -0.0314],
        [0.4204, -0.6406, 0.4938],
        [-0.2605, -0.4570, 0.2327],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
    ]
)
"""(N_FEATURES, 3) fitted on the first half of LaFAN1's test.bvh (see the module docstring)."""
LEG_WEIGHTS = np.array(
    [
        [0.8473, 0.3509, -0.1959],
        [0.2252, 0.0776, -0.1854],
        [0.0860, 1.1085, 0.0448],
        [-1.2580, -0.0838, 0.2496],
        [-0.3029, -0.2579, -0.1320],
        [-0.3474, -0.4990, -0.1269],
        [0.3505, 0.0231, -0.0625],
        [-0.1341, 0.0338, 0.0662],
        [0.0881, 0.0282, -0.0188],
        [0.4379, 0.0210, -0.0935],
        [0.2953, 0.4081, -0.0480],
        [-0.4800, -0.0031, 0.2247],
    ]
)
"""(N_FEATURES, 3) fitted on the first half of LaFAN1's test.bvh (see the module docstring)."""


def features(
    to_end: np.ndarray, reach: np.ndarray | float, axis: np.ndarray, forward: np.ndarray
) -> np.ndarray:
    """(..., N_FEATURES) from ``to_end`` (..., 3) metres, ``reach`` metres (scalar or (...,))
    and the unit ``axis`` and ``forward`` (..., 3), all in a right limb's frame."""
    along = to_end / np.maximum(np.linalg.norm(to_end, axis=-1, keepdims=True), 1e-9)
    perp = axis - (axis * along).sum(axis=-1, keepdims=True) * along
    soft = perp / np.sqrt((perp * perp).sum(axis=-1, keepdims=True) + SOFT_UNIT * SOFT_UNIT)
    reach = np.asarray(reach, dtype=float)[..., None] if np.ndim(reach) else float(reach)
    return np.concatenate((to_end / reach, axis, soft, forward), axis=-1)


def fit_weights(
    f: np.ndarray,
    swivel: np.ndarray,
    rest_f: np.ndarray,
    rest_swivel: np.ndarray,
    n_used: int = N_FEATURES,
) -> np.ndarray:
    """(N_FEATURES, 3) ridge least squares ``(f - rest_f) @ W ~ swivel - rest_swivel`` over
    the first ``n_used`` features (the other rows zero): features (N, N_FEATURES) and unit
    swivel directions (N, 3), each row with its limb's rest values."""
    x = (f - rest_f)[:, :n_used]
    w = np.zeros((N_FEATURES, 3))
    w[:n_used] = np.linalg.solve(x.T @ x + RIDGE * np.eye(n_used), x.T @ (swivel - rest_swivel))
    return w
