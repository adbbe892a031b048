"""Joint hints filtered over time before the IK, as the six points are (:mod:`.point_filter`).

A pose model's shoulders, elbows, hips and knees (:mod:`fanfive.pose.body.joint_hints`) jitter
from frame to frame by centimetres, mostly in depth, and the IK turns the elbows, knees, chest
and pelvis toward them: unfiltered, they shake the avatar. :class:`HintsFilter` is one One Euro
filter (:class:`~.one_euro.OneEuroFilter`) over the eight points, the three axes of a point
sharing one speed (its norm less :data:`SPEED_DEADBAND_M_S`, which the noise's own apparent
speed stays under), so a joint at rest is smoothed at :data:`MIN_CUTOFF_HZ` and a moving one
follows with the cutoff raised by :data:`BETA`. A hint below
:data:`~fanfive.pose.body.joint_hints.MIN_CONFIDENCE` is not seen (NaN in, NaN and confidence 0
out); one unseen for longer than :data:`RESTART_AFTER_S` starts afresh from its next sample
rather than from where it was. Confidences pass through. Metres, world frame, seconds.

The settings were compared on hints simulated as ``fanfive body-accuracy`` makes them (3 cm
of depth noise, 2 px across, each frame its own) at 15 fps: the solved shoulders' and elbows'
frame-to-frame acceleration (second difference) halves, 35 to 19 mm and 48 to 26 mm median on
LaFAN1's test.bvh, the elbows' and knees' median errors unchanged within 0.1 cm.
"""

from __future__ import annotations

import numpy as np

from fanfive.pose.body.joint_hints import MIN_CONFIDENCE, N_HINTS, HintsTrack

from .one_euro import OneEuroFilter

MIN_CUTOFF_HZ = 1.0
"""The cutoff of a hint at rest."""
BETA = 5.0
"""Cutoff increase, Hz per m/s of a hint's speed above the deadband."""
SPEED_DEADBAND_M_S = 0.3
"""Speed that does not raise the cutoff: what the noise alone seems to move at."""
SPEED_CUTOFF_HZ = 1.0
"""Cutoff of the speed estimate."""
RESTART_AFTER_S = 0.25
"""A hint unseen this long starts afresh when seen again."""


class HintsFilter:
    """Stateful filter of one performer's joint hints, one :meth:`update` per frame in time
    order; :meth:`reset` forgets everything."""

    def __init__(
        self,
        min_cutoff: float = MIN_CUTOFF_HZ,
        beta: float = BETA,
        deadband: float = SPEED_DEADBAND_M_S,
    ) -> None:
        self._filter = OneEuroFilter(min_cutoff, beta, SPEED_CUTOFF_HZ)
        self._deadband = deadband
        self.reset()

    def reset(self) -> None:
        self._filter.reset()
        self._last_seen = np.full(N_HINTS, -np.inf)

    def _speed(self, speed: np.ndarray) -> np.ndarray:
        return np.maximum(np.linalg.norm(speed, axis=-1, keepdims=True) - self._deadband, 0.0)

    def update(
        self, t: float, positions: np.ndarray, confidence: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The hints at ``t`` seconds, ``positions`` (8, 3) and ``confidence`` (8,), filtered:
        positions (8, 3), NaN where not seen, and their confidences (0 there)."""
        seen = (np.asarray(confidence) >= MIN_CONFIDENCE) & np.isfinite(positions).all(axis=-1)
        stale = seen & (t - self._last_seen > RESTART_AFTER_S)
        if stale.any():
            self._filter.reset(stale[:, None])
        self._last_seen = np.where(seen, t, self._last_seen)
        out = self._filter(np.where(seen[:, None], positions, np.nan), t, self._speed)
        return out, np.where(seen, confidence, 0.0)

    def track(self, t: np.ndarray, hints: HintsTrack) -> HintsTrack:
        """A whole track's hints at times ``t`` (T,) seconds, filtered in time order (from
        this filter's state: :meth:`reset` first for a track of its own)."""
        positions = np.empty_like(hints.positions)
        confidence = np.empty_like(hints.confidence)
        for k in range(len(t)):
            positions[k], confidence[k] = self.update(
                float(t[k]), hints.positions[k], hints.confidence[k]
            )
        return HintsTrack(positions, confidence)
