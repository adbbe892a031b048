"""The last guard of human hand speeds: no copy's hand moves faster than a limit between two frames
unless the performer's own hand does.

The minimum-jerk tracker plans every sub-movement under the limit already
(:func:`~.minimum_jerk.limited_durations`); what an interaction adds on top of the tracked
point, driven by the performer's hand exactly (a tap's lift, a stroke, a shake, the high-five's
push), moves as fast as the performer does, and the two together could still pass the limit.
This guard takes each row's step over a frame (world frame, metres: the copy's own turning
counts) and, when it would be faster than ``max(max_speed, the performer's hand speed over the
same frame, world frame)``, shortens it to that speed along the same direction; the hand catches
up in the next frames. It rarely acts (the tracker keeps the sum under the limit except when the
performer-driven part is fast), and then the path it makes depends on the frame times, as any
speed clamp does.
"""

from __future__ import annotations

import math

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.participants.table import Membership, row_blocks


class SpeedGuard:
    """Row-aligned hand positions of the last frame and the clamp (module docstring)."""

    def __init__(self, max_speed: float) -> None:
        if not (max_speed > 0 and math.isfinite(max_speed)):
            raise InputError(f"max_speed must be a positive speed in m/s, got {max_speed}")
        self.max_speed = float(max_speed)
        self.clamped = 0
        """Row-frames shortened since the last reset (for diagnostics)."""
        self.reset()

    def reset(self) -> None:
        self.last = np.zeros((0, 3))
        self._t: float | None = None
        self._performer: np.ndarray | None = None
        self.clamped = 0

    def apply(self, change: Membership) -> None:
        """Drop left rows; joiners have no last position (their first frame is not clamped)."""
        self.last = np.concatenate([self.last[change.keep], np.full((change.n_joined, 3), np.nan)])

    def limit(
        self, t: float, hands: np.ndarray, performer_hand: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``hands`` (N, 3), world frame, at ``t`` seconds, each step since the last frame no
        faster than the limit; ``performer_hand`` (3,) world frame. Returns the hands (a new
        array) and the rows shortened."""
        dt = math.inf if self._t is None else t - self._t
        own = (
            0.0
            if self._performer is None or not dt > 0
            else float(np.linalg.norm(performer_hand - self._performer)) / dt
        )
        self._t, self._performer = t, np.array(performer_hand, dtype=float)
        out = np.array(hands, dtype=float)
        shortened = [np.zeros(0, dtype=np.intp)]
        if math.isfinite(dt) and dt > 0:
            reach = max(self.max_speed, own) * dt
            for b in row_blocks(len(out)):
                step = out[b] - self.last[b]
                length = np.sqrt(np.einsum("ij,ij->i", step, step))
                over = np.flatnonzero(length > reach)  # NaN (a joiner's first frame) is not
                if over.size:
                    rows = over + b.start
                    out[rows] = self.last[rows] + step[over] * (reach / length[over])[:, None]
                    shortened.append(rows)
        self.last = out.copy()
        rows = np.concatenate(shortened)
        self.clamped += rows.size
        return out, rows
