"""What one clip of the family shows: camera, light, codec and markers, drawn from a seed.

Every quantity is in SI units; poses are in the OpenCV camera frame (x right, y down, z forward,
metres; the camera at the origin). A marker's rotation maps its own axes (x right, y up, z out
of the printed face, toward the camera when it faces it) to camera axes, as
``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` reports it; its centre is the black square's
centre. :func:`sample_clip` is a pure function of (family seed, clip index).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

RESOLUTIONS = ((640, 480), (960, 540), (1280, 720), (1920, 1080))
DICTIONARIES = ("DICT_4X4_50", "DICT_APRILTAG_36h11")
SIZE_RANGE_M = (0.06, 0.12)
DISTANCE_RANGE_M = (1.0, 4.0)
MARKERS_PER_CLIP = 4
FRAMES_PER_CLIP = 6
RENDERERS = ("warp", "raycast")
MOTIONS = ("rest", "slow", "fast")
"""At rest (tremor of a millimetre), slow (0.1-0.5 m/s) or fast (1-2.5 m/s, a hand's speed)."""
CODECS = ("h264", "mjpeg", "raw")
H264_BITS_PER_PIXEL = (0.04, 0.15)
"""H.264 bitrate over pixels a second: a 720p30 webcam stream of 1.1-4.1 Mbit/s."""
MJPEG_QUALITY = (55, 92)
"""JPEG quality of a webcam's MJPEG (720p30 at roughly 15-60 Mbit/s)."""
FULL_WELL_E = 6000.0
"""Electrons at full scale and unit gain (a small webcam pixel)."""
READ_NOISE_E = 3.0


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3) (Rodrigues' formula)."""
    angle = np.linalg.norm(rotvec, axis=1)
    a = np.sinc(angle / np.pi)  # sin(angle) / angle
    b = 0.5 * np.sinc(0.5 * angle / np.pi) ** 2  # (1 - cos(angle)) / angle**2
    x, y, z = rotvec.T
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


@dataclass(frozen=True)
class MarkerTrack:
    """One marker's motion: centre ``c0 + velocity t + amplitude sin(2 pi freq t + phase)``
    (metres), rotation ``Exp(wobble sin(2 pi freq t + phase) + spin t) R0``."""

    marker_id: int
    centre0: np.ndarray
    velocity: np.ndarray
    amplitude: np.ndarray
    freq_hz: float
    phase: float
    rotation0: np.ndarray
    wobble: np.ndarray
    spin: np.ndarray

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (N, 3, 3) and centres (N, 3) at times ``t`` (N,) seconds."""
        t = np.asarray(t, dtype=float).ravel()
        s = np.sin(2 * np.pi * self.freq_hz * t + self.phase)
        centres = self.centre0 + t[:, None] * self.velocity + s[:, None] * self.amplitude
        rotvec = s[:, None] * self.wobble + t[:, None] * self.spin
        return exp_so3(rotvec) @ self.rotation0, centres

    def peak_speed(self) -> float:
        """Largest centre speed over the motion, m/s."""
        return float(
            np.linalg.norm(self.velocity)
            + np.linalg.norm(self.amplitude) * 2 * np.pi * self.freq_hz
        )


@dataclass(frozen=True)
class Print:
    """How one marker is printed and worn: curvature of the paper about its own y axis
    (1/m, positive bulging toward the camera), glare (peak added radiance of the glossy
    highlight, fraction of white paper; the Phong lobe's exponent) and a fingertip over it
    (sphere centre in the marker's axes, metres, and radius; radius 0: none)."""

    curvature: float
    glare: float
    glare_exponent: float
    occluder_centre: np.ndarray
    occluder_radius: float


@dataclass(frozen=True)
class ClipSpec:
    """A clip of the family.

    Attributes:
        seed, index: where it comes from (the family seed and the clip's number).
        renderer: ``warp`` or ``raycast``.
        width, height: pixels. fps: frames a second. hfov_deg: horizontal field of view.
        frames: frame count; frame ``f`` is at ``f / fps`` s (the middle row's mid-exposure).
        exposure_s: exposure of each row. readout_s: rolling shutter, first to last row.
        light: scene brightness, 1 = a room where white paper fills the sensor at 1/30 s
            and unit gain; the gain brings white paper to its level in the image, so
            gain = 1 / (light x exposure x 30) (drawn log-uniform in 1..16).
        gamma: the camera's encoding curve exponent (out = in ** (1 / gamma)).
        vignetting: relative fall-off of light at the image corners.
        light_gradient: relative light change per image width in x and y.
        light_change: relative amplitude of a slow light change; ``light_change_hz`` its rate.
        flicker: relative amplitude of mains flicker at ``flicker_hz`` (100 or 120 Hz).
        defocus_px: radius of the circle of confusion at the clip's distance, pixels;
            ``focus_m`` the distance the lens is focused at.
        codec: ``h264`` (``bitrate`` bit/s), ``mjpeg`` (``quality``) or ``raw``.
        dictionary: OpenCV ArUco dictionary name. size: black-square side, metres.
        distance: the markers' mean distance, metres. motion: one of :data:`MOTIONS`.
        tracks, prints: per marker.
        light_dir: the glare's light direction (unit, camera frame, pointing from the light).
    """

    seed: int
    index: int
    renderer: str
    width: int
    height: int
    fps: float
    hfov_deg: float
    frames: int
    exposure_s: float
    readout_s: float
    light: float
    gamma: float
    vignetting: float
    light_gradient: tuple[float, float]
    light_change: float
    light_change_hz: float
    flicker: float
    flicker_hz: float
    defocus_px: float
    focus_m: float
    codec: str
    bitrate: float
    quality: int
    dictionary: str
    size: float
    distance: float
    motion: str
    tracks: tuple[MarkerTrack, ...]
    prints: tuple[Print, ...]
    light_dir: np.ndarray

    @property
    def gain(self) -> float:
        return 1.0 / (self.light * self.exposure_s * 30.0)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.frames) / self.fps

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(0.5 * math.radians(self.hfov_deg))


def _facing_rotation(rng: np.random.Generator, max_tilt: float) -> np.ndarray:
    """A marker facing the camera, tilted up to ``max_tilt`` rad, turned about its normal."""
    facing = Rotation.from_euler("x", np.pi)  # marker z toward the camera (-z), y up (-y)
    a = rng.uniform(0, 2 * np.pi)
    tilt = Rotation.from_rotvec(rng.uniform(0, max_tilt) * np.array([np.cos(a), np.sin(a), 0.0]))
    spin = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
    return (tilt * facing * spin).as_matrix()


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _tracks(
    rng: np.random.Generator,
    spec_px: tuple[int, int, float],
    distance: float,
    motion: str,
    dictionary_size: int,
) -> tuple[MarkerTrack, ...]:
    w, h, f = spec_px
    ids = rng.choice(min(dictionary_size, 50), MARKERS_PER_CLIP, replace=False)
    out = []
    for k in range(MARKERS_PER_CLIP):
        u = (k % 2 + 0.5) / 2 + rng.uniform(-0.08, 0.08)
        v = (k // 2 + 0.5) / 2 + rng.uniform(-0.08, 0.08)
        z = distance * (1 + rng.uniform(-0.05, 0.05))
        px = np.array([(0.15 + 0.7 * u) * w, (0.15 + 0.7 * v) * h])
        centre = np.array([(px[0] - w / 2) / f * z, (px[1] - h / 2) / f * z, z])
        if motion == "rest":
            speed, wobble = 0.002, 0.005  # a millimetre of tremor at 1-3 Hz
        elif motion == "slow":
            speed, wobble = rng.uniform(0.1, 0.5), rng.uniform(0.05, 0.2)
        else:
            speed, wobble = rng.uniform(1.0, 2.5), rng.uniform(0.1, 0.4)
        freq = rng.uniform(1.0, 3.0)
        amplitude = _unit(rng) * speed / (2 * np.pi * freq)
        out.append(
            MarkerTrack(
                int(ids[k]),
                centre,
                np.zeros(3),
                amplitude,
                freq,
                rng.uniform(0, 2 * np.pi),
                _facing_rotation(rng, 0.9),
                _unit(rng) * wobble,
                np.zeros(3),
            )
        )
    return tuple(out)


def _print(rng: np.random.Generator, size: float) -> Print:
    curvature = rng.choice([0.0, rng.uniform(-1.5, 3.3)], p=[0.4, 0.6])
    glare = rng.choice([0.0, rng.uniform(0.1, 0.8)], p=[0.5, 0.5])
    occluded = rng.uniform() < 0.25
    # A fingertip (radius 0.7-1.1 cm) over an edge of the paper, 1-2 cm above it.
    edge = rng.uniform(-0.5, 0.5) * size
    side = rng.choice([-1.0, 1.0]) * 0.5 * size * rng.uniform(0.8, 1.2)
    xy = np.array([side, edge]) if rng.uniform() < 0.5 else np.array([edge, side])
    centre = np.array([xy[0], xy[1], rng.uniform(0.01, 0.02)])
    return Print(
        float(curvature),
        float(glare),
        float(rng.uniform(20, 200)),
        centre,
        float(rng.uniform(0.007, 0.011)) if occluded else 0.0,
    )


def sample_clip(seed: int, index: int, renderer: str | None = None) -> ClipSpec:
    """Clip ``index`` of the family with ``seed``; every second clip (odd index) is ray cast
    unless ``renderer`` says which."""
    rng = np.random.default_rng([seed, index])
    w, h = RESOLUTIONS[rng.integers(len(RESOLUTIONS))]
    fps = float(rng.choice([30.0, 60.0]))
    hfov = float(rng.uniform(60, 80))
    f = 0.5 * w / math.tan(0.5 * math.radians(hfov))
    # Exposure: a dim room gets the whole frame, a bright one short exposures.
    gain = float(np.exp(rng.uniform(0.0, np.log(16.0))))
    exposure = float(np.exp(rng.uniform(np.log(0.004), np.log(1.0 / fps))))
    light = 1.0 / (gain * exposure * 30.0)
    readout = float(rng.uniform(0.5, 0.9) / fps)
    distance = float(rng.uniform(*DISTANCE_RANGE_M))
    size = float(rng.uniform(*SIZE_RANGE_M))
    dictionary = str(rng.choice(DICTIONARIES))
    motion = str(rng.choice(MOTIONS, p=[0.35, 0.35, 0.3]))
    codec = str(rng.choice(CODECS, p=[0.45, 0.45, 0.1]))
    focus = float(rng.uniform(0.8, 3.0))
    n_ids = 50 if dictionary == "DICT_4X4_50" else 587
    spec = ClipSpec(
        seed=seed,
        index=index,
        renderer=renderer or RENDERERS[index % 2],
        width=int(w),
        height=int(h),
        fps=fps,
        hfov_deg=hfov,
        frames=FRAMES_PER_CLIP,
        exposure_s=exposure,
        readout_s=readout,
        light=light,
        gamma=float(rng.uniform(1.8, 2.4)),
        vignetting=float(rng.uniform(0.0, 0.4)),
        light_gradient=(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3))),
        light_change=float(rng.uniform(0.0, 0.15)),
        light_change_hz=float(rng.uniform(0.2, 2.0)),
        flicker=float(rng.choice([0.0, rng.uniform(0.02, 0.12)])),
        flicker_hz=float(rng.choice([100.0, 120.0])),
        defocus_px=float(rng.uniform(0.0, 1.8)),
        focus_m=focus,
        codec=codec,
        bitrate=float(rng.uniform(*H264_BITS_PER_PIXEL) * w * h * fps),
        quality=int(rng.integers(*MJPEG_QUALITY)),
        dictionary=dictionary,
        size=size,
        distance=distance,
        motion=motion,
        tracks=_tracks(rng, (int(w), int(h), f), distance, motion, n_ids),
        prints=tuple(_print(rng, size) for _ in range(MARKERS_PER_CLIP)),
        light_dir=_light_direction(rng),
    )
    return spec


def _light_direction(rng: np.random.Generator) -> np.ndarray:
    """From a light up to 45 degrees off the camera's axis, behind it."""
    d = _unit(rng) * np.array([1.0, 1.0, 0.0]) + np.array([0.0, 0.0, 1.0])
    return d / np.linalg.norm(d)
