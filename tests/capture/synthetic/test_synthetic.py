"""The synthetic renderer's truth is exact, deterministic and complete."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.points import RIGHT_HAND, read_points_csv
from fanfive.capture.sources.base import open_source
from fanfive.capture.synthetic.recording import write_recording
from fanfive.capture.synthetic.renderer import MarkerSet, Renderer
from fanfive.capture.synthetic.source import SyntheticSource, SynthOptions

# The show script at idle, right high-five, left high-five, turning, side step.
SHOW_TIMES = (0.3, 1.3, 2.7, 5.7, 8.6)
DETECTOR = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))


def _edge_coverage(s: np.ndarray, nx: float, ny: float) -> np.ndarray:
    """Fraction of a unit pixel on the inner side of a straight edge with unit normal
    (nx, ny), for ``s`` = edge offset minus the pixel centre's offset along the normal: the CDF
    of n . delta for delta uniform over the pixel (a trapezoid density)."""
    w1, w2 = max(abs(nx), abs(ny)), max(min(abs(nx), abs(ny)), 1e-9)
    a, b = (w1 + w2) / 2, (w1 - w2) / 2
    rise = (s + a) ** 2 / (2 * w1 * w2)
    flat = w2 / (2 * w1) + (s + b) / w1
    fall = 1 - (a - s) ** 2 / (2 * w1 * w2)
    return np.select([s <= -a, s <= -b, s <= b, s < a], [0.0, rise, flat, fall], 1.0)


def _fit_side(
    gray: np.ndarray, p: np.ndarray, q: np.ndarray, centre: np.ndarray, cells: int
) -> np.ndarray:
    """The ink/paper edge between corner guesses p and q, fitted to the pixels of a strip
    along it with an ideal box-filtered edge model, twice (the second strip centred on the
    first fit). The edge may bend slightly (a lens's distortion): n . (x - m) = d +
    c (t . (x - m))^2 with m on the strip's middle, n = (cos a, sin a) outward,
    t = (-sin a, cos a). Returns (m_x, m_y, a, d, c)."""
    side = np.linalg.norm(q - p)
    along = (q - p) / side
    normal = np.array([-along[1], along[0]])
    if normal @ (p - centre) < 0:
        normal = -normal  # outward
    mid = 0.5 * (p + q)
    half = 0.45 * side / cells  # 0.45 of a marker cell: only the black frame and the paper
    for _ in range(2):
        along = np.array([-normal[1], normal[0]])
        lo = np.floor(mid - 0.5 * side - half - 1).astype(int)
        hi = np.ceil(mid + 0.5 * side + half + 1).astype(int)
        ys, xs = np.mgrid[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
        pix = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float) - mid
        keep = (np.abs(pix @ along) < 0.35 * side) & (np.abs(pix @ normal) < half)
        pix, values = pix[keep], gray[ys.ravel()[keep], xs.ravel()[keep]]

        def residual(x: np.ndarray, pix: np.ndarray = pix, values: np.ndarray = values):
            n = np.array([math.cos(x[0]), math.sin(x[0])])
            t = np.array([-n[1], n[0]])
            inner = _edge_coverage(x[1] + x[2] * (pix @ t) ** 2 - pix @ n, n[0], n[1])
            return x[4] + (x[3] - x[4]) * inner - values

        x0 = [math.atan2(normal[1], normal[0]), 0.0, 0.0, values.min(), values.max()]
        x = least_squares(residual, x0, x_scale=[0.01, 0.1, 1e-4, 10, 10]).x
        normal = np.array([math.cos(x[0]), math.sin(x[0])])
        mid = mid + x[1] * normal
    return np.array([mid[0], mid[1], x[0], 0.0, x[2]])


def _intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Where two fitted edges meet: fixed-point iteration on their bend terms (tiny)."""
    normals, tangents = [], []
    for e in (a, b):
        normals.append([math.cos(e[2]), math.sin(e[2])])
        tangents.append(np.array([-math.sin(e[2]), math.cos(e[2])]))
    normals_m = np.array(normals)
    x = np.linalg.solve(normals_m, [normals_m[0] @ a[:2] + a[3], normals_m[1] @ b[:2] + b[3]])
    for _ in range(20):
        rhs = [
            normals_m[i] @ e[:2] + e[3] + e[4] * (tangents[i] @ (x - e[:2])) ** 2
            for i, e in enumerate((a, b))
        ]
        x = np.linalg.solve(normals_m, rhs)
    return x


def corners_from_edges(gray: np.ndarray, quad: np.ndarray, cells: int = 6) -> np.ndarray:
    """Corners of the black square measured from the image alone: each side is an ink/paper
    edge fitted to its pixels (an ideal box-filtered edge, allowed to bend slightly), adjacent
    sides intersected. ``quad`` (4, 2) is only a starting guess (the ArUco detection);
    ``cells`` is the marker's side in cells (bits plus the black frame)."""
    quad = np.asarray(quad, dtype=float)
    centre = quad.mean(axis=0)
    edges = [_fit_side(gray, quad[k], quad[(k + 1) % 4], centre, cells) for k in range(4)]
    return np.array([_intersect(edges[k - 1], edges[k]) for k in range(4)])


def _true_corners(renderer: Renderer, camera: CameraModel, t: float) -> np.ndarray:
    """camera.project of the black-square corners built from the truth (centre, rotation)."""
    truth = renderer.performer.truth(np.array([t]))[0]
    unit = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]]) / 2
    world = np.stack(
        [
            truth.positions[p] + Rotation.from_quat(truth.rotations[p]).apply(unit * size)
            for p, size in enumerate(renderer.markers.sizes)
        ]
    )
    return camera.project(world)


def _truth_errors(renderer: Renderer, tmp_path: Path) -> tuple[np.ndarray, int]:
    """Corner errors (px) of every fully visible marker over :data:`SHOW_TIMES`, and how many
    markers were measured; truth projected with the camera as saved and loaded again."""
    renderer.camera.save(tmp_path / "camera.yaml")
    camera = CameraModel.load(tmp_path / "camera.yaml")
    detector = cv2.aruco.ArucoDetector(renderer.markers.aruco_dictionary)
    cells = renderer.markers.aruco_dictionary.markerSize + 2
    errors, measured = [], 0
    for t in SHOW_TIMES:
        rendering = renderer.render(t)
        gray = cv2.cvtColor(rendering.image, cv2.COLOR_BGR2GRAY)
        found, ids, _ = detector.detectMarkers(gray)
        truth = _true_corners(renderer, camera, t)
        for quad, marker_id in zip(found, np.ravel(ids) if ids is not None else [], strict=True):
            point = renderer.markers.ids.index(int(marker_id))
            if rendering.visible[point] < 1.0:
                continue
            corners = corners_from_edges(gray.astype(np.float64), quad.reshape(4, 2), cells)
            errors.extend(np.linalg.norm(corners - truth[point], axis=1))
            measured += 1
    return np.array(errors), measured


@pytest.mark.parametrize(
    "lens, markers",
    [
        pytest.param({}, MarkerSet(), id="pinhole"),
        pytest.param(
            {"k1": -0.22, "k2": 0.06, "p1": 0.001, "p2": -0.0015}, MarkerSet(), id="distorted"
        ),
        pytest.param(
            {},
            MarkerSet("DICT_5X5_50", (7, 3, 9, 11, 4, 2), (0.08, 0.12, 0.10, 0.12, 0.08, 0.10)),
            id="sizes-5x5",
        ),
    ],
)
@pytest.mark.slow
def test_true_corners_projected_with_saved_camera_land_on_rendered_corners(
    lens: dict[str, float], markers: MarkerSet, tmp_path: Path
) -> None:
    options = SynthOptions(pitch=8.0, **lens)
    camera = options.camera()
    renderer = Renderer(camera, options.performer(camera), markers)
    errors, measured = _truth_errors(renderer, tmp_path)
    assert measured >= 20
    print(f"truth error px: median {np.median(errors):.3f} max {errors.max():.3f} n={errors.size}")
    assert errors.max() < 0.25  # the requirement is 0.5 px


@pytest.mark.slow
def test_marker_pose_from_rendered_corners_is_the_true_rotation(tmp_path: Path) -> None:
    """IPPE_SQUARE on measured corners, converted by rotation_camera_to_world, is the truth."""
    source = SyntheticSource(SynthOptions(pitch=8.0, distance=2.0))
    s = source.options.marker
    square = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]], float) * s / 2
    cam = source.camera
    angles = []
    for t in (0.3, 1.3, 2.7, 5.7):
        rendering = source.renderer.render(t)
        gray = cv2.cvtColor(rendering.image, cv2.COLOR_BGR2GRAY)
        found, ids, _ = DETECTOR.detectMarkers(gray)
        truth = source.truth_at(t)
        for quad, marker_id in zip(found, np.ravel(ids), strict=True):
            if rendering.visible[marker_id] < 1.0:
                continue
            corners = corners_from_edges(gray.astype(np.float64), quad.reshape(4, 2))
            ok, rvec, tvec = cv2.solvePnP(
                square, corners, cam.matrix, cam.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
            assert ok
            world = cam.rotation_camera_to_world(Rotation.from_rotvec(rvec.ravel()))
            error = world.inv() * Rotation.from_quat(truth.rotations[marker_id])
            angles.append(np.degrees(error.magnitude()))
            centre = cam.camera_to_world(tvec.ravel())
            assert np.linalg.norm(centre - truth.positions[marker_id]) < 0.01
    assert len(angles) >= 8
    print(f"IPPE_SQUARE rotation error deg: median {np.median(angles):.3f} max {max(angles):.3f}")
    assert max(angles) < 3.0


def test_same_seed_same_frames_other_seed_other_noise() -> None:
    opts = SynthOptions(
        seconds=0.2,
        fps=10,
        size="320x180",
        noise=3,
        blur=0.8,
        light=0.3,
        occlude=True,
        drop=0.3,
        seed=5,
    )
    a = [f.image for f in SyntheticSource(opts)]
    b = [f.image for f in SyntheticSource(opts)]
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    other = SynthOptions(**{**opts.__dict__, "seed": 6, "drop": 0.0})
    c = SyntheticSource(other).renderer.render(0.1).image
    assert not np.array_equal(SyntheticSource(opts).renderer.render(0.1).image, c)


def test_marker_facing_away_is_not_rendered_but_its_truth_exists() -> None:
    source = SyntheticSource(SynthOptions(pitch=8.0))
    front, back = source.renderer.render(0.3), source.renderer.render(6.6)  # back to camera
    assert front.drawn.all() and back.drawn.sum() == 0
    assert np.all(back.visible == 0)
    _, ids, _ = DETECTOR.detectMarkers(cv2.cvtColor(back.image, cv2.COLOR_BGR2GRAY))
    assert ids is None or len(ids) == 0
    _, ids_front, _ = DETECTOR.detectMarkers(cv2.cvtColor(front.image, cv2.COLOR_BGR2GRAY))
    assert sorted(np.ravel(ids_front)) == list(range(6))
    truth = source.truth_at(6.6)
    assert np.all(np.isfinite(truth.positions)) and np.all(truth.confidence == 1)
    # Turned round: the waist marker faces +z, away from the camera.
    normal = -Rotation.from_quat(truth.rotations[3]).apply([0, 0, 1])
    assert normal[2] > 0.9


def test_leave_takes_the_right_hand_marker_out_of_the_image() -> None:
    source = SyntheticSource(SynthOptions(script="static", leave=True))
    inside, outside = source.renderer.render(1.0), source.renderer.render(4.0)
    assert inside.visible[RIGHT_HAND] == 1.0 and outside.visible[RIGHT_HAND] == 0.0
    w = source.camera.image_size[0]
    assert np.all(outside.corners[RIGHT_HAND, :, 0] < 0) and outside.visible[0] == 1.0
    assert np.all((inside.corners[..., 0] > 0) & (inside.corners[..., 0] < w))


@pytest.mark.slow
def test_drops_leave_gaps_in_timestamps_not_in_indices() -> None:
    opts = SynthOptions(seconds=3, fps=30, size="160x90", drop=0.25, seed=2)
    source = SyntheticSource(opts)
    frames = list(source)
    t = np.array([f.t for f in frames])
    assert [f.index for f in frames] == list(range(len(frames)))
    assert len(frames) + source.dropped == 90 and 10 < source.dropped < 35
    steps = np.round(np.diff(t) * 30)
    assert np.allclose(np.diff(t) * 30, steps) and steps.max() >= 2 and steps.min() == 1
    assert np.allclose(source.truth().t, t)


def test_reach_moves_the_palm_at_the_set_speed() -> None:
    source = SyntheticSource(SynthOptions(script="reach", speed=1.3))
    t = np.arange(0, 3, 1e-3)
    p = source.renderer.performer.truth(t).positions[:, RIGHT_HAND]
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / 1e-3
    assert abs(speed.max() - 1.3) < 1e-3
    assert np.mean(np.abs(speed - 1.3) < 1e-3) > 0.3  # long constant-speed stretches


def test_open_source_synthetic_and_bad_options() -> None:
    with open_source("synthetic:seconds=0.3,fps=10,size=320x180,script=idle") as src:
        frames = list(src)
        assert [f.t for f in frames] == pytest.approx([0.0, 0.1, 0.2])
        assert frames[0].image.shape == (180, 320, 3)
        assert np.all(np.isfinite(src.truth_at(0.1).positions))
    for spec, name in (
        ("synthetic:fps=abc", "'fps'"),
        ("synthetic:bogus=1", "'bogus'"),
        ("synthetic:size=12", "'size'"),
        ("synthetic:script=dance", "'script'"),
        ("synthetic:noise=-1", "'noise'"),
        ("synthetic:occlude=maybe", "'occlude'"),
    ):
        with pytest.raises(InputError, match=name):
            open_source(spec)


def test_recording_files_agree_with_the_source(tmp_path: Path) -> None:
    opts = SynthOptions(seconds=1.0, fps=20, size="320x180", drop=0.2, seed=4)
    video = write_recording(tmp_path / "rec", opts, progress=False)
    rec = video.parent
    with (rec / "video.timestamps.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["frame", "t"]
    stamps = np.array([float(r[1]) for r in rows[1:]])
    expected, _ = opts.frame_times()
    assert np.array_equal(stamps, expected)
    truth = read_points_csv(rec / "truth.csv")
    assert np.array_equal(truth.t, stamps)
    assert CameraModel.load(rec / "camera.yaml").image_size == (320, 180)
    cap = cv2.VideoCapture(str(video))
    assert math.isclose(cap.get(cv2.CAP_PROP_FPS), 20, rel_tol=1e-3)
    cap.release()
    with open_source(str(video)) as replay:  # the video source reads the timestamps sidecar
        times = [frame.t for frame in replay]
    assert np.allclose(times, stamps, atol=1e-9)


@pytest.mark.slow
def test_occluder_hides_part_of_a_marker_and_visibility_says_how_much() -> None:
    clear = SyntheticSource(SynthOptions(script="static", pitch=8.0, size="640x360"))
    occluded = SyntheticSource(
        SynthOptions(script="static", pitch=8.0, size="640x360", occlude=True)
    )
    partial = 0
    for t in np.arange(0, 5, 0.05):
        seen, hidden = clear.renderer.render(t), occluded.renderer.render(t)
        assert np.all(seen.visible == 1.0) and np.all(hidden.visible <= 1.0)
        covered = hidden.visible < 1.0
        # A marker reported partly hidden has its image changed by the occluder.
        for p in range(6):
            box = np.round(seen.corners[p]).astype(int)
            (x0, y0), (x1, y1) = box.min(axis=0), box.max(axis=0) + 1
            changed = np.any(seen.image[y0:y1, x0:x1] != hidden.image[y0:y1, x0:x1])
            assert changed or not covered[p]
        partial += int(np.any((hidden.visible > 0.05) & (hidden.visible < 0.95)))
    assert partial >= 3


def test_camera_given_to_open_source_replaces_the_options_camera(tmp_path: Path) -> None:
    camera = SynthOptions(size="320x240", fov=50).camera()
    with open_source("synthetic:seconds=0.1,fps=10", camera=camera) as src:
        frame = next(iter(src))
    assert frame.image.shape == (240, 320, 3) and frame.camera is camera
    with pytest.raises(InputError, match="'fov'"):
        open_source("synthetic:fov=60", camera=camera)


def test_motion_blur_smears_a_moving_marker_about_its_true_centre() -> None:
    sharp = SyntheticSource(SynthOptions(script="reach", speed=2.0))
    blurred = SyntheticSource(SynthOptions(script="reach", speed=2.0, exposure=0.02))
    t = 0.7  # the palm is at full speed (2 m/s, about 700 px/s in the image) from 0.6 s
    a, b = sharp.renderer.render(t), blurred.renderer.render(t)
    quad = np.round(a.corners[RIGHT_HAND]).astype(int)
    (x0, y0), (x1, y1) = quad.min(axis=0) - 12, quad.max(axis=0) + 13

    def ink_centroid(image: np.ndarray) -> np.ndarray:
        ink = 255.0 - cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(float)
        ink[ink < 60] = 0  # paper and skin: only the marker's black counts
        ys, xs = np.mgrid[y0:y1, x0:x1]
        return np.array([(ink * xs).sum(), (ink * ys).sum()]) / ink.sum()

    gray_a = cv2.cvtColor(a.image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(float)
    gray_b = cv2.cvtColor(b.image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(float)
    assert np.abs(np.diff(gray_b, axis=1)).max() < 0.6 * np.abs(np.diff(gray_a, axis=1)).max()
    assert np.linalg.norm(ink_centroid(b.image) - ink_centroid(a.image)) < 0.5


def test_frame_count_is_the_frames_one_pass_delivers() -> None:
    src = SyntheticSource(SynthOptions(seconds=2, fps=30, size="64x48", drop=0.3, seed=2))
    assert src.frame_count == len(list(src)) < 60


def test_mjpeg_frames_carry_the_jpeg_a_webcam_would_send_and_its_decoding() -> None:
    spec = "synthetic:seconds=0.2,fps=30,size=160x90,mjpeg=70"
    with open_source(spec) as src:
        frames = list(src)
    with open_source(spec.replace(",mjpeg=70", "")) as src:
        plain = list(src)
    assert len(frames) == len(plain) == 6
    for f, p in zip(frames, plain, strict=True):
        assert f.encoded is not None and f.encoded[:2] == b"\xff\xd8" and p.encoded is None
        decoded = cv2.imdecode(np.frombuffer(f.encoded, np.uint8), cv2.IMREAD_COLOR)
        np.testing.assert_array_equal(f.image, decoded)
        error = np.abs(f.image.astype(int) - p.image).mean()
        assert 0 < error < 8  # a lossy copy of the rendering, close to it
    with pytest.raises(InputError, match="'mjpeg' must be 0"):
        open_source("synthetic:mjpeg=101")


def test_a_paced_source_whose_first_frame_is_slow_keeps_the_clock_from_that_frame(monkeypatch):
    """A realtime source keeps the wall clock from its first frame on: after a slow first frame
    (a cold start), the frames after it still go out no sooner than their times say, not in a
    burst (which would put the frames' time base ahead of the session clock)."""
    import time

    source = SyntheticSource(SynthOptions(seconds=0.5, fps=20, size="160x120"), realtime=True)
    render = source.renderer.render
    calls = []

    def slow_first(t: float):
        calls.append(t)
        if len(calls) == 1:
            time.sleep(0.5)
        return render(t)

    monkeypatch.setattr(source.renderer, "render", slow_first)
    sent = [(time.monotonic(), frame.t) for frame in source]
    (wall0, t0), *rest = sent
    assert len(rest) == len(source.times) - 1 >= 9
    for wall, t in rest:
        assert wall - wall0 >= (t - t0) - 1e-3, (wall - wall0, t - t0)


@pytest.mark.parametrize(("place", "over"), [("forehead", 0.0), ("crown", 90.0), ("cap", 70.0)])
def test_head_marker_sits_on_the_head_where_it_is_worn_facing_out(place: str, over: float) -> None:
    from fanfive.capture.synthetic.performer import HEAD_MARKER_PLACES, JOINT_NAMES, Performer

    performer = Performer("idle", height=1.70, head_marker=place)
    pose = performer.pose(np.linspace(0.0, 3.0, 7))
    head = pose.joints[:, JOINT_NAMES.index("head")]
    out = pose.marker_centres[:, 0] - head
    skin = performer.proportions.head_r + 0.004
    assert np.allclose(np.linalg.norm(out, axis=1), skin + HEAD_MARKER_PLACES[place][1])
    # Marker z points into the head: the outward normal is -z; the angle over the head from
    # the face is measured against the head's own up (the forehead marker's y, turned back).
    forehead = Performer("idle", height=1.70).pose(np.linspace(0.0, 3.0, 7))
    up = Rotation.from_quat(forehead.marker_rotations[:, 0]).apply([0.0, 1.0, 0.0])
    normal = -Rotation.from_quat(pose.marker_rotations[:, 0]).apply([0.0, 0.0, 1.0])
    assert np.allclose(normal, out / np.linalg.norm(out, axis=1, keepdims=True))
    along = np.clip(np.sum(normal * up, axis=1), -1.0, 1.0)
    assert np.allclose(np.degrees(np.arcsin(along)), over, atol=1e-4)
    with pytest.raises(InputError, match="head marker 'chin'"):
        Performer("idle", head_marker="chin")
