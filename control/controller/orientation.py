"""Which way each copy of the avatar faces: its body yaw turns toward its participant and its head
looks at the participant's head (the seed paper turns both toward the participant), smoothed
and speed-limited, the head's yaw limited relative to the body.

Angles are radians in the world frame (y up, left-handed): yaw about +y, positive turning +z
toward +x, so yaw ``a`` faces (sin a, 0, cos a); head pitch about the head's x axis, positive
looking down. Each angle moves toward its goal by first-order smoothing with time constant
``tau`` (exact for any frame time) and at most ``max_speed * dt`` per frame.

Per frame every copy is turned by one compiled pass over the rows (:func:`_turn`: the body's
goal and step, its facing's cosine and sine, the head's goal and step), with the double-
precision atan2 and sine / cosine of :mod:`.angles`; :func:`_approach` and :func:`wrap_angle` are
the same steps on arrays. The pass measures each goal from the facing itself (the angle of the
goal's direction turned into the copy's frame, already in [-pi, pi]), and turns the facing's
cosine and sine by the frame's step (a short polynomial while the steps stay within pi / 4, as
they do at any frame rate over 3 fps) rather than taking them afresh from the new yaw: the same
angles to within rounding, at half the cost of the range-reduced sine and cosine (the pair then
carries its rounding from frame to frame, about 1e-16 a frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership

from .angles import atan2, cos_sin_rows, round_half_even, sin_cos, small_sin_cos
from .interaction import CopyFrames
from .rows import POINTS, points3

TAU = 2 * math.pi
_PER_TURN = 1 / TAU


@dataclass(frozen=True)
class OrientationLimits:
    """Smoothing and limits (seconds, radians, radians per second).

    Defaults: the body turns like a person stepping round (0.3 s, at most 120 °/s); the head is
    quicker (0.12 s, 300 °/s) and turns at most 70 ° from the body and 45 ° up or down, about
    the comfortable range of the human neck.
    """

    body_tau: float = 0.3
    body_max_speed: float = math.radians(120)
    head_tau: float = 0.12
    head_max_speed: float = math.radians(300)
    head_yaw_limit: float = math.radians(70)
    head_pitch_limit: float = math.radians(45)

    def __post_init__(self) -> None:
        for name in ("body_tau", "head_tau"):
            if not getattr(self, name) >= 0:
                raise InputError(f"orientation {name} must be >= 0")
        for name in ("body_max_speed", "head_max_speed", "head_yaw_limit", "head_pitch_limit"):
            if not getattr(self, name) > 0:
                raise InputError(f"orientation {name} must be > 0")
        for name in ("head_yaw_limit", "head_pitch_limit"):
            if not getattr(self, name) <= math.pi / 2:
                raise InputError(f"orientation {name} must be at most pi/2 (90 degrees)")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi]."""
    a = np.asarray(a)
    return a - TAU * np.round(a / TAU)


def yaw_pitch_quaternion(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) (x, y, z, w) of pitch about x, then yaw about world y
    (scipy's ``Rotation.from_euler("YX", [yaw, pitch])``)."""
    sy, cy = np.sin(yaw / 2), np.cos(yaw / 2)
    sx, cx = np.sin(pitch / 2), np.cos(pitch / 2)
    return np.stack([cy * sx, cx * sy, -sy * sx, cy * cx], axis=-1)


def _approach(
    current: np.ndarray,
    goal: np.ndarray,
    dt: float,
    tau: float,
    max_speed: float,
    wrap: bool = True,
) -> np.ndarray:
    """``current`` moved toward ``goal``; ``wrap=False`` for angles both within +-pi/2 (the
    head's, relative to the body), whose difference needs no wrapping."""
    err = goal - current
    if wrap:
        err = wrap_angle(err)
    return current + np.clip(err * _gain(dt, tau), -max_speed * dt, max_speed * dt)


def _gain(dt: float, tau: float) -> float:
    """The share of the way to the goal first-order smoothing covers in ``dt`` seconds."""
    return 1.0 if tau == 0 else -math.expm1(-dt / tau)


@njit(inline="always", error_model="numpy")
def _wrap(a: float) -> float:
    # (a product, not a / TAU: a division by a constant stays a division, the dearest
    # operation in these loops)
    return a - TAU * round_half_even(a * _PER_TURN)


@njit(inline="always", error_model="numpy")
def _clip(a: float, limit: float) -> float:
    return min(max(a, -limit), limit)


@njit(inline="always", error_model="numpy")
def _head_goal(
    yaw: float,
    c: float,
    s: float,
    to: tuple[float, float, float],
    offset: tuple[float, float, float],
    yaw_limit: float,
    pitch_limit: float,
) -> tuple[float, float]:
    """Head yaw relative to the body (facing ``yaw``, its cosine ``c`` and sine ``s``) and
    pitch that look at ``to`` (from the root, world axes) from the copy's head at ``offset``
    (its own frame), within the limits."""
    lx, ly, lz = offset
    hx = to[0] - (c * lx + s * lz)
    hz = to[2] - (c * lz - s * lx)
    rel = _clip(_wrap(atan2(hx, hz) - yaw), yaw_limit)
    return rel, _clip(atan2(ly - to[1], math.sqrt(hx * hx + hz * hz)), pitch_limit)


_ROWS = types.float64[::1]
_LIMITS = types.float64[::1]  # body gain, body step, head gain, head step, yaw and pitch limits


@njit(
    types.void(
        POINTS,
        POINTS,
        POINTS,
        _ROWS,
        _LIMITS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        _ROWS,
        types.float64[:, ::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _turn(
    roots: np.ndarray,
    heads: np.ndarray,
    gaze: np.ndarray,
    offset: np.ndarray,
    limits: np.ndarray,
    body: np.ndarray,
    body_cos: np.ndarray,
    body_sin: np.ndarray,
    head_yaw: np.ndarray,
    head_pitch: np.ndarray,
    new_body: np.ndarray,
    new_head_yaw: np.ndarray,
    new_head_pitch: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """One frame of every row: the body (``body``, its ``body_cos`` and ``body_sin`` ->
    ``new_body``, wrapped, ``cos`` and ``sin``) turned toward ``heads``, then the head
    (``head_yaw``, ``head_pitch`` -> the new ones) toward ``gaze``; ``scratch`` (2, N) holds the
    goals between the loops (a kept buffer: a fresh one each frame costs more in page faults
    than the loops themselves at 100,000)."""
    body_gain, body_step, head_gain, head_step, yaw_limit, pitch_limit = (
        limits[0],
        limits[1],
        limits[2],
        limits[3],
        limits[4],
        limits[5],
    )
    lx, ly, lz = offset[0], offset[1], offset[2]
    # Flat views indexed 3 i + axis, and simple loops through two scratch rows: so numba
    # vectorises each loop (it does not with [i, axis], nor all of it in one loop).
    r, h, g = roots.ravel(), heads.ravel(), gaze.ravel()
    n = body.shape[0]
    goal, pitch = scratch[0], scratch[1]
    for i in range(n):  # the body's goal, from its facing: (x, z) turned by -yaw
        dx, dz, c, s = h[3 * i] - r[3 * i], h[3 * i + 2] - r[3 * i + 2], body_cos[i], body_sin[i]
        goal[i] = atan2(dx * c - dz * s, dz * c + dx * s)
    if body_step <= math.pi / 4:  # every step within the polynomials' range
        for i in range(n):
            step = _clip(goal[i] * body_gain, body_step)
            new_body[i] = _wrap(body[i] + step)
            ds, dc = small_sin_cos(step)
            c, s = body_cos[i], body_sin[i]
            cos[i], sin[i] = c * dc - s * ds, s * dc + c * ds
    else:
        for i in range(n):
            yaw = _wrap(body[i] + _clip(goal[i] * body_gain, body_step))
            new_body[i] = yaw
            sin[i], cos[i] = sin_cos(yaw)
    for i in range(n):  # the head's goals: its yaw from the new facing, its pitch
        c, s = cos[i], sin[i]
        hx = (g[3 * i] - r[3 * i]) - (c * lx + s * lz)
        hz = (g[3 * i + 2] - r[3 * i + 2]) - (c * lz - s * lx)
        goal[i] = atan2(hx * c - hz * s, hz * c + hx * s)
        pitch[i] = atan2(ly - (g[3 * i + 1] - r[3 * i + 1]), math.sqrt(hx * hx + hz * hz))
    for i in range(n):
        rel = _clip(goal[i], yaw_limit)
        yaw_step = head_yaw[i] + _clip((rel - head_yaw[i]) * head_gain, head_step)
        goal_pitch = _clip(pitch[i], pitch_limit)
        new_head_yaw[i] = _clip(yaw_step, yaw_limit)
        new_head_pitch[i] = head_pitch[i] + _clip(
            (goal_pitch - head_pitch[i]) * head_gain, head_step
        )


@njit(
    types.void(POINTS, POINTS, _ROWS, _LIMITS, _ROWS, _ROWS, _ROWS, _ROWS, _ROWS),
    cache=True,
    error_model="numpy",
)
def _face(
    roots: np.ndarray,
    heads: np.ndarray,
    offset: np.ndarray,
    limits: np.ndarray,
    body: np.ndarray,
    body_cos: np.ndarray,
    body_sin: np.ndarray,
    head_yaw: np.ndarray,
    head_pitch: np.ndarray,
) -> None:
    """Rows facing ``heads`` from ``roots``, body (its yaw, cosine and sine) and head, at once
    (joiners)."""
    off = (offset[0], offset[1], offset[2])
    for i in range(body.shape[0]):
        to = (heads[i, 0] - roots[i, 0], heads[i, 1] - roots[i, 1], heads[i, 2] - roots[i, 2])
        yaw = atan2(to[0], to[2])
        s, c = sin_cos(yaw)
        body[i], body_cos[i], body_sin[i] = yaw, c, s
        head_yaw[i], head_pitch[i] = _head_goal(yaw, c, s, to, off, limits[4], limits[5])


class OrientationController:
    """Body yaw (N,), its cosine and sine (N,), head yaw relative to the body (N,) and head
    pitch (N,), row-aligned: new arrays each update, never changed afterwards (a frame's outputs
    may keep them).

    A joining copy starts already facing its participant (body and head).
    """

    def __init__(self, limits: OrientationLimits | None = None) -> None:
        self.limits = limits or OrientationLimits()
        self._limits_of: tuple[float, np.ndarray] | None = None
        self._scratch = np.empty((2, 0))
        self.reset()

    def reset(self) -> None:
        self.set_angles(np.zeros(0), np.zeros(0), np.zeros(0))

    def set_angles(
        self, body_yaw: np.ndarray, head_yaw: np.ndarray, head_pitch: np.ndarray
    ) -> None:
        """Every row's angles (N,) radians at once, the facing's cosine and sine from them."""
        self.body_yaw = np.ascontiguousarray(body_yaw, dtype=float)
        self.body_cos, self.body_sin = np.empty((2, len(self.body_yaw)))
        cos_sin_rows(self.body_yaw, self.body_cos, self.body_sin)
        self.head_yaw = np.ascontiguousarray(head_yaw, dtype=float)
        self.head_pitch = np.ascontiguousarray(head_pitch, dtype=float)

    def _limits(self, dt: float) -> np.ndarray:
        """The kernels' gains and limits for a frame of ``dt`` seconds (the last frame's
        again when its ``dt`` was the same, as it is at a steady frame rate)."""
        if self._limits_of is not None and self._limits_of[0] == dt:
            return self._limits_of[1]
        lim = self.limits
        limits = np.array(
            [
                _gain(dt, lim.body_tau),
                lim.body_max_speed * dt,
                _gain(dt, lim.head_tau),
                lim.head_max_speed * dt,
                lim.head_yaw_limit,
                lim.head_pitch_limit,
            ]
        )
        self._limits_of = (dt, limits)
        return limits

    def apply(
        self,
        change: Membership,
        joined_roots: np.ndarray,
        joined_heads: np.ndarray,
        head_offset: np.ndarray,
    ) -> None:
        """Drop left rows, append joiners facing their participant: ``joined_roots`` and
        ``joined_heads`` (k, 3) world, ``head_offset`` (3,) the copy's head in its frame."""
        k = len(joined_roots)
        body, cos, sin, head_yaw, head_pitch = np.empty((5, k))
        _face(
            points3(joined_roots),
            points3(joined_heads),
            _offset(head_offset),
            self._limits(0.0),
            body,
            cos,
            sin,
            head_yaw,
            head_pitch,
        )
        self.body_yaw = np.concatenate([self.body_yaw[change.keep], body])
        self.body_cos = np.concatenate([self.body_cos[change.keep], cos])
        self.body_sin = np.concatenate([self.body_sin[change.keep], sin])
        self.head_yaw = np.concatenate([self.head_yaw[change.keep], head_yaw])
        self.head_pitch = np.concatenate([self.head_pitch[change.keep], head_pitch])

    def update(
        self,
        dt: float,
        roots: np.ndarray,
        participant_head: np.ndarray,
        head_offset: np.ndarray,
        gaze: np.ndarray | None = None,
    ) -> CopyFrames:
        """Turn each body toward its participant's head, then each head to look at it (or at
        ``gaze``, (N, 3) world, when given), over ``dt`` seconds; ``roots``,
        ``participant_head`` (N, 3) world, ``head_offset`` (3,) the copy's head in its frame.
        Returns the copies' facing frames after the turn."""
        n = len(roots)
        body, head_yaw, head_pitch, cos, sin = np.empty((5, n))
        heads = points3(participant_head)
        if self._scratch.shape[1] != n:
            self._scratch = np.empty((2, n))
        _turn(
            points3(roots),
            heads,
            heads if gaze is None else points3(gaze),
            _offset(head_offset),
            self._limits(dt),
            self.body_yaw,
            self.body_cos,
            self.body_sin,
            self.head_yaw,
            self.head_pitch,
            body,
            head_yaw,
            head_pitch,
            cos,
            sin,
            self._scratch,
        )
        # New arrays every frame: a frame's angles stay as they were after the next update.
        self.body_yaw, self.head_yaw, self.head_pitch = body, head_yaw, head_pitch
        self.body_cos, self.body_sin = cos, sin
        return CopyFrames(roots, body, cos, sin)


def _offset(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).reshape(3)
