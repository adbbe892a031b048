"""The per-point filter: six raw points in, six filtered points out, one call per frame.

``PointFilter(preset="markers").update(sample) -> SixPoints`` runs, for all six points at once:

1. gates (:func:`fanfive.pose.filter.dropout.velocity_gate`,
   :func:`~fanfive.pose.filter.dropout.angular_gate`) that treat a physically impossible jump as a
   lost measurement;
2. a One Euro filter on positions (:class:`fanfive.pose.filter.one_euro.OneEuroFilter`) whose cutoff
   is raised by one speed per point, in which motion along the camera ray (where marker noise lives:
   depth noise grows with about the square of the distance) counts ``ray_weight`` times, scaled
   to the noise at the point's distance, minus a deadband, so noise does not open the filter;
   the step across the ray has its own cutoff, raised by the speed across the ray against the
   (much smaller) noise across it, so motion across the ray is not delayed by depth noise;
   after a (re)start the n-th sample weighs at least 1 / n (a running mean while that is the
   heavier weight), so the first, single sample does not bias the output for seconds;
3. a One Euro filter on rotations (:class:`~fanfive.pose.filter.one_euro.RotationOneEuroFilter`);
4. :class:`fanfive.pose.filter.dropout.DropoutBridge`: brief prediction, hold, NaN, blend-in on
   return.

Positions are metres in the world frame, rotations quaternions (x, y, z, w), time seconds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.points import N_POINTS, SixPoints

from .dropout import DropoutBridge, angular_gate, velocity_gate
from .one_euro import OneEuroFilter, RotationOneEuroFilter
from .point_filter_frame import FrameFilter
from .settings import REFERENCE_DISTANCE_M, TUNING_NOISE_M, FilterSettings, settings_for


class PointFilter:
    """Stateful filter for the six points of one performer.

    ``PointFilter(preset="markers").update(sample)`` with a :class:`SixPoints` per frame, in time
    order, returns the filtered :class:`SixPoints` for the same time. ``camera`` (optional) puts
    the camera rays' origin at that camera's position instead of the preset's.

    ``compiled`` (default) runs each update as one numba-compiled kernel over scalar floats
    (:mod:`fanfive.pose.filter.point_filter_frame`, tens of times faster for one sample; importing
    that module compiles it or loads it from numba's cache); False runs the numpy
    composition of :class:`OneEuroFilter`, :class:`RotationOneEuroFilter` and
    :class:`DropoutBridge` over the six points (the reference the compiled path is tested against).
    """

    def __init__(
        self,
        preset: str | FilterSettings = "markers",
        camera: CameraModel | None = None,
        compiled: bool = True,
    ) -> None:
        s = settings_for(preset)
        if camera is not None:
            position = tuple(float(v) for v in camera.world_from_camera[:3, 3])
            s = dataclasses.replace(s, camera_position=position)  # type: ignore[arg-type]
        self.settings = s
        self._camera = np.asarray(s.camera_position, dtype=float)
        self.positions = OneEuroFilter(s.min_cutoff, s.beta, s.d_cutoff)
        self.rotations = RotationOneEuroFilter(
            s.rotation_min_cutoff, s.rotation_beta, s.rotation_d_cutoff
        )
        self.dropout = DropoutBridge(
            N_POINTS, s.predict_s, s.predict_max_m, s.hold_s, s.blend_speed, s.velocity_cutoff
        )
        self.rotation_seen = np.full((N_POINTS, 4), np.nan)
        """(6, 4) the last accepted measured rotations: the angular gate's reference."""
        self.since_start = np.zeros(N_POINTS, dtype=int)
        """(6,) accepted samples since each point's filters (re)started. A point rejected by a
        gate while this is below 2 restarts at the new measurement instead: its reference was a
        single, unconfirmed sample (e.g. a PnP flip as the first sight after a dropout)."""
        self.frame = (
            FrameFilter(s, N_POINTS, REFERENCE_DISTANCE_M, TUNING_NOISE_M) if compiled else None
        )
        """The compiled per-frame filter and its state (None with ``compiled=False``)."""

    def reset(self) -> None:
        """Forget all temporal state."""
        self.rotation_seen = np.full((N_POINTS, 4), np.nan)
        self.since_start = np.zeros(N_POINTS, dtype=int)
        self.positions.reset()
        self.rotations.reset()
        self.dropout.reset()
        if self.frame is not None:
            self.frame.reset()

    def update(self, sample: SixPoints) -> SixPoints:
        """Filter one sample; returns the filtered sample at ``sample.t``."""
        if self.frame is not None:
            t = sample.t
            return SixPoints(
                t, *self.frame.update(t, sample.positions, sample.rotations, sample.confidence)
            )
        s = self.settings
        t = sample.t
        z = sample.positions
        seen = (sample.confidence > 0) & np.isfinite(z.sum(axis=-1))
        elapsed = self.dropout.elapsed(t)
        near = np.where(self.dropout.tracked[:, None], self.dropout.position, z)
        miss = z - self.dropout.expected_measurement(t)
        jump = np.sqrt((miss * miss).sum(axis=-1))
        if self.positions.value is not None:
            # Or held still at the last filtered value: one bad measurement (a motion-blurred
            # marker's depth) corrupts the velocity, and must not get the next good one rejected.
            held = z - self.positions.value
            held_jump = np.sqrt((held * held).sum(axis=-1))
            jump = np.where(np.isnan(jump), jump, np.fmin(jump, held_jump))
        slack = s.gate_sigmas * self._noise(near)
        accepted = (
            seen
            & velocity_gate(jump, elapsed, s.max_speed, slack[:, 0])
            & angular_gate(
                sample.rotations, self.rotation_seen, elapsed, s.max_turn_rate, s.turn_slack
            )
        )
        # A gate's reference that is one unconfirmed sample since a (re)start is the suspect one.
        overruled = seen & ~accepted & self.dropout.tracked & (self.since_start < 2)
        accepted |= overruled
        has_rotation = accepted & np.isfinite(sample.rotations.sum(axis=-1))
        self.rotation_seen[has_rotation] = sample.rotations[has_rotation]
        previous = self.positions.value
        fresh = accepted & ~self.dropout.tracked | overruled
        if previous is not None and (accepted & self.dropout.missing).any():
            away = np.linalg.norm(z - previous, axis=-1) > s.gate_sigmas * self._noise(z)[:, 0]
            fresh |= accepted & self.dropout.missing & away
        if fresh.any():
            self.positions.reset(fresh[:, None])
            self.rotations.reset(fresh)
        self.since_start = np.where(fresh, 1, self.since_start + accepted)
        measured = np.where(accepted[:, None], z, np.nan)
        previous = self.positions.value
        where = measured if previous is None else np.where(np.isnan(previous), z, previous)
        along_norm, across_norm, rays = self._speed_norms(where)
        warm_up = 1.0 / np.maximum(self.since_start, 1)[:, None]
        filtered = self.positions(measured, t, along_norm, rays, across_norm, warm_up)
        q = self.rotations(np.where(accepted[:, None], sample.rotations, np.nan), t)
        pos, rot, conf = self.dropout.update(t, filtered, q, accepted, sample.confidence)
        return SixPoints(t, pos, rot, conf)

    def _rays(self, where: np.ndarray) -> np.ndarray:
        """(N, 3) unit directions from the camera to ``where`` (N, 3); NaN rows stay NaN."""
        ray = where - self._camera
        return ray / np.sqrt((ray * ray).sum(axis=-1, keepdims=True))

    def _noise(self, where: np.ndarray) -> np.ndarray:
        """(N, 1) along-ray noise sigma (metres) expected for points at ``where`` (N, 3)."""
        s = self.settings
        ray = where - self._camera
        distance = np.sqrt((ray * ray).sum(axis=-1, keepdims=True))
        return s.noise_m * (distance / REFERENCE_DISTANCE_M) ** s.noise_exponent

    def _speed_norms(
        self, where: np.ndarray
    ) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray], np.ndarray]:
        """The speeds that raise the cutoffs of points at ``where`` (N, 3), as functions of the
        (N, 3) speed estimate, both (N, 1) and minus the deadband: along the camera ray, the
        ray-weighted norm scaled to the noise at the point's distance; across it, the speed
        across scaled to ``lateral_fraction`` of that noise. Also the (N, 3) unit rays."""
        s = self.settings
        rays = self._rays(where)
        gain = TUNING_NOISE_M / self._noise(where)

        def above_deadband(speed: np.ndarray) -> np.ndarray:
            speed = speed - s.speed_deadband
            return np.where(speed > 0, speed, 0.0)  # also 0 where NaN

        def along(v: np.ndarray) -> np.ndarray:
            return above_deadband(ray_weighted_norm(v, rays, s.ray_weight) * gain)

        def across(v: np.ndarray) -> np.ndarray:
            v_across = v - (v * rays).sum(axis=-1, keepdims=True) * rays
            size = np.sqrt((v_across * v_across).sum(axis=-1, keepdims=True))
            return above_deadband(size * gain / s.lateral_fraction)

        return along, across, rays


def ray_weighted_norm(v: np.ndarray, rays: np.ndarray, weight: float) -> np.ndarray:
    """Length (N, 1) of vectors ``v`` (N, 3) with their component along the unit ``rays``
    (N, 3) counted ``weight`` times: sqrt(|v|² - (1 - weight²) (v·ray)²)."""
    along = (v * rays).sum(axis=-1, keepdims=True)
    squared = (v * v).sum(axis=-1, keepdims=True) - (1.0 - weight * weight) * along * along
    return np.sqrt(np.maximum(squared, 0.0))
