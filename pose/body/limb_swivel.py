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
(bvhtools 1.6.0, frames 1-3591, both sides) without any window of the kinds of motion held out
from every fit (crouching and turning:
:func:`fanfive.pose.evaluation.body_motion.swivel_fit_frames`, 1679 frames), with the roots and
the limbs' frames as fanfive's IK places them; tests/pose/body/test_ik.py refits them and
checks the held-out second half, and ``fanfive body-accuracy`` the held-out kinds. They serve
points whose rotations are their bones' own (a ground truth).

Markers are not their bones: a hand's rotation comes through the mounting a body calibration
measured, on a skeleton it measured, and differs from the true bone's (the wrist is held
otherwise in the calibration's first seconds than later, 13-21 degrees on LaFAN1's actor). A
body calibration's solver uses :data:`MARKER_ARM_WEIGHTS`, fitted to exactly those inputs: the
features the IK computes through the user's path (``fanfive solve``'s), the true elbows as
the target, on tuning bodies only
(:func:`fanfive.pose.evaluation.swivel_fit.fit_arm_weights`; its module gives the split).
"""

from __future__ import annotations

import numpy as np

SOFT_UNIT = 0.05
"""Below this length (about the sine of 3 degrees) the axis' perpendicular part fades
linearly instead of being made unit."""
N_FEATURES = 12
N_ARM_FEATURES = 9
"""Arms use the first nine features (not the hand's forward axis)."""
ARM_RIDGE = 10.0
LEG_RIDGE = 1e-3
"""Ridge weights of :func:`fit_weights` (features are of order 1), chosen by five-fold blocked
cross-validation within the fitted frames only: held-out median swivel error 10.1 degrees for
arms at 10 (10.5 at 1e-3), 7.5 for legs at 1e-3 (8.6 at 10)."""

ARM_WEIGHTS = np.array(
    [
        [0.2156, -0.1896, 0.2658],
        [0.1654, -0.0758, 0.8383],
        [0.0522, -0.1799, -0.2020],
        [-0.4799, -0.1371, -0.3249],
        [-0.2249, -0.1314, -0.0121],
        [0.2050, 0.1207, -0.5992],
        [-0.3899, -0.0421, -0.2448],
        [0.2178, -0.5667, 0.2419],
        [-0.1025, -0.2954, 0.0121],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
    ]
)
"""(N_FEATURES, 3) fitted on LaFAN1's test.bvh (see the module docstring)."""
MARKER_ARM_RIDGE = 100.0
"""Ridge weight of :data:`MARKER_ARM_WEIGHTS`, chosen by four-fold cross-validation over the
tuning bodies (two bodies a fold): held-out swivel error median / p95 9.5 / 28.9 degrees at 100
(9.7 / 29.6 at 10, 9.6 / 30.8 at 1000); :data:`ARM_WEIGHTS` on the same rows 13.9 / 47.7."""
MARKER_ARM_WEIGHTS = np.array(
    [
        [0.0764, -0.2740, -0.2199],
        [0.8271, -0.0504, 1.3070],
        [-0.1931, -0.5361, -0.3307],
        [-0.3713, -0.4077, -0.1539],
        [-0.5751, 0.0111, -0.0954],
        [0.2368, 0.1379, -0.4666],
        [-0.1220, 0.1501, 0.0534],
        [0.1733, -0.3769, 0.1289],
        [-0.2048, -0.0156, 0.0298],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
        [0.0000, 0.0000, 0.0000],
    ]
)
"""(N_FEATURES, 3) the arms' weights for hands seen through markers and a measured mounting
(see the module docstring)."""
POSITION_RIDGE = 10.0
"""Ridge weight of :data:`POSITION_ARM_WEIGHTS` and :data:`POSITION_LEG_WEIGHTS`, by four-fold
cross-validation over the tuning bodies (two bodies a fold), held-out swivel error median / p95
in degrees: arms 14.7 / 53.5 at 1 and 10 (14.9 / 53.2 at 100, 16.4 / 52.6 at 1000; the posture
alone 37.1 / 84.0), legs 12.0 / 34.9 at 1 and 10 (13.3 / 36.3 at 1000; the posture 14.7 /
38.4)."""
POSITION_ARM_WEIGHTS = np.array(
    [
        [-0.0476, -0.9264, -0.3121],
        [0.6940, 0.1282, 1.1479],
        [-1.0823, -0.7583, -0.6152],
    ]
)
"""(3, 3) where an elbow points when its hand's rotation is not known (a pose model's points,
markers without rotations): the natural posture (:data:`~fanfive.pose.body.rig.ELBOW_POSTURE`)
moved with the wrist's place, ``posture + (to_end / reach - rest) @ W`` in a right arm's frame
(the rest pose keeps the posture), fitted to calibrated positions-only paths of tuning bodies
(:func:`fanfive.pose.evaluation.swivel_fit.fit_position_weights`). The calibration itself
solves positions only (where a marker's rotation is unknown its wrist is placed along the
solved forearm), so its rows depend on these weights: they are the fit's fixed point (five
refits from the posture's; :data:`MARKER_ARM_WEIGHTS` are fitted after them)."""
POSITION_LEG_WEIGHTS = np.array(
    [
        [-0.2701, 0.1886, 0.0341],
        [1.4289, -0.1519, -0.6430],
        [-0.0510, 1.0127, 0.0378],
    ]
)
"""(3, 3) as :data:`POSITION_ARM_WEIGHTS` for the knees (the posture
:data:`~fanfive.pose.body.rig.KNEE_POSTURE` moved with the ankle's place, hips frame)."""
LEG_WEIGHTS = np.array(
    [
        [0.8659, 0.2176, -0.1272],
        [0.0729, -0.0507, -0.2774],
        [-0.1186, 1.0617, 0.1337],
        [-1.3838, -0.0522, 0.2386],
        [-0.0944, -0.2454, -0.1026],
        [0.0520, -0.3994, -0.1979],
        [0.2944, 0.0035, -0.0364],
        [-0.5062, -0.0296, 0.1385],
        [0.0575, 0.0152, -0.0026],
        [0.3968, 0.0145, -0.0810],
        [-0.0864, 0.2642, 0.0191],
        [-0.4284, -0.0222, 0.2195],
    ]
)
"""(N_FEATURES, 3) fitted on LaFAN1's test.bvh (see the module docstring)."""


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
    ridge: float = LEG_RIDGE,
) -> np.ndarray:
    """(N_FEATURES, 3) ridge least squares (weight ``ridge``)
    ``(f - rest_f) @ W ~ swivel - rest_swivel`` over the first ``n_used`` features (the other
    rows zero): features (N, N_FEATURES) and unit swivel directions (N, 3), each row with its
    limb's rest values."""
    x = (f - rest_f)[:, :n_used]
    w = np.zeros((N_FEATURES, 3))
    w[:n_used] = np.linalg.solve(x.T @ x + ridge * np.eye(n_used), x.T @ (swivel - rest_swivel))
    return w
