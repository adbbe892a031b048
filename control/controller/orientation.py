"""Which way each copy of the avatar faces: its body yaw turns toward its participant and its head
looks at the participant's head (the seed paper turns both toward the participant), smoothed
and speed-limited, the head's yaw limited relative to the body.

Angles are radians in the world frame (y up, left-handed): yaw about +y, positive turning +z
toward +x, so yaw ``a`` faces (sin a, 0, cos a); head pitch about the head's x axis, positive
looking down. Each angle moves toward its goal by first-order smoothing with time constant
``tau`` (exact for any frame time) and at most ``max_speed * dt`` per frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership, row_blocks

from .interaction import CopyFrames

TAU = 2 * math.pi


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


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    # float32 trigonometry: about 1e-7 rad, and several times faster than float64 here.
    return np.arctan2(y.astype(np.float32), x.astype(np.float32)).astype(float)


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
    gain = 1.0 if tau == 0 else -math.expm1(-dt / tau)
    return current + np.clip(err * gain, -max_speed * dt, max_speed * dt)


class OrientationController:
    """Body yaw (N,), head yaw relative to the body (N,) and head pitch (N,), row-aligned.

    A joining copy starts already facing its participant (body and head).
    """

    def __init__(self, limits: OrientationLimits | None = None) -> None:
        self.limits = limits or OrientationLimits()
        self.reset()

    def reset(self) -> None:
        self.body_yaw = np.zeros(0)
        self.head_yaw = np.zeros(0)
        self.head_pitch = np.zeros(0)

    def _head_goal(
        self, frames: CopyFrames, to_head: np.ndarray, head_offset: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Head yaw relative to the body and pitch that look at the participant's head, within
        the limits; ``to_head`` (3, N) from root to participant's head, ``head_offset`` (3,)
        the copy's head in its own frame."""
        lim = self.limits
        c, s = frames.cos, frames.sin
        lx, ly, lz = head_offset
        hx = to_head[0] - (c * lx + s * lz)
        hz = to_head[2] - (c * lz - s * lx)
        yaw = _atan2(hx, hz)
        pitch = _atan2(ly - to_head[1], np.sqrt(hx * hx + hz * hz))
        rel = np.clip(wrap_angle(yaw - frames.yaw), -lim.head_yaw_limit, lim.head_yaw_limit)
        return rel, np.clip(pitch, -lim.head_pitch_limit, lim.head_pitch_limit)

    def apply(
        self,
        change: Membership,
        joined_roots: np.ndarray,
        joined_heads: np.ndarray,
        head_offset: np.ndarray,
    ) -> None:
        """Drop left rows, append joiners facing their participant: ``joined_roots`` and
        ``joined_heads`` (k, 3) world, ``head_offset`` (3,) the copy's head in its frame."""
        to_head = (joined_heads - joined_roots).T
        frames = CopyFrames(joined_roots, _atan2(to_head[0], to_head[2]))
        rel, pitch = self._head_goal(frames, to_head, head_offset)
        self.body_yaw = np.concatenate([self.body_yaw[change.keep], frames.yaw])
        self.head_yaw = np.concatenate([self.head_yaw[change.keep], rel])
        self.head_pitch = np.concatenate([self.head_pitch[change.keep], pitch])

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
        body, cos, sin = np.empty(n), np.empty(n), np.empty(n)
        for b in row_blocks(n):
            look = None if gaze is None else gaze[b]
            frames = self._update_rows(b, dt, roots[b], participant_head[b], look, head_offset)
            body[b], cos[b], sin[b] = frames.yaw, frames.cos, frames.sin
        return CopyFrames(roots, body, cos, sin)

    def _update_rows(
        self,
        rows: slice,
        dt: float,
        roots: np.ndarray,
        participant_head: np.ndarray,
        gaze: np.ndarray | None,
        head_offset: np.ndarray,
    ) -> CopyFrames:
        lim = self.limits
        to_head = np.empty((3, len(roots)))
        np.subtract(participant_head[:, 0], roots[:, 0], out=to_head[0])
        np.subtract(participant_head[:, 1], roots[:, 1], out=to_head[1])
        np.subtract(participant_head[:, 2], roots[:, 2], out=to_head[2])
        goal = _atan2(to_head[0], to_head[2])
        body = _approach(self.body_yaw[rows], goal, dt, lim.body_tau, lim.body_max_speed)
        self.body_yaw[rows] = wrap_angle(body)
        frames = CopyFrames(roots, self.body_yaw[rows])
        if gaze is not None:
            to_head = (gaze - roots).T
        rel, pitch = self._head_goal(frames, to_head, head_offset)
        self.head_yaw[rows] = np.clip(
            _approach(self.head_yaw[rows], rel, dt, lim.head_tau, lim.head_max_speed, False),
            -lim.head_yaw_limit,
            lim.head_yaw_limit,
        )
        self.head_pitch[rows] = _approach(
            self.head_pitch[rows], pitch, dt, lim.head_tau, lim.head_max_speed, False
        )
        return frames
