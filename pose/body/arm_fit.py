"""Where the shoulders are, and how long the arms' segments, from the hands' motion.

Six points do not show the shoulders: a template places them about 10 cm off. But a hand
marker's rotation (once its mounting is known) turns the hand's bone, and the hand is carried
by the forearm, so over many frames the wrists and hands say where the elbows are, and the
elbows lie on a sphere about the shoulder. The model, in the thorax's frame (the UpperChest
bone as a solve places it from the waist and head points: origin its joint, axes its rest
frame; x right, y up, z forward), per frame ``t`` and side:

    elbow_t = wrist_t + R_t · v            (v: the elbow from the wrist in the hand's frame)
    | elbow_t - S | = l1                   (S: the shoulder, l1: the upper arm's length)

``R_t`` is the hand bone's rotation in the thorax frame and ``wrist_t`` its joint. ``v`` is one
fixed vector per hand: the forearm as the hand usually holds it, since the wrist's flexion
(about 20 degrees on LaFAN1's actor) is mostly a steady habit; its length is the forearm's
(the wrist-to-elbow distance never changes). The two arms are fitted together, the left one
mirrored onto the right (one shoulder ``S`` and one ``l1`` for a symmetric body, a ``v`` per
hand): 10 unknowns, solved by :func:`scipy.optimize.least_squares` with

* the sphere residuals ``|elbow_t - S| - l1`` over :data:`SPHERE_NOISE_M`, taken through a
  soft-L1 loss (frames where the wrist bends far from its habit count less), and weighted as
  if there were at most :data:`EFFECTIVE_SAMPLES` of them (neighbouring frames repeat each
  other; the weight of the priors below then does not depend on the frame rate);
* weak priors: ``S`` at the template's place (:data:`SHOULDER_PRIOR_M`), ``l1`` and each
  ``|v|`` at the template's lengths (:data:`LENGTH_PRIOR_M`). A sphere fitted to a small cap
  of elbow places (arms that mostly hang) trades its centre against its radius along the
  cap's axis; the length priors take that freedom away;
* bounds: ``S`` and each ``v`` within :data:`BOUND_M` of the template, ``l1`` within
  :data:`UPPER_ARM_RANGE` of it.

The hands must turn for their rotations to place the elbows: with a hand that keeps one
rotation while it moves (a scripted or a stuck marker) every elbow is its wrist moved by one
fixed vector, any shoulder fits, and the fit is refused before it starts, when either hand's
rotations spread less than :func:`min_turn` about their mean (RMS angle): the turn that moves
an elbow by twice :data:`SPHERE_NOISE_M` at the template's forearm length.

The model holds only where the hand's rotation carries the forearm's. Where it does not (a
hand that turns freely about the wrist, as fanfive's synthetic performer's scripted palms do,
or a marker whose mounting was measured with the hand bent) the fit is refused and the template
stays: the residuals scatter more than :data:`MAX_SCATTER_M`, or a fitted forearm is shorter
or longer than :data:`FOREARM_RANGE` of the template's, or bent more than
:data:`MAX_WRIST_HABIT_DEG` from the template's forearm axis. On LaFAN1's actor (20 bodies
made from it, every calibration kind) the fits scatter 0.2-1.2 cm, their forearms are 0.98-1.24
of the template's and bent 5-34 degrees; on the synthetic performer 2.1-2.6 cm, 0.63-0.74 and
45-50 degrees (the fit would move its shoulders 15 cm the wrong way).

It needs the hands' rotations; from positions alone (a pose model's points) nothing here
applies and the template stays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

SPHERE_NOISE_M = 0.03
"""The elbow places' typical error (the wrist's flexion about its habit, marker slip)."""
EFFECTIVE_SAMPLES = 300
"""The sphere residuals weigh as this many independent ones, however many frames there are."""
SHOULDER_PRIOR_M = 0.06
"""How far a shoulder typically lies from the template's place (the template misses by 5-11 cm
on the development bodies)."""
LENGTH_PRIOR_M = 0.02
"""How far a segment's length typically lies from the template's for the measured arm."""
BOUND_M = 0.12
UPPER_ARM_RANGE = (0.8, 1.2)
MIN_SAMPLES = 30
"""Fewer frames with both hands' rotations known than this: no fit."""
MAX_SAMPLES = 150
"""At most this many frames are fitted, evenly spaced (10 s at 15 fps; more repeat their
neighbours and only cost time: the calibration is a stall of the live loop)."""
MAX_SCATTER_M = 0.015
FOREARM_RANGE = (0.8, 1.3)
MAX_WRIST_HABIT_DEG = 40.0
"""The fit is refused past these (see the module docstring)."""
TOLERANCE = 1e-6
"""The fit stops when a step changes the cost or the unknowns by less than this share (about
0.05 mm on a shoulder)."""
_MIRROR = np.array([-1.0, 1.0, 1.0])


@dataclass(frozen=True)
class WristsFree:
    """The fit's verdict that the model does not hold (its residuals scatter more than
    :data:`MAX_SCATTER_M`, or a wrist habit bends past :data:`MAX_WRIST_HABIT_DEG`): the hands'
    rotations do not carry the forearms, so they say nothing of where the elbows are."""

    scatter: float
    bend_deg: float


@dataclass(frozen=True)
class ArmFit:
    """What :func:`fit_arms` found, metres, thorax frame (see the module docstring).

    Attributes:
        shoulder: (3,) the right shoulder (the left one is its mirror image).
        upper_arm: the upper arm's length.
        elbow_in_hand: (2, 3) left, right: the elbow from the wrist in the hand's rest frame.
        scatter: the sphere residuals' median absolute deviation.
        samples: the frames fitted (at most :data:`MAX_SAMPLES`).
    """

    shoulder: np.ndarray
    upper_arm: float
    elbow_in_hand: np.ndarray
    scatter: float
    samples: int

    @property
    def forearm(self) -> float:
        """The forearm's length: the mean of the two hands' ``|v|``."""
        return float(np.mean(np.linalg.norm(self.elbow_in_hand, axis=-1)))


def min_turn(forearm: float) -> float:
    """Radians: the least RMS spread of a hand's rotations the fit takes (module docstring),
    for a forearm of ``forearm`` metres."""
    return 2.0 * SPHERE_NOISE_M / forearm


def _turn_spread(q: np.ndarray) -> float:
    """RMS angle, radians, of rotations ``q`` (T, 4) (x, y, z, w) from their mean."""
    turns = Rotation.from_quat(q)
    return float(np.sqrt(np.mean((turns.mean().inv() * turns).magnitude() ** 2)))


def fit_arms(
    wrists: np.ndarray,
    hands: np.ndarray,
    shoulder: np.ndarray,
    upper_arm: float,
    elbow_in_hand: np.ndarray,
) -> ArmFit | WristsFree | None:
    """The shoulder and arm segments (see the module docstring) from ``wrists`` (T, 2, 3) and
    hand bone rotations ``hands`` (T, 2, 4), left and right, thorax frame, rows with anything
    unknown (NaN) left out; starting from (and drawn toward) the template's right
    ``shoulder`` (3,), ``upper_arm`` length and ``elbow_in_hand`` (2, 3). None with fewer than
    :data:`MIN_SAMPLES` usable rows, with hands that do not turn, or with a forearm out of
    :data:`FOREARM_RANGE`; :class:`WristsFree` where the model does not hold (see the module
    docstring)."""
    w = np.asarray(wrists, dtype=float)
    q = np.asarray(hands, dtype=float)
    usable = np.all(np.isfinite(w), axis=(1, 2)) & np.all(np.isfinite(q), axis=(1, 2))
    if usable.sum() < MIN_SAMPLES:
        return None
    rows = np.flatnonzero(usable)
    rows = rows[np.linspace(0, len(rows) - 1, min(len(rows), MAX_SAMPLES)).astype(int)]
    w = w[rows]
    s0 = np.asarray(shoulder, dtype=float)
    v0 = np.asarray(elbow_in_hand, dtype=float)
    lengths0 = np.linalg.norm(v0, axis=-1)
    if min(_turn_spread(q[rows, side]) for side in (0, 1)) < min_turn(float(lengths0.mean())):
        return None
    turn = Rotation.from_quat(q[rows].reshape(-1, 4)).as_matrix().reshape(-1, 2, 3, 3)
    weight = np.sqrt(min(1.0, EFFECTIVE_SAMPLES / (2 * len(w))))
    mirror = np.stack((_MIRROR, np.ones(3)))

    def parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sphere residuals (T, 2), metres, and the unit vectors (T, 2, 3) from the
        shoulder to each (mirrored) elbow, and the two ``v`` (2, 3)."""
        v = x[4:10].reshape(2, 3)
        out = (w + np.einsum("tsij,sj->tsi", turn, v)) * mirror - x[:3]
        distance = np.linalg.norm(out, axis=-1)
        return distance - x[3], out / np.maximum(distance, 1e-9)[..., None], v

    def soft(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The soft-L1 loss as a residual, ``sign(z) sqrt(2 (sqrt(1 + z^2) - 1))``, and its
        derivative."""
        root = np.sqrt(1.0 + z * z)
        g = np.sign(z) * np.sqrt(2.0 * (root - 1.0))
        small = np.abs(z) < 1e-6
        return g, np.where(small, 1.0, z / (np.where(small, 1.0, g) * root))

    def residuals(x: np.ndarray) -> np.ndarray:
        d, _, v = parts(x)
        priors = np.concatenate(
            (
                (x[:3] - s0) / SHOULDER_PRIOR_M,
                [(x[3] - upper_arm) / LENGTH_PRIOR_M],
                (np.linalg.norm(v, axis=-1) - lengths0) / LENGTH_PRIOR_M,
            )
        )
        return np.concatenate((weight * soft(d / SPHERE_NOISE_M)[0].ravel(), priors))

    def jacobian(x: np.ndarray) -> np.ndarray:
        d, u, v = parts(x)
        scale = (weight / SPHERE_NOISE_M) * soft(d / SPHERE_NOISE_M)[1]  # (T, 2)
        n = d.shape[0]
        jac = np.zeros((2 * n + 6, 10))
        data = jac[: 2 * n].reshape(n, 2, 10)
        data[..., :3] = -u * scale[..., None]
        data[..., 3] = -scale
        # d|e - S| / dv = R^T (mirror * u) for the hand's own v.
        along = np.einsum("tsji,tsj->tsi", turn, u * mirror) * scale[..., None]
        data[:, 0, 4:7] = along[:, 0]
        data[:, 1, 7:10] = along[:, 1]
        priors = jac[2 * n :]
        priors[:3, :3] = np.eye(3) / SHOULDER_PRIOR_M
        priors[3, 3] = 1.0 / LENGTH_PRIOR_M
        unit_v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
        priors[4, 4:7] = unit_v[0] / LENGTH_PRIOR_M
        priors[5, 7:10] = unit_v[1] / LENGTH_PRIOR_M
        return jac

    x0 = np.concatenate((s0, [upper_arm], v0.ravel()))
    bound = np.concatenate((np.full(3, BOUND_M), [0.0], np.full(6, BOUND_M)))
    lo, hi = x0 - bound, x0 + bound
    lo[3], hi[3] = upper_arm * UPPER_ARM_RANGE[0], upper_arm * UPPER_ARM_RANGE[1]
    x = least_squares(
        residuals, x0, jacobian, bounds=(lo, hi), x_scale=0.05, ftol=TOLERANCE, xtol=TOLERANCE
    ).x
    d = parts(x)[0].ravel()
    scatter = float(np.median(np.abs(d - np.median(d))))
    v = x[4:10].reshape(2, 3)
    length = np.linalg.norm(v, axis=-1)
    bend = np.degrees(np.arccos(np.clip(np.sum(v * v0, axis=-1) / (length * lengths0), -1, 1)))
    ratio = length / lengths0
    if scatter > MAX_SCATTER_M or np.any(bend > MAX_WRIST_HABIT_DEG):
        return WristsFree(scatter, float(bend.max()))
    if np.any(ratio < FOREARM_RANGE[0]) or np.any(ratio > FOREARM_RANGE[1]):
        return None
    return ArmFit(
        x[:3].copy(),
        float(x[3]),
        v.copy(),
        scatter,
        len(w),
    )
