"""BlazePose on onnxruntime: its pre/post-processing pieces, agreement with MediaPipe's own Pose
on real photos and a real video, and the six points placed in the room."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from model_video import SIMULATED_DT, model, tracked_video, video_frames

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.capture.points import HEAD, LEFT_HAND, RIGHT_HAND, read_points_csv
from fanfive.control.commands.cli import main
from fanfive.pose.evaluation.model import six_xy
from fanfive.pose.model.blazepose import (
    BlazePoseModel,
    BlazePoseTracker,
    PoseLandmarks,
    Roi,
    default_threads,
    estimate_landmarks,
    refine_from_heatmap,
    ssd_anchors,
)
from fanfive.pose.model.joint_hints import read_joint_hints_csv
from fanfive.pose.model.six_points import (
    MIN_VISIBILITY,
    SIX_LANDMARKS,
    depth_at,
    model_six_points,
    place_world_landmarks,
    six_points_2d,
)

from data_cache import (
    CACHE,
    mediapipe_pose_reference,
    pose2sim_cam01_mp4,
    skimage_astronaut_png,
)
from synthetic_landmarks import off_shape_landmarks, synthetic_landmarks


def _still_images() -> list[Path]:
    frames = video_frames()
    folder = CACHE / "pose2sim-0.10.49"
    paths = []
    for i in (0, 33, 66, 99):
        p = folder / f"cam01_frame{i:03d}.png"
        if not p.is_file():
            cv2.imwrite(str(p), frames[i])
        paths.append(p)
    return [*paths, skimage_astronaut_png()]


# ---- pieces against independent formulas --------------------------------------------------


def test_ssd_anchors_cover_the_three_feature_maps_of_the_224_input() -> None:
    a = ssd_anchors()
    assert a.shape == (28 * 28 * 2 + 14 * 14 * 2 + 7 * 7 * 6, 2)
    np.testing.assert_allclose(a[0], [0.5 / 28, 0.5 / 28])
    np.testing.assert_allclose(a[1], a[0])  # two anchors per cell at stride 8
    np.testing.assert_allclose(a[2], [1.5 / 28, 0.5 / 28])
    np.testing.assert_allclose(a[1568], [0.5 / 14, 0.5 / 14])
    last = a[-6:]
    np.testing.assert_allclose(last, np.tile([6.5 / 7, 6.5 / 7], (6, 1)))


@pytest.mark.parametrize("angle", [0.0, 0.7, 2.0, -2.5, math.pi / 2])
def test_roi_points_from_hip_centre_towards_the_scale_point(angle: float) -> None:
    kp0 = np.array([300.0, 200.0])
    direction = np.array([math.cos(angle), math.sin(angle)])
    roi = Roi.from_keypoints(kp0, kp0 + 80.0 * direction)
    assert roi.size == pytest.approx(2 * 80 * 1.25)
    m = roi.crop_matrix(256)
    to_image = lambda u, v: m[:, :2] @ [u, v] + m[:, 2]  # noqa: E731
    np.testing.assert_allclose(to_image(128, 128), kp0, atol=1e-9)
    # The crop's top centre lies half a side from the centre towards kp1: the body stands up.
    np.testing.assert_allclose(to_image(128, 0), kp0 + roi.size / 2 * direction, atol=1e-9)
    corners = np.array([to_image(0, 0), to_image(256, 0), to_image(256, 256)])
    assert np.linalg.norm(corners[1] - corners[0]) == pytest.approx(roi.size)
    assert np.linalg.norm(corners[2] - corners[1]) == pytest.approx(roi.size)


def test_heatmap_refinement_moves_to_the_weighted_centre_only_when_confident() -> None:
    hm = np.full((64, 64, 3), -20.0, dtype=np.float32)
    # Landmark 0: a confident symmetric blob centred between cells 40 and 41 in x, at row 20.
    for dc, logit in ((0, 3.0), (1, 3.0), (-1, 0.0), (2, 0.0)):
        hm[20, 40 + dc, 0] = logit
    # Landmark 1: a weak blob (peak sigmoid 0.27 < 0.5) stays where the regression put it.
    hm[10, 10, 1] = -1.0
    xy = np.array([[41.3 / 64, 20.2 / 64], [10.4 / 64, 10.4 / 64], [-0.5, 0.5]])
    out = refine_from_heatmap(xy, hm)
    np.testing.assert_allclose(out[0], [40.5 / 64, 20 / 64], atol=1e-6)
    np.testing.assert_allclose(out[1:], xy[1:])


@pytest.mark.slow
def test_detector_finds_one_person_and_the_roi_covers_them() -> None:
    img = cv2.imread(str(_still_images()[0]))
    rois = model().detect(img)
    assert len(rois) >= 1
    lm = model().landmarks(img, rois[0])
    assert lm is not None
    inside = np.linalg.norm(lm.image[:, :2] - rois[0].centre, axis=1) < rois[0].size / 2 * 1.5
    assert inside.all()


# ---- against MediaPipe's own Pose -----------------------------------------------------------


@pytest.mark.slow
def test_six_points_match_mediapipe_on_real_photos() -> None:
    paths = _still_images()
    ref = np.load(mediapipe_pose_reference("stills", paths, video=False))
    errors = []
    for k, path in enumerate(paths):
        lm = estimate_landmarks(cv2.imread(str(path)), model())
        assert (lm is not None) == bool(ref["found"][k]), path.name
        assert lm is not None
        ref_seen = six_points_2d_from(ref["image"][k], ref["visibility"][k])
        ours = six_xy(lm.image)
        err = np.linalg.norm(ours - six_xy(ref["image"][k]), axis=1)
        errors.extend(err[ref_seen])
    assert len(errors) >= 20
    assert np.median(errors) <= 2.0, np.round(errors, 2)


def six_points_2d_from(image: np.ndarray, visibility: np.ndarray) -> np.ndarray:
    """Which of the six points MediaPipe itself sees (visibility of the pair >= 0.5)."""
    idx = np.array(SIX_LANDMARKS)
    return np.minimum(visibility[idx[:, 0]], visibility[idx[:, 1]]) >= MIN_VISIBILITY


@pytest.mark.slow
def test_tracking_matches_mediapipe_on_the_real_video_within_2_px_median() -> None:
    ref = np.load(mediapipe_pose_reference("cam01", [pose2sim_cam01_mp4()], video=True))
    ours = tracked_video()
    assert len(ours) == len(ref["found"]) == 100
    both = [i for i, lm in enumerate(ours) if lm is not None and ref["found"][i]]
    assert len(both) >= 95
    mine = np.stack([six_xy(ours[i].image) for i in both])  # type: ignore[union-attr]
    err = np.linalg.norm(mine - six_xy(ref["image"][both]), axis=2)  # (frames, 6)
    per_point = np.median(err, axis=0)
    assert np.all(per_point <= 2.0), np.round(per_point, 2)


@pytest.mark.slow
def test_model_points_on_the_real_video_reproject_onto_their_landmarks_and_mediapipes() -> None:
    """Through the whole placement (fit, ray, world frame) on a real video with the camera a
    user without a camera file gets: every seen point projects back onto the model's own 2D
    point within 0.5 px, at the fit's depth, and so within 2 px (median per point) of
    MediaPipe's."""
    ref = np.load(mediapipe_pose_reference("cam01", [pose2sim_cam01_mp4()], video=True))
    h, w = video_frames()[0].shape[:2]
    cam = CameraModel.from_fov(w, h, math.radians(60))
    idx = np.array(SIX_LANDMARKS)
    on_ray, to_mediapipe = [], []
    for i, lm in enumerate(tracked_video()):
        if lm is None or not ref["found"][i]:
            continue
        sample = model_six_points(lm, cam, i * SIMULATED_DT)
        seen = sample.confidence > 0
        px = cam.project(sample.positions)
        xy, _ = six_points_2d(lm)
        on_ray.append(np.linalg.norm(px - xy, axis=1)[seen])
        placed = place_world_landmarks(lm, cam)
        assert placed is not None
        fit_z = (placed[idx[:, 0], 2] + placed[idx[:, 1], 2]) / 2
        np.testing.assert_allclose(cam.world_to_camera(sample.positions)[seen, 2], fit_z[seen])
        to_mediapipe.append(
            np.where(seen, np.linalg.norm(px - six_xy(ref["image"][i]), axis=1), np.nan)
        )
    assert len(on_ray) >= 95
    assert np.concatenate(on_ray).max() <= 0.5
    per_point = np.nanmedian(np.array(to_mediapipe), axis=0)
    assert np.all(per_point <= 2.0), np.round(per_point, 2)


def test_six_points_found_in_95_percent_of_video_frames_left_and_right_the_subjects_own() -> None:
    ours = tracked_video()
    found = np.array(
        [lm is not None and bool(np.all(six_points_2d(lm)[1] > 0)) for lm in ours], dtype=bool
    )
    assert found.mean() >= 0.95
    # The man faces the camera throughout (his blurred face is in view), so his own left
    # shoulder and hip are on the image's right.
    lms = [lm for lm in ours if lm is not None]
    faces = np.mean([lm.world[0, 2] < (lm.world[23, 2] + lm.world[24, 2]) / 2 for lm in lms])
    shoulders = np.mean([lm.image[11, 0] > lm.image[12, 0] for lm in lms])
    hips = np.mean([lm.image[23, 0] > lm.image[24, 0] for lm in lms])
    assert faces >= 0.95 and shoulders >= 0.95 and hips >= 0.95


def test_detector_runs_only_on_the_first_frame_while_tracking_holds() -> None:
    tracker = BlazePoseTracker(model())
    frames = video_frames()[:10]
    results = [tracker(img, i * SIMULATED_DT) for i, img in enumerate(frames)]
    assert all(r is not None for r in results)
    assert tracker.detector_runs == 1
    tracker.reset()
    assert tracker(frames[0], 1.0) is not None
    assert tracker.detector_runs == 2


@pytest.mark.slow
def test_track_method_model_writes_points_and_annotated_video(tmp_path: Path) -> None:
    clip = tmp_path / "clip.mp4"
    frames = video_frames()[:12]
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(clip), cv2.VideoWriter.fourcc(*"mp4v"), 60.0, (w, h))
    for f in frames:
        out.write(f)
    out.release()
    points, video = tmp_path / "points.csv", tmp_path / "annotated.mp4"
    cmd = [sys.executable, "-m", "fanfive.control", "-q", "track", str(clip), "--method"]
    res = subprocess.run(
        [*cmd, "model", "--out", str(points), "--annotated", str(video)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    track = read_points_csv(points)
    assert len(track) == 12
    assert np.all(track.confidence > 0)
    hints = read_joint_hints_csv(tmp_path / "points.joints.csv")  # the default, beside --out
    np.testing.assert_array_equal(hints.t, track.t)
    assert np.mean(hints.confidence > 0) >= 0.9
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    cap.release()


def test_track_joints_out_names_the_file_and_is_refused_for_markers(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "fanfive.control", "-q", "track", "synthetic:seconds=0.2"]
    run = lambda *a: subprocess.run([*cmd, *a], capture_output=True, text=True, timeout=120)  # noqa: E731
    res = run("--out", str(tmp_path / "p.csv"), "--joints-out", str(tmp_path / "j.csv"))
    assert res.returncode == 2
    assert (
        res.stderr.strip()
        .splitlines()[-1]
        .endswith("--joints-out: only with --method model (markers see no joints)")
    )
    assert not (tmp_path / "p.csv").exists()
    res = run("--method", "model", "--out", str(tmp_path / "p.csv"), "--joints-out",
              str(tmp_path / "p.csv"))  # fmt: skip
    assert res.returncode == 2 and "is the points file" in res.stderr


# ---- six points in the room -----------------------------------------------------------------


def test_pnp_places_the_world_landmarks_where_the_body_stands() -> None:
    cam = CameraModel.from_fov(640, 480, math.radians(70), camera_pose((0.2, 1.3, -0.1), 0.1, 0.15))
    lm, truth_cam = synthetic_landmarks(cam, np.array([0.4, 0.95, 2.6]))
    placed = place_world_landmarks(lm, cam)
    assert placed is not None
    np.testing.assert_allclose(placed, truth_cam, atol=1e-4)
    sample = model_six_points(lm, cam, 0.5)
    idx = np.array(SIX_LANDMARKS)
    truth_world = cam.camera_to_world((truth_cam[idx[:, 0]] + truth_cam[idx[:, 1]]) / 2)
    # Hands and feet are single landmarks; the hips lie at one depth, so the ray through their
    # 2D midpoint meets their 3D midpoint. The ears do not (up to 0.3 m apart in depth here):
    # the head is on the ray of their 2D midpoint, millimetres from their 3D midpoint.
    np.testing.assert_allclose(sample.positions[1:], truth_world[1:], atol=1e-4)
    assert np.linalg.norm(sample.positions[HEAD] - truth_world[HEAD]) < 5e-3
    assert np.all(np.isnan(sample.rotations))


@pytest.mark.parametrize("k1", [0.0, -0.25])
def test_model_points_lie_on_their_image_rays_at_the_fits_depth(k1: float) -> None:
    cam = CameraModel.from_fov(
        1280,
        720,
        math.radians(75),
        camera_pose((0.2, 1.3, -0.1), 0.15, -0.1),
        distortion=np.array([k1, 0.4 * k1**2, 0.0, 0.0, 0.0]),
    )
    for seed in range(4):
        lm = off_shape_landmarks(cam, seed)
        placed = place_world_landmarks(lm, cam)
        assert placed is not None
        xy, _ = six_points_2d(lm)
        idx = np.array(SIX_LANDMARKS)
        fit = (placed[idx[:, 0]] + placed[idx[:, 1]]) / 2  # the fit's own six points
        fit_px = cam.project(cam.camera_to_world(fit))
        assert np.median(np.linalg.norm(fit_px - xy, axis=1)) > 2.0  # the fit is off the rays
        sample = model_six_points(lm, cam, 0.0)
        # On the ray: projecting with the camera model (projectPoints, lens included) lands on
        # the 2D point; the depth (camera z) is the fit's, so the point moved across its ray.
        np.testing.assert_array_less(
            np.linalg.norm(cam.project(sample.positions) - xy, axis=1), 0.5
        )
        np.testing.assert_allclose(
            cam.world_to_camera(sample.positions)[:, 2], fit[:, 2], atol=1e-9
        )


def test_low_visibility_points_are_unseen_not_zero() -> None:
    cam = CameraModel.from_fov(640, 480, math.radians(70))
    lm, _ = synthetic_landmarks(cam, np.array([0.0, 1.0, 2.5]))
    vis = lm.visibility.copy()
    vis[16] = 0.2  # right wrist occluded
    lm = PoseLandmarks(lm.image, vis, lm.presence, lm.world, 1.0, lm.roi, lm.aux)
    xy, conf = six_points_2d(lm)
    assert conf[RIGHT_HAND] == 0 and np.all(np.isnan(xy[RIGHT_HAND]))
    sample = model_six_points(lm, cam, 0.0)
    assert sample.confidence[RIGHT_HAND] == 0 and np.all(np.isnan(sample.positions[RIGHT_HAND]))
    assert sample.confidence[LEFT_HAND] == 1.0
    assert model_six_points(None, cam, 0.0).confidence.sum() == 0


def test_depth_at_ignores_holes_and_the_background_behind_an_edge() -> None:
    depth = np.full((100, 100), 3.0, dtype=np.float32)  # wall
    depth[:, :50] = 1.80  # a body filling the left half
    depth[40:60, 46:50] = np.nan  # a hole at the body's edge
    depth[50, 48] = 0.0  # a zero (no measurement)
    z = depth_at(depth, np.array([[49.0, 50.0], [75.0, 50.0], [np.nan, 1.0], [-30.0, -30.0]]))
    assert z[0] == pytest.approx(1.80)
    assert z[1] == pytest.approx(3.0)
    assert np.isnan(z[2]) and np.isnan(z[3])


def test_two_onnxruntime_threads_give_the_very_landmarks_one_gives() -> None:
    """The full model's default of two threads changes its speed, not its output (so a replay
    reproduces a show whatever threads either used)."""
    assert default_threads("full") == min(2, os.cpu_count() or 1)
    assert default_threads("lite") == 1
    one, two = (BlazePoseTracker(BlazePoseModel("full", threads=k)) for k in (1, 2))
    for i, img in enumerate(video_frames()[:4]):
        a, b = one(img, i * SIMULATED_DT), two(img, i * SIMULATED_DT)
        assert a is not None and b is not None
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_array_equal(a.world, b.world)


def test_unknown_or_missing_landmark_model_is_an_input_error() -> None:
    with pytest.raises(InputError, match="choose one of lite, full, heavy"):
        BlazePoseModel("medium")
    with pytest.raises(InputError, match="threads"):
        BlazePoseModel("lite", threads=0)


def test_model_accuracy_names_a_missing_video(tmp_path: Path, capsys) -> None:
    assert main(["model-accuracy", str(tmp_path / "none.mp4")]) == 2
    assert "none.mp4: no such video file" in capsys.readouterr().err
