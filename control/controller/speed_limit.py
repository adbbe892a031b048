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
depends on the frame times, as any speed clamp does.
"""

from __future__ import annotations

import math

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership, row_blocks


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
        self._performer: np.ndarray | None = None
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
        ``performer_hand`` (3,) world frame. Returns ``hands`` itself when no row is too fast,
        else a new array."""
        dt = math.inf if self._t is None else t - self._t
        own = (
            0.0
            if self._performer is None or not dt > 0
            else float(np.linalg.norm(performer_hand - self._performer)) / dt
        )
        self._t, self._performer = t, np.array(performer_hand, dtype=float)
        out = hands
        if math.isfinite(dt) and dt > 0:
            reach = max(self.max_speed, own) * dt
            for b in row_blocks(len(hands)):
                last = self.last[b]
                step = hands[b] - last
                turn = np.abs(yaw[b] - self.last_yaw[b])
                turn = np.minimum(turn, 2 * math.pi - turn) * np.hypot(last[:, 0], last[:, 2])
                length = np.sqrt(np.einsum("ij,ij->i", step, step))
                allowed = np.maximum(reach - turn, 0.0)
                over = np.flatnonzero(length > allowed)  # NaN (a joiner's first frame) is not
                if over.size:
                    if out is hands:
                        out = np.array(hands)
                    scale = allowed[over] / length[over]
                    out[over + b.start] = last[over] + step[over] * scale[:, None]
                    self.clamped += over.size
        self.last = np.array(out)
        self.last_yaw = np.array(yaw, dtype=float)
        return out
