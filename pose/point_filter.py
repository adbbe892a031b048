"""The per-point filter: six raw points in, six filtered points out, one call per frame.

``PointFilter(preset="markers").update(sample) -> SixPoints`` runs, for all six points at once:

1. gates (:func:`fanfive.pose.dropout.velocity_gate`, :func:`~fanfive.pose.dropout.angular_gate`)
   that treat a physically impossible jump as a lost measurement;
2. a One Euro filter on positions (:class:`fanfive.pose.one_euro.OneEuroFilter`) whose cutoff is
   raised by one speed per point, in which motion along the camera ray (where marker noise lives:
   depth noise grows with about the square of the distance) counts ``ray_weight`` times, scaled
   to the noise at the point's distance, minus a deadband, so noise does not open the filter;
   the step across the ray has its own cutoff, raised by the speed across the ray against the
   (much smaller) noise across it, so motion across the ray is not delayed by depth noise;
   after a (re)start the n-th sample weighs at least 1 / n (a running mean while that is the
   heavier weight), so the first, single sample does not bias the output for seconds;
3. a One Euro filter on rotations (:class:`~fanfive.pose.one_euro.RotationOneEuroFilter`);
4. :class:`fanfive.pose.dropout.DropoutBridge`: brief prediction, hold, NaN, blend-in on return.

Positions are metres in the world frame, rotations quaternions (x, y, z, w), time seconds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fanfive.capture.camera_model import DEFAULT_CAMERA_HEIGHT_M, CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS, SixPoints

from .dropout import DropoutBridge, angular_gate, velocity_gate
from .one_euro import OneEuroFilter, RotationOneEuroFilter
from .point_filter_frame import FrameFilter

REFERENCE_DISTANCE_M = 2.5
"""Camera distance at which ``FilterSettings.noise_m`` applies."""
TUNING_NOISE_M = 0.0297
"""Along-ray noise (sigma, metres) for which ``beta`` and ``speed_deadband`` are stated: the bare
IPPE_SQUARE marker figures (20 mm median at 2.5 m, so sigma = 0.020 / 0.6745)."""


@dataclass(frozen=True)
class FilterSettings:
    """Everything a :class:`PointFilter` can be tuned with, and what each knob does.

    Positions (One Euro, Casiez et al. 2012):
        min_cutoff: Hz, cutoff at rest. Lower: less jitter at rest, slower to settle.
        beta: Hz per m/s of speed. Higher: less lag in motion, more noise while moving.
        d_cutoff: Hz, cutoff of the speed estimate. Higher: opens sooner when motion starts,
            but noise opens it too.
        ray_weight: weight (0..1] of speed along the camera ray in the speed that raises the
            cutoff (1 is the plain One Euro norm). Lower: depth noise stops opening the filter;
            pure-depth motion is then caught later (it still is, through the lag it builds).
        noise_m: along-ray noise (sigma, metres) of the measurements at
            ``REFERENCE_DISTANCE_M``. The speed is multiplied by ``TUNING_NOISE_M`` over the
            noise at the point's distance, so ``beta`` and ``speed_deadband`` act the same on
            any noise level. Lower: opens sooner in motion (less lag), but noise above it opens
            the filter at rest (more jitter).
        noise_exponent: the noise grows as (distance / ``REFERENCE_DISTANCE_M``) to this power
            (bare IPPE_SQUARE markers: 5 / 20 / 54 mm median at 1.5 / 2.5 / 3.5 m, exponent
            2.8). Higher: nearer points open sooner, far ones later.
        lateral_fraction: noise across the camera ray as a fraction of the noise along it.
            The step across the ray is smoothed by its own cutoff, raised by the speed across
            scaled to this noise (never smoothed more than the step along). Lower: motion
            across the ray opens its cutoff sooner (less lag and less median error in motion),
            but noise across above it opens it at rest.
        speed_deadband: m/s, subtracted from that scaled speed. Higher: more jitter removed at
            rest, more lag at the start of slow motion. The speed estimate is taken against the
            previous filtered value, so at rest it reads about noise / dt: the presets are
            tuned at 60 fps and open the filter less at lower frame rates.
        camera_position: (x, y, z) metres, world frame; the origin of the camera rays.
    Rotations (One Euro on the sphere):
        rotation_min_cutoff: Hz. rotation_beta: Hz per rad/s. rotation_d_cutoff: Hz.
    Gates (a rejected measurement counts as lost):
        max_speed: m/s a point can really move away from both its constant-velocity
            prediction and its last filtered value (a measurement either explains passes);
            gate_sigmas: noise allowed on top, in sigmas of the noise at the point's distance.
            A point returning from a dropout further than that many sigmas from its filter's
            last value restarts its filters at the measurement (the blend-in hides the step);
            nearer, it keeps its smoothing.
        max_turn_rate: rad/s a point can really turn; turn_slack: radians allowed on top,
            both relative to the last accepted measured rotation (not the lagging filtered one).
            Lower values reject more wrong markers and PnP flips, and risk rejecting fast moves.
    Dropouts (see :mod:`fanfive.pose.dropout`):
        predict_s, predict_max_m: longest constant-velocity extrapolation, s and m.
        hold_s: s held still after that, confidence fading, before the point becomes NaN.
        blend_speed: m/s at which a returning point's miss (reported minus measured position)
            fades; the rotation's miss fades over the same time.
        velocity_cutoff: Hz, low pass of the velocity used to extrapolate.
    """

    min_cutoff: float
    beta: float
    d_cutoff: float
    ray_weight: float
    noise_m: float
    noise_exponent: float
    lateral_fraction: float
    speed_deadband: float
    rotation_min_cutoff: float
    rotation_beta: float
    rotation_d_cutoff: float
    max_speed: float
    gate_sigmas: float
    max_turn_rate: float
    turn_slack: float
    predict_s: float
    predict_max_m: float
    hold_s: float
    blend_speed: float
    velocity_cutoff: float
    camera_position: tuple[float, float, float] = (0.0, DEFAULT_CAMERA_HEIGHT_M, 0.0)

    def __post_init__(self) -> None:
        if not 0 < self.ray_weight <= 1:
            raise InputError(f"filter setting ray_weight must be in (0, 1], got {self.ray_weight}")
        for name in ("noise_m", "lateral_fraction"):
            if not getattr(self, name) > 0:
                raise InputError(f"filter setting {name} must be > 0, got {getattr(self, name)}")
        for name in ("max_speed", "gate_sigmas", "max_turn_rate", "turn_slack", "speed_deadband"):
            if getattr(self, name) < 0:
                raise InputError(f"filter setting {name} must be >= 0, got {getattr(self, name)}")


PRESETS: dict[str, FilterSettings] = {
    # Printed markers through fanfive's marker stage. noise_m and noise_exponent are the marker
    # stage's along-ray jitter measured on rendered static recordings (1280x720, 70 deg, 0.10 m
    # markers, sensor noise 1.5 grey levels, blur 0.6 px): sigma 0.31 / 0.91 / 1.53 mm at
    # 1.5 / 2.5 / 3.5 m, lateral about 0.02 mm (lateral_fraction: a fiftieth at 2.5 m). Tuned
    # at 60 fps on bare IPPE_SQUARE noise (TUNING_NOISE_M); blend_speed: a miss under 83 mm at
    # 60 fps closes on the return frame (4 m/s let the prediction's miss on fast hands raise
    # the 95th percentile error above the raw measurements' on rendered recordings at 3.5 m);
    # hold_s: a 0.5 s dropout is bridged (lost after 0.6 s), a longer one not held stale.
    "markers": FilterSettings(
        min_cutoff=0.1,
        beta=60.0,
        d_cutoff=1.0,
        ray_weight=0.5,
        noise_m=0.0009,
        noise_exponent=1.9,
        lateral_fraction=0.02,
        speed_deadband=0.9,
        rotation_min_cutoff=0.5,
        rotation_beta=1.0,
        rotation_d_cutoff=1.0,
        max_speed=4.0,
        gate_sigmas=4.0,
        max_turn_rate=20.0,
        turn_slack=0.35,
        predict_s=0.1,
        predict_max_m=0.1,
        hold_s=0.5,
        blend_speed=5.0,
        velocity_cutoff=5.0,
    ),
    # A pose model: noisier in every direction, occluded more often, no rotations. Tuned (noise_m
    # included) on an assumed, not measured, noise of 50 mm along the ray and 8 mm across it at
    # 2.5 m, growing with distance squared and linearly.
    "model": FilterSettings(
        min_cutoff=0.1,
        beta=40.0,
        d_cutoff=1.0,
        ray_weight=0.3,
        noise_m=0.03,
        noise_exponent=2.0,
        lateral_fraction=0.16,
        speed_deadband=0.9,
        rotation_min_cutoff=0.5,
        rotation_beta=1.0,
        rotation_d_cutoff=1.0,
        max_speed=4.0,
        gate_sigmas=4.0,
        max_turn_rate=20.0,
        turn_slack=0.5,
        predict_s=0.15,
        predict_max_m=0.15,
        hold_s=0.85,
        blend_speed=2.0,
        velocity_cutoff=5.0,
    ),
}


def settings_for(preset: str | FilterSettings) -> FilterSettings:
    """The settings of a preset name (``PRESETS`` key), or ``preset`` itself."""
    if isinstance(preset, FilterSettings):
        return preset
    if preset not in PRESETS:
        raise InputError(f"filter preset '{preset}' unknown; choose one of {', '.join(PRESETS)}")
    return PRESETS[preset]


class PointFilter:
    """Stateful filter for the six points of one performer.

    ``PointFilter(preset="markers").update(sample)`` with a :class:`SixPoints` per frame, in time
    order, returns the filtered :class:`SixPoints` for the same time. ``camera`` (optional) puts
    the camera rays' origin at that camera's position instead of the preset's.

    ``plain`` (default) runs each update as one numba-compiled kernel over scalar floats
    (:mod:`fanfive.pose.point_filter_frame`, tens of times faster for one sample; importing
    that module compiles it or loads it from numba's cache); False runs the numpy
    composition of :class:`OneEuroFilter`, :class:`RotationOneEuroFilter` and
    :class:`DropoutBridge` over the six points (the reference the plain path is tested against).
    """

    def __init__(
        self,
        preset: str | FilterSettings = "markers",
        camera: CameraModel | None = None,
        plain: bool = True,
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
            FrameFilter(s, N_POINTS, REFERENCE_DISTANCE_M, TUNING_NOISE_M) if plain else None
        )
        """The compiled per-frame filter and its state (None with ``plain=False``)."""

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
