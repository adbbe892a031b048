"""The point filter's settings, with each setting's trade-off where it is defined, and the
presets of the two measurement methods (markers, pose model).

Units: metres, seconds, radians; the camera position in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

from fanfive.capture.camera_model import DEFAULT_CAMERA_HEIGHT_M
from fanfive.capture.errors import InputError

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
    Dropouts (see :mod:`fanfive.pose.filter.dropout`):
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
