"""The last guard of human hand speeds: no copy's hand moves faster than a limit between two
frames unless the performer's own hand does.

The minimum-jerk tracker plans every sub-movement under the limit already
(:func:`~.minimum_jerk.limited_durations`); what an interaction adds on top of the tracked point,
driven by the performer's hand exactly (a tap's lift, a stroke, a shake, the high-five's push),
moves as fast as the performer does, and the two together could still pass the limit. This
guard bounds each row's step over a frame in the world frame: with the copy turning by dyaw
about its (fixed) root, a hand at horizontal distance r from the root moves at most
``|step in the copy's frame| + |dyaw| r`` in the world, so a copy-frame step longer than
``max(max_speed, the performer's hand speed over the same frame, world frame) * dt - |dyaw| r``
is shortened to that length along the same direction (exact in copy frames, cheap: no frame
conversions); the hand catches up in the next frames. It rarely acts (the tracker keeps the sum
under the limit except when the performer-driven part is fast), and then the path it makes
depends on the frame times, as any speed clamp does. One compiled pass over the rows
(:func:`_limit_rows`) clamps; the frame's hands and yaws are kept (not copied) for the next.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership


class SpeedGuard:
    """Row-aligned hands (copy frames) and yaws of the last frame, and the clamp."""

    def __init__(self, max_speed: float) -> None:
        if not (max_speed > 0 and math.isfinite(max_speed)):
            raise InputError(f"max_speed must be a positive speed in m/s, got {max_speed}")
        self.max_speed = float(max_speed)
        self.reset()

    def reset(self) -> None:
        self.last = np.zeros((0, 3))
        self.last_yaw = np.zeros(0)
        self._t: float | None = None
        self._performer: tuple[float, float, float] | None = None
        self.clamped = 0
        """Row-frames shortened since the last reset (for diagnostics)."""

    def apply(self, change: Membership) -> None:
        """Drop left rows; joiners have no last position (their first frame is not clamped)."""
        k = change.n_joined
        self.last = np.concatenate([self.last[change.keep], np.full((k, 3), np.nan)])
        self.last_yaw = np.concatenate([self.last_yaw[change.keep], np.full(k, np.nan)])

    def limit(
        self, t: float, hands: np.ndarray, yaw: np.ndarray, performer_hand: np.ndarray
    ) -> np.ndarray:
        """``hands`` (N, 3) in the copies' frames at ``t`` seconds, the copies facing ``yaw``
        (N,) radians, each step since the last frame no faster than the limit in the world;
        ``performer_hand`` (3,) world frame. Rows too fast are shortened in ``hands`` itself,
        which is returned."""
        dt = math.inf if self._t is None else t - self._t
        x, y, z = np.asarray(performer_hand, dtype=float).tolist()
        if self._performer is None or not dt > 0:
            own = 0.0
        else:
            dx, dy, dz = x - self._performer[0], y - self._performer[1], z - self._performer[2]
            own = math.sqrt(dx * dx + dy * dy + dz * dz) / dt
        self._t, self._performer = t, (x, y, z)
        out = np.ascontiguousarray(hands, dtype=float)
        yaw = np.ascontiguousarray(yaw, dtype=float)
        reach = max(self.max_speed, own) * dt if math.isfinite(dt) and dt > 0 else math.nan
        self.clamped += _limit_rows(out, yaw, reach, self.last, self.last_yaw)
        # This frame's arrays are the next frame's last ones (kept, not copied: a frame's
        # outputs are never changed after its update).
        self.last, self.last_yaw = out, yaw
        return out


@njit(
    types.intp(
        types.float64[:, ::1],
        types.float64[::1],
        types.float64,
        types.float64[:, ::1],
        types.float64[::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract"},
)
def _limit_rows(
    hands: np.ndarray, yaw: np.ndarray, reach: float, last: np.ndarray, last_yaw: np.ndarray
) -> int:
    """Shorten in ``hands`` every row's step from ``last`` longer than ``reach`` metres (NaN:
    no clamp, the first frame) less its turn's sweep. Returns how many rows were shortened."""
    clamped = 0
    if math.isnan(reach):
        return clamped
    h, p = hands.ravel(), last.ravel()
    for i in range(yaw.shape[0]):
        lx, ly, lz = p[3 * i], p[3 * i + 1], p[3 * i + 2]
        sx, sy, sz = h[3 * i] - lx, h[3 * i + 1] - ly, h[3 * i + 2] - lz
        turn = abs(yaw[i] - last_yaw[i])
        # (sqrt, not math.hypot: numba's hypot is a slow libm call, ~100 ns)
        turn = min(turn, 2 * math.pi - turn) * math.sqrt(lx * lx + lz * lz)
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        allowed = max(reach - turn, 0.0)
        if length > allowed:  # NaN (a joiner's first frame) is not
            scale = allowed / length
            h[3 * i] = lx + sx * scale
            h[3 * i + 1] = ly + sy * scale
            h[3 * i + 2] = lz + sz * scale
            clamped += 1
    return clamped
