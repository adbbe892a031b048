"""Lost points and impossible jumps: predict briefly, hold with fading confidence, then give up;
blend back in when the point returns. Vectorised over points (N, usually the six).

A point whose measurement is missing (NaN, confidence 0) or rejected by a gate is *missing*:

1. for up to ``predict_s`` seconds it moves on at its last velocity (constant-velocity
   extrapolation), never further than ``predict_max_m`` from where it was last seen;
2. then it holds still; its confidence falls linearly from the last measured confidence to 0
   at ``predict_s + hold_s`` seconds after the last measurement;
3. after that it is NaN with confidence 0 (the convention for a point not seen).

When it returns within that time, the output does not snap to the measurement: the difference
between where the point was being reported and the new filtered position is an offset that fades
to zero (a smoothstep) over ``|offset| / blend_speed`` seconds counted from the last accepted
measurement (when the miss began to build up), for position and rotation alike. The output thus
closes its miss at no more than 1.5 times ``blend_speed`` (the smoothstep's steepest slope)
averaged over the whole gap: a miss below about ``blend_speed`` times the gap is closed on the
return frame, a larger one over the next frames without a visible jump. Counting from the last
report instead held a stale offset on measured frames after every gap longer than a frame (on
the webcam family a fast hand's return frame read 50-100 mm off where its raw measurement read
3-30 mm). A point that returns after having gone NaN starts afresh at its
measurement.

The gates reject a measurement that moved further from the expected position than a body can in
the time since the last accepted one (``max_speed * elapsed + slack``), e.g. one marker taken for
another, or whose rotation turned further than ``max_rate * elapsed + slack`` (a PnP flip). The
allowance grows with the time since the last accepted measurement, so a wrong measurement that
persists longer than ``(jump - slack) / max_speed`` is accepted (a real move could do that).
"""

from __future__ import annotations

import numpy as np

from fanfive.pose.body import quaternion as quat

from .one_euro import smoothing_factor


def velocity_gate(
    jump: np.ndarray, elapsed: np.ndarray, max_speed: float, slack: float | np.ndarray
) -> np.ndarray:
    """(N,) True where the distance ``jump`` (N,) in metres between a measurement and where it
    was expected is within ``max_speed * elapsed + slack``, or is NaN (nothing to compare).
    ``elapsed`` (N,) seconds since the last accepted measurement, ``max_speed`` m/s, ``slack``
    metres, scalar or (N,) (covers measurement noise)."""
    return ~(jump > max_speed * _known(elapsed) + slack)


def angular_gate(
    measured: np.ndarray,
    expected: np.ndarray,
    elapsed: np.ndarray,
    max_rate: float,
    slack: float,
) -> np.ndarray:
    """(N,) True where quaternion ``measured`` (N, 4, x y z w) is within
    ``max_rate * elapsed + slack`` radians of ``expected``, or either is NaN. ``max_rate`` rad/s."""
    cos_half = np.abs((measured * expected).sum(axis=-1))
    cos_half /= np.linalg.norm(measured, axis=-1) * np.linalg.norm(expected, axis=-1)
    angle = 2.0 * np.arccos(np.clip(cos_half, 0.0, 1.0))
    return ~(angle > max_rate * _known(elapsed) + slack)


def _known(x: np.ndarray) -> np.ndarray:
    """``x`` with NaN as 0."""
    return np.where(np.isnan(x), 0.0, x)


def _fade(u: np.ndarray) -> np.ndarray:
    """Smoothstep from 1 at u <= 0 down to 0 at u >= 1, zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)


class DropoutBridge:
    """Carries N points across missing measurements (see the module docstring).

    Args:
        n_points: number of points N.
        predict_s: longest constant-velocity extrapolation, s.
        predict_max_m: longest distance extrapolated, m.
        hold_s: time held still after extrapolating, s, before the point becomes NaN.
        blend_speed: m/s, how fast the offset of a returning point (reported minus measured
            position) fades: over ``|offset| / blend_speed`` s from the last accepted
            measurement; the smoothstep peaks at 1.5 times this speed.
        velocity_cutoff: cutoff of the low pass on the output's velocity used to extrapolate, Hz.

    State (all (N, ...) arrays, NaN where unknown): ``position``, ``rotation`` and ``velocity``
    reported last, ``t_seen`` time of the last accepted measurement, ``confidence_seen``,
    ``offset``/``rotation_offset`` of an ongoing blend that started at ``t_return`` (the last
    accepted measurement before the return) and lasts ``blend_time``.
    """

    def __init__(
        self,
        n_points: int,
        predict_s: float,
        predict_max_m: float,
        hold_s: float,
        blend_speed: float,
        velocity_cutoff: float,
    ) -> None:
        if min(predict_s, predict_max_m, hold_s) < 0 or blend_speed <= 0 or velocity_cutoff <= 0:
            raise ValueError("dropout times and distances must be >= 0 (blend_speed, cutoff > 0)")
        self.n = n_points
        self.predict_s = predict_s
        self.predict_max_m = predict_max_m
        self.lost_after_s = predict_s + hold_s
        self.blend_speed = blend_speed
        self.velocity_cutoff = velocity_cutoff
        self.reset()

    def reset(self) -> None:
        """Forget all points."""
        n = self.n
        self.position = np.full((n, 3), np.nan)
        self.rotation = np.full((n, 4), np.nan)
        self.velocity = np.zeros((n, 3))
        self.anchor = np.full((n, 3), np.nan)
        """Position reported at ``t_seen``, where extrapolation starts."""
        self.t_seen = np.full(n, np.nan)
        self.t_prev = np.nan
        self.confidence_seen = np.zeros(n)
        self.missing = np.zeros(n, dtype=bool)
        """True while a point is being extrapolated or held (not yet NaN)."""
        self.offset = np.zeros((n, 3))
        self.rotation_offset = np.zeros((n, 3))
        self.t_return = np.full(n, -np.inf)
        self.blend_time = np.ones(n)
        self.tracked = np.zeros(n, dtype=bool)
        """True for points with a reported position (seen, extrapolated or held)."""
        self._expected: tuple[float, np.ndarray | None] = (np.nan, None)

    def elapsed(self, t: float) -> np.ndarray:
        """(N,) seconds since each point's last accepted measurement, >= 0 (NaN if none)."""
        return np.maximum(t - self.t_seen, 0.0)

    def expected(self, t: float) -> np.ndarray:
        """(N, 3) where each point is reported at ``t`` if it is not measured: its last position
        extrapolated at constant velocity for at most ``predict_s`` / ``predict_max_m``."""
        at, known = self._expected
        if at == t and known is not None:
            return known
        run = np.minimum(_known(self.elapsed(t)), self.predict_s)
        step = self.velocity * run[:, None]
        length = quat.norm(step)
        step *= np.minimum(1.0, self.predict_max_m / np.maximum(length, 1e-12))
        expected = self.anchor + step
        self._expected = (t, expected)
        return expected

    def expected_measurement(self, t: float) -> np.ndarray:
        """(N, 3) where each point's next measurement is expected at ``t``: :meth:`expected`
        without the part of an ongoing blend-in still to fade (what the gates compare with)."""
        return self.expected(t) - self.offset * self._fade(t)

    def _fade(self, t: float) -> np.ndarray:
        """(N, 1) fraction of each point's blend-in offset still to fade at ``t``."""
        return _fade((t - self.t_return) / self.blend_time)[:, None]

    def update(
        self,
        t: float,
        filtered: np.ndarray,
        filtered_rotation: np.ndarray,
        accepted: np.ndarray,
        confidence: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Report the points at ``t`` seconds.

        Args:
            filtered: (N, 3) filtered positions, metres; used where ``accepted``.
            filtered_rotation: (N, 4) filtered quaternions (x, y, z, w), NaN rows if unknown.
            accepted: (N,) the point was measured and passed the gates.
            confidence: (N,) measurement confidence in [0, 1].

        Returns:
            positions (N, 3), rotations (N, 4), confidence (N,); NaN / 0 for lost points.
        """
        accepted = np.asarray(accepted, dtype=bool)
        expected = self.expected(t)
        returning = accepted & self.missing
        if returning.any():
            self.offset[returning] = (expected - filtered)[returning]
            turn = quat.to_rotvec(quat.multiply(self.rotation, quat.conjugate(filtered_rotation)))
            self.rotation_offset[returning] = np.where(np.isnan(turn), 0.0, turn)[returning]
            self.t_return[returning] = self.t_seen[returning]
            miss = np.sqrt((self.offset * self.offset).sum(axis=-1))
            self.blend_time[returning] = np.maximum(miss / self.blend_speed, 1e-9)[returning]
        fresh = accepted & ~self.tracked
        self.t_return[fresh] = -np.inf

        fade = self._fade(t)
        pos = filtered + self.offset * fade
        rot = filtered_rotation
        if (fade > 0).any():
            turned = quat.multiply(quat.from_rotvec(self.rotation_offset * fade), rot)
            rot = np.where((turned * rot).sum(axis=-1, keepdims=True) < 0, -turned, turned)

        elapsed = self.elapsed(t)
        kept = ~accepted & (elapsed < self.lost_after_s) & self.tracked
        if not np.all(accepted):
            pos = np.where(accepted[:, None], pos, np.where(kept[:, None], expected, np.nan))
            rot = np.where(accepted[:, None], rot, np.where(kept[:, None], self.rotation, np.nan))
            left = 1.0 - np.minimum(elapsed / self.lost_after_s, 1.0)
            confidence = np.where(
                accepted, confidence, np.where(kept, self.confidence_seen * left, 0)
            )

        dt = t - self.t_prev
        if dt > 0:
            a = smoothing_factor(np.asarray(dt), np.asarray(self.velocity_cutoff))
            moved = (pos - self.position) / dt
            both = accepted & np.isfinite(moved.sum(axis=-1))
            self.velocity[both] += a * (moved[both] - self.velocity[both])
        self.velocity[np.isnan(pos[:, 0])] = 0.0
        self.anchor[accepted] = pos[accepted]
        self.t_seen[accepted] = t
        self.confidence_seen[accepted] = confidence[accepted]
        self.missing = kept
        self.position, self.rotation, self.t_prev = pos, rot, t
        self.tracked = np.isfinite(pos.sum(axis=-1))
        self._expected = (np.nan, None)
        return pos.copy(), rot.copy(), confidence
