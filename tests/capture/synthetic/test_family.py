"""The webcam family: seeded specs, two renderers that agree with the geometry and each other,
motion blur, rolling shutter, noise and codecs."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from fanfive.capture.synthetic.family.camera_response import background_reflectance, to_pixels
from fanfive.capture.synthetic.family.codec import h264_round_trip, mjpeg_round_trip
from fanfive.capture.synthetic.family.footprint import camera_matrix
from fanfive.capture.synthetic.family.paper import PAPER, cell_table
from fanfive.capture.synthetic.family.raycast import RayCaster
from fanfive.capture.synthetic.family.scene import (
    RESOLUTIONS,
    Print,
    sample_clip,
)
from fanfive.capture.synthetic.family.warp import WarpRenderer
from fanfive.pose.markers.corner_refinement import refine_edges

SQUARE = np.array([[-0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [-0.5, -0.5, 0.0]])


def test_a_clip_is_a_pure_function_of_seed_and_index_and_the_family_spans_the_ranges() -> None:
    specs = [sample_clip(5, i) for i in range(300)]
    again = sample_clip(5, 17)
    assert (
        again.size == specs[17].size and again.tracks[0].marker_id == specs[17].tracks[0].marker_id
    )
    assert sample_clip(6, 17).size != specs[17].size
    sizes = np.array([s.size for s in specs])
    dist = np.array([s.distance for s in specs])
    assert 0.06 <= sizes.min() < 0.065 and 0.115 < sizes.max() <= 0.12
    assert 1.0 <= dist.min() < 1.1 and 3.9 < dist.max() <= 4.0
    assert {s.fps for s in specs} == {30.0, 60.0}
    assert {(s.width, s.height) for s in specs} == set(RESOLUTIONS)
    assert {s.renderer for s in specs} == {"warp", "raycast"}
    assert {s.codec for s in specs} == {"h264", "mjpeg", "raw"}
    assert {s.motion for s in specs} == {"rest", "slow", "fast"}
    gains = np.array([s.gain for s in specs])
    assert 1.0 <= gains.min() < 1.5 and 12 < gains.max() <= 16.0
    fast = [tr.peak_speed() for s in specs if s.motion == "fast" for tr in s.tracks]
    assert 1.0 <= min(fast) and max(fast) <= 2.5 + 1e-9


def _still_spec(speed: float = 0.0, readout: float = 0.0, exposure: float = 0.004):
    """One 10 cm marker at 1.2 m, flat, no glare, fingertip, defocus or light change; moving
    across the view at ``speed`` m/s."""
    base = sample_clip(3, 0)
    flat = Print(0.0, 0.0, 1.0, np.zeros(3), 0.0)
    track = dataclasses.replace(
        base.tracks[0],
        centre0=np.array([0.0, 0.0, 1.2]),
        velocity=np.array([speed, 0.0, 0.0]),
        amplitude=np.zeros(3),
        wobble=np.zeros(3),
        rotation0=np.diag([1.0, -1.0, -1.0]) @ cv2.Rodrigues(np.array([0.12, 0.08, 0.4]))[0],
    )
    return dataclasses.replace(
        base,
        width=640,
        height=480,
        hfov_deg=60.0,
        size=0.10,
        distance=1.2,
        dictionary="DICT_4X4_50",
        tracks=(dataclasses.replace(track, marker_id=3),),
        prints=(flat,),
        defocus_px=0.0,
        light_gradient=(0.0, 0.0),
        light_change=0.0,
        flicker=0.0,
        vignetting=0.0,
        exposure_s=exposure,
        readout_s=readout,
    )


def _render(spec, renderer) -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    tables = [cell_table(dictionary, tr.marker_id) for tr in spec.tracks]
    r = renderer(spec, tables, background_reflectance(spec))
    return r.render(0.0)


def _corners(radiance: np.ndarray) -> np.ndarray:
    """The marker's corners measured by fanfive's edge fits on the linear image."""
    img = np.clip(np.rint(radiance / PAPER * 230), 0, 255).astype(np.uint8)
    d = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    found, ids, _ = d.detectMarkers(img)
    assert ids is not None and list(ids.ravel()) == [3]
    return refine_edges(img, np.asarray(found, float).reshape(1, 4, 2), 6)[0][0]


def _truth(spec, times: np.ndarray) -> np.ndarray:
    rots, centres = spec.tracks[0].poses(times)
    cam = np.einsum("nij,nj->ni", rots, SQUARE * spec.size) + centres
    px = cam @ camera_matrix(spec).T
    return px[:, :2] / px[:, 2:]


@pytest.mark.parametrize("renderer", [WarpRenderer, RayCaster])
def test_each_renderer_puts_a_still_markers_corners_where_the_geometry_does(renderer) -> None:
    spec = _still_spec()
    measured = _corners(_render(spec, renderer))
    truth = _truth(spec, np.zeros(4))
    assert np.abs(measured - truth).max() < 0.15  # pixels


@pytest.mark.slow
def test_the_two_renderers_agree_under_motion_blur_and_rolling_shutter() -> None:
    # 1.5 m/s across the view at 1.2 m: 3 px of blur in 4 ms, a 30 ms readout (the marker's
    # 60 rows read 3.8 ms apart: 2.6 px of skew).
    spec = _still_spec(speed=1.5, readout=0.030, exposure=0.004)
    warp, ray = _render(spec, WarpRenderer), _render(spec, RayCaster)
    box = np.abs(warp - ray) > 0.0
    diff = np.abs(warp - ray)[box]
    assert np.mean(diff) < 0.03 * PAPER  # 9 rays a pixel: their noise, and edge sampling
    a, b = _corners(warp), _corners(ray)
    assert np.abs(a - b).max() < 0.4
    # Each corner is where the marker was at its own row's mid-exposure, not at the frame's.
    h = spec.height
    rows = a[:, 1]
    row_t = spec.readout_s * (rows / (h - 1) - 0.5)
    own = np.array([_truth(spec, np.full(4, t))[k] for k, t in enumerate(row_t)])
    assert np.abs(a - own).max() < 0.4 and np.abs(b - own).max() < 0.4
    frame_t = _truth(spec, np.zeros(4))
    assert np.abs(a - frame_t)[:, 0].max() > 1.0  # the skew is there to be seen


def test_sensor_noise_grows_as_the_square_root_of_the_gain() -> None:
    spec = dataclasses.replace(sample_clip(3, 1), gamma=1.0, width=200, height=100)
    flat = np.full((100, 200), 0.4 * PAPER, np.float32)
    rng = np.random.default_rng(0)
    low = dataclasses.replace(spec, light=1.0 / (1.0 * spec.exposure_s * 30))
    high = dataclasses.replace(spec, light=1.0 / (16.0 * spec.exposure_s * 30))
    s_low = to_pixels(low, flat, np.ones_like(flat), rng)[..., 0].std()
    s_high = to_pixels(high, flat, np.ones_like(flat), rng)[..., 0].std()
    assert 3.4 < s_high / s_low < 4.4  # shot noise: sqrt(16)


def test_h264_and_mjpeg_round_trips_keep_every_frame_and_degrade_with_the_bitrate() -> None:
    rng = np.random.default_rng(1)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 2)
    frames = [
        cv2.cvtColor(np.roll(base, 2 * i, axis=1).astype(np.uint8), cv2.COLOR_GRAY2BGR)
        for i in range(8)
    ]

    def psnr(out: list[np.ndarray]) -> float:
        err = np.mean([(a.astype(float) - b) ** 2 for a, b in zip(frames, out, strict=True)])
        return float(10 * np.log10(255**2 / err))

    low, high = (h264_round_trip(frames, 30.0, b) for b in (50_000, 2_000_000))
    assert len(low) == len(high) == 8
    assert psnr(high) > 35 and psnr(low) < psnr(high) - 3
    q50, q90 = mjpeg_round_trip(frames, 50), mjpeg_round_trip(frames, 90)
    assert psnr(q90) > psnr(q50) > 25
