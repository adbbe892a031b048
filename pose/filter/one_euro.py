"""The One Euro filter (Casiez, Roussel & Vogel, "1€ Filter: A Simple Speed-based Low-pass Filter
for Noisy Input in Interactive Systems", CHI 2012), for positions and for rotations.

A first-order low-pass filter whose cutoff rises with the signal's speed: at rest a low cutoff
(``min_cutoff``) removes jitter, in motion the cutoff ``min_cutoff + beta * |speed|`` removes lag.
The speed is itself low-passed at ``d_cutoff``.

Derivative variant: as in the authors' reference implementations (casiez/OneEuroFilter), the
speed is taken against the previous *filtered* value, ``(x_t - x̂_{t-1}) / dt``, not against the
previous raw sample. This is the variant whose output the reference ``groundTruth.csv`` holds.

Both filters work element-wise on arrays of any fixed shape (points × axes for positions,
points × 4 for quaternions), take a real timestamp with every call (variable ``dt``) and keep
their state per element: a NaN input element leaves that element's state untouched and gives NaN
out, so a point that is not seen resumes from its own last sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from fanfive.pose.body import quaternion as quat


def smoothing_factor(dt: np.ndarray, cutoff: np.ndarray) -> np.ndarray:
    """Exponential-smoothing weight ``alpha = 1 / (1 + tau / dt)``, ``tau = 1 / (2 pi cutoff)``.

    ``dt`` in seconds, ``cutoff`` in hertz (Casiez et al. 2012, eq. 2 and 3).
    """
    r = 2.0 * math.pi * cutoff * dt
    return r / (r + 1.0)


class _Params:
    """The three One Euro parameters, each a scalar or an array broadcasting to the signal."""

    def __init__(
        self, min_cutoff: ArrayLike, beta: ArrayLike, d_cutoff: ArrayLike, rate: float
    ) -> None:
        self.min_cutoff = np.asarray(min_cutoff, dtype=float)
        self.beta = np.asarray(beta, dtype=float)
        self.d_cutoff = np.asarray(d_cutoff, dtype=float)
        if (self.min_cutoff <= 0).any() or (self.d_cutoff <= 0).any() or (self.beta < 0).any():
            raise ValueError("One Euro filter needs min_cutoff > 0, d_cutoff > 0, beta >= 0")
        if not rate > 0:
            raise ValueError(f"One Euro filter needs rate > 0, got {rate}")
        self.rate = float(rate)

    def dt(self, t: float, t_prev: np.ndarray) -> np.ndarray:
        """Seconds since each element's previous sample; ``1 / rate`` where that is not > 0."""
        dt = t - t_prev
        return np.where(dt > 0, dt, 1.0 / self.rate)


class OneEuroFilter:
    """One Euro filter over an array of scalars (e.g. positions (N, 3) in metres).

    Args:
        min_cutoff: cutoff at rest, Hz. Lower removes more jitter at rest and adds lag when slow.
        beta: cutoff increase per unit of speed, Hz per (signal unit / s). Higher removes lag in
            fast motion and lets more noise through when moving (and at rest if noise is large).
        d_cutoff: cutoff of the speed estimate, Hz. Higher reacts sooner to a start of motion and
            makes the speed estimate (hence the cutoff) noisier.
        rate: nominal sample rate, Hz, used only when a sample's timestamp is not later than the
            previous one's.

    Each parameter may be an array broadcasting to the signal's shape (one per axis).
    Call with ``(x, t)``: ``x`` the new sample (NaN elements are not seen), ``t`` seconds.
    """

    def __init__(
        self,
        min_cutoff: ArrayLike = 1.0,
        beta: ArrayLike = 0.0,
        d_cutoff: ArrayLike = 1.0,
        rate: float = 60.0,
    ) -> None:
        self.params = _Params(min_cutoff, beta, d_cutoff, rate)
        self.value: np.ndarray | None = None
        """Filtered value x̂ per element; NaN where no sample has been seen since reset."""
        self.speed: np.ndarray | None = None
        """Low-passed derivative estimate per element, signal units per second."""
        self.t_prev: np.ndarray | None = None
        """Timestamp (s) of each element's last sample."""

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Forget everything, or only the elements where ``mask`` (broadcasting) is True."""
        if mask is None or self.value is None or self.speed is None or self.t_prev is None:
            self.value = self.speed = self.t_prev = None
            return
        m = np.broadcast_to(np.asarray(mask, dtype=bool), self.value.shape)
        for a in (self.value, self.speed, self.t_prev):
            a[m] = np.nan

    def __call__(
        self,
        x: ArrayLike,
        t: float,
        speed_norm: Callable[[np.ndarray], np.ndarray] = np.abs,
        axis: np.ndarray | None = None,
        across_norm: Callable[[np.ndarray], np.ndarray] | None = None,
        min_alpha: np.ndarray | None = None,
    ) -> np.ndarray:
        """Filter one sample ``x`` taken at ``t`` seconds; returns the filtered sample (a copy).

        ``speed_norm`` maps the per-element speed estimate to the magnitude that raises the
        cutoff (broadcasting to the shape). The default, ``np.abs``, is the paper's element-wise
        filter; a norm over the last axis couples the axes of a point (see ``point_filter``).

        With ``axis`` (unit vectors over the last axis, e.g. (N, 3) camera rays) and
        ``across_norm``, the step toward ``x`` is split: its part along ``axis`` is smoothed
        with the cutoff from ``speed_norm``, the part across it with the cutoff from
        ``across_norm`` (never smoothed more than the part along), so a signal whose noise
        lies along one direction is not delayed across it.

        ``min_alpha`` (broadcasting) is a floor under the smoothing factor: ``1 / n`` for the
        ``n``-th sample since a start makes the first samples a running mean, so the first
        sample's noise does not linger for ``1 / (2 pi min_cutoff)`` seconds (None: the paper's
        filter, which starts from the first sample alone).
        """
        x = np.asarray(x, dtype=float)
        if self.value is None or self.speed is None or self.t_prev is None:
            self.value = np.full(x.shape, np.nan)
            self.speed = np.full(x.shape, np.nan)
            self.t_prev = np.full(x.shape, np.nan)
        elif x.shape != self.value.shape:
            raise ValueError(f"One Euro filter got shape {x.shape}, expected {self.value.shape}")
        p = self.params
        seen = np.isfinite(x)
        first = seen & ~np.isfinite(self.value)
        cont = seen & ~first
        dt = p.dt(t, self.t_prev)
        dx = (x - self.value) / dt
        speed = self.speed + smoothing_factor(dt, p.d_cutoff) * (dx - self.speed)
        alpha = smoothing_factor(dt, p.min_cutoff + p.beta * speed_norm(speed))
        if min_alpha is not None:
            alpha = np.maximum(alpha, min_alpha)
        step = x - self.value
        if axis is None or across_norm is None:
            value = self.value + alpha * step
        else:
            alpha_across = smoothing_factor(dt, p.min_cutoff + p.beta * across_norm(speed))
            along = (step * axis).sum(axis=-1, keepdims=True) * axis
            value = self.value + alpha * along + np.maximum(alpha_across, alpha) * (step - along)
        self.value = np.where(cont, value, np.where(first, x, self.value))
        self.speed = np.where(cont, speed, np.where(first, 0.0, self.speed))
        self.t_prev = np.where(seen, t, self.t_prev)
        return np.where(seen, self.value, np.nan)


def _quats_ok(q: np.ndarray) -> np.ndarray:
    return np.isfinite(q.sum(axis=-1))


class RotationOneEuroFilter:
    """One Euro filter for rotations, on the unit-quaternion sphere.

    The low pass is a slerp from the previous filtered rotation toward the new sample by the
    smoothing factor; the derivative is the angular velocity (rad/s, world frame) of the new
    sample relative to the previous *filtered* rotation, low-passed at ``d_cutoff``; its norm is
    the speed in ``min_cutoff + beta * speed``. ``q`` and ``-q`` are the same rotation: every
    step takes the short way round, and outputs keep the sign of the previous output so the
    output quaternion never flips hemisphere.

    Args:
        min_cutoff: cutoff at rest, Hz.
        beta: cutoff increase per rad/s of angular speed, Hz·s/rad.
        d_cutoff: cutoff of the angular-velocity estimate, Hz.
        rate: nominal sample rate, Hz, for samples whose timestamp is not later than the last.

    Call with ``(q, t)``: ``q`` (..., 4) quaternions (x, y, z, w), rows with any NaN not seen.
    """

    def __init__(
        self,
        min_cutoff: float = 1.0,
        beta: float = 0.0,
        d_cutoff: float = 1.0,
        rate: float = 60.0,
    ) -> None:
        self.params = _Params(min_cutoff, beta, d_cutoff, rate)
        self.value: np.ndarray | None = None
        """Filtered quaternions (..., 4), NaN rows where nothing seen since reset."""
        self.angular_velocity: np.ndarray | None = None
        """Low-passed angular velocity (..., 3), rad/s, world frame."""
        self.t_prev: np.ndarray | None = None
        """Timestamp (s) of each rotation's last sample, shape (...)."""

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Forget everything, or only the rotations where ``mask`` (shape (...)) is True."""
        if mask is None or self.value is None or self.angular_velocity is None:
            self.value = self.angular_velocity = self.t_prev = None
            return
        m = np.broadcast_to(np.asarray(mask, dtype=bool), self.value.shape[:-1])
        self.value[m] = np.nan
        self.angular_velocity[m] = np.nan
        if self.t_prev is not None:
            self.t_prev[m] = np.nan

    def __call__(self, q: ArrayLike, t: float) -> np.ndarray:
        """Filter quaternions ``q`` (..., 4) taken at ``t`` seconds; returns filtered (..., 4)."""
        quats = np.asarray(q, dtype=float)
        if quats.shape[-1:] != (4,):
            raise ValueError(f"rotation filter needs (..., 4) quaternions, got {quats.shape}")
        if self.value is None or self.angular_velocity is None or self.t_prev is None:
            self.value = np.full(quats.shape, np.nan)
            self.angular_velocity = np.full((*quats.shape[:-1], 3), np.nan)
            self.t_prev = np.full(quats.shape[:-1], np.nan)
        elif quats.shape != self.value.shape:
            raise ValueError(
                f"rotation filter got shape {quats.shape}, expected {self.value.shape}"
            )
        seen = _quats_ok(quats)
        if not seen.any():
            return np.full(quats.shape, np.nan)
        first = seen & ~_quats_ok(self.value)
        cont = (seen & ~first)[..., None]
        p = self.params
        prev = self.value
        quats = quats / quat.norm(quats)
        dt = p.dt(t, self.t_prev)
        delta = quat.to_rotvec(quat.multiply(quats, quat.conjugate(prev)))  # short way, world
        omega = self.angular_velocity
        omega = omega + smoothing_factor(dt, p.d_cutoff)[..., None] * (
            delta / dt[..., None] - omega
        )
        cutoff = p.min_cutoff + p.beta * quat.norm(omega)[..., 0]
        out = quat.multiply(quat.from_rotvec(smoothing_factor(dt, cutoff)[..., None] * delta), prev)
        out = np.where((out * prev).sum(axis=-1, keepdims=True) < 0, -out, out)
        fresh = first[..., None]
        self.value = np.where(cont, out, np.where(fresh, quats, prev))
        self.angular_velocity = np.where(cont, omega, np.where(fresh, 0.0, self.angular_velocity))
        self.t_prev = np.where(seen, t, self.t_prev)
        return np.where(seen[..., None], self.value, np.nan)
