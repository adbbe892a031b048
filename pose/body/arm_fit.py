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

It needs the hands' rotations; from positions alone (a pose model's points) nothing here
applies and the template stays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from . import quaternion as quat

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
_MIRROR = np.array([-1.0, 1.0, 1.0])


@dataclass(frozen=True)
class ArmFit:
    """What :func:`fit_arms` found, metres, thorax frame (see the module docstring).

    Attributes:
        shoulder: (3,) the right shoulder (the left one is its mirror image).
        upper_arm: the upper arm's length.
        elbow_in_hand: (2, 3) left, right: the elbow from the wrist in the hand's rest frame.
        scatter: the sphere residuals' median absolute deviation.
        samples: the frames fitted.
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


def fit_arms(
    wrists: np.ndarray,
    hands: np.ndarray,
    shoulder: np.ndarray,
    upper_arm: float,
    elbow_in_hand: np.ndarray,
) -> ArmFit | None:
    """The shoulder and arm segments (see the module docstring) from ``wrists`` (T, 2, 3) and
    hand bone rotations ``hands`` (T, 2, 4), left and right, thorax frame, rows with anything
    unknown (NaN) left out; starting from (and drawn toward) the template's right
    ``shoulder`` (3,), ``upper_arm`` length and ``elbow_in_hand`` (2, 3). None with fewer than
    :data:`MIN_SAMPLES` usable rows."""
    w = np.asarray(wrists, dtype=float)
    q = np.asarray(hands, dtype=float)
    usable = np.all(np.isfinite(w), axis=(1, 2)) & np.all(np.isfinite(q), axis=(1, 2))
    if usable.sum() < MIN_SAMPLES:
        return None
    w, q = w[usable], quat.normalize(q[usable])
    s0 = np.asarray(shoulder, dtype=float)
    v0 = np.asarray(elbow_in_hand, dtype=float)
    lengths0 = np.linalg.norm(v0, axis=-1)
    weight = np.sqrt(min(1.0, EFFECTIVE_SAMPLES / (2 * len(w))))
    mirror = np.stack((_MIRROR, np.ones(3)))

    def sphere(x: np.ndarray) -> np.ndarray:
        elbows = (w + quat.rotate(q, x[4:10].reshape(2, 3))) * mirror
        return (np.linalg.norm(elbows - x[:3], axis=-1) - x[3]).ravel()

    def residuals(x: np.ndarray) -> np.ndarray:
        d = sphere(x) / SPHERE_NOISE_M
        soft = np.sign(d) * np.sqrt(2.0 * (np.sqrt(1.0 + d * d) - 1.0))
        v_lengths = np.linalg.norm(x[4:10].reshape(2, 3), axis=-1)
        priors = np.concatenate(
            (
                (x[:3] - s0) / SHOULDER_PRIOR_M,
                [(x[3] - upper_arm) / LENGTH_PRIOR_M],
                (v_lengths - lengths0) / LENGTH_PRIOR_M,
            )
        )
        return np.concatenate((weight * soft, priors))

    x0 = np.concatenate((s0, [upper_arm], v0.ravel()))
    bound = np.concatenate((np.full(3, BOUND_M), [0.0], np.full(6, BOUND_M)))
    lo, hi = x0 - bound, x0 + bound
    lo[3], hi[3] = upper_arm * UPPER_ARM_RANGE[0], upper_arm * UPPER_ARM_RANGE[1]
    x = least_squares(residuals, x0, bounds=(lo, hi), x_scale=0.05).x
    d = sphere(x)
    return ArmFit(
        x[:3].copy(),
        float(x[3]),
        x[4:10].reshape(2, 3).copy(),
        float(np.median(np.abs(d - np.median(d)))),
        len(w),
    )
