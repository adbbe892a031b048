"""The model's joint hints: which landmark each bone gets, the performer's own left on a real
video, placement on the image rays, the joints file and ``fanfive track``'s writing of it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from model_video import SIMULATED_DT, tracked_video, video_frames

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.pose.evaluation.model import SIDE_CHECKS, sides_agree
from fanfive.pose.model.blazepose import PoseLandmarks
from fanfive.pose.model.joint_hints import (
    HINT_BONES,
    HINT_COLUMNS,
    JointHints,
    JointHintsTrack,
    JointHintsWriter,
    joint_hints_path,
    read_joint_hints_csv,
)
from fanfive.pose.model.six_points import model_observations, place_world_landmarks

from synthetic_landmarks import off_shape_landmarks, synthetic_landmarks

MEDIAPIPE_POSE_LANDMARK_NAMES = {
    11: "left_shoulder",
    12: "right_shoulder",
    13: "left_elbow",
    14: "right_elbow",
    23: "left_hip",
    24: "right_hip",
    25: "left_knee",
    26: "right_knee",
}
"""MediaPipe's ``PoseLandmark`` enum (mediapipe/python/solutions/pose.py), as published."""
BONE_JOINT = {
    "LeftUpperArm": "left_shoulder",
    "RightUpperArm": "right_shoulder",
    "LeftLowerArm": "left_elbow",
    "RightLowerArm": "right_elbow",
    "LeftUpperLeg": "left_hip",
    "RightUpperLeg": "right_hip",
    "LeftLowerLeg": "left_knee",
    "RightLowerLeg": "right_knee",
}
"""The joint each Unity HumanBodyBones bone starts at."""


def test_each_hint_is_the_landmark_of_its_bones_start_joint_in_the_fixed_order() -> None:
    assert HINT_BONES == (
        "LeftUpperArm",
        "RightUpperArm",
        "LeftLowerArm",
        "RightLowerArm",
        "LeftUpperLeg",
        "RightUpperLeg",
        "LeftLowerLeg",
        "RightLowerLeg",
    )
    cam = CameraModel.from_fov(1280, 720, math.radians(70), camera_pose((0.1, 1.2, 0.0), 0.1))
    lm, truth_cam = synthetic_landmarks(cam, np.array([0.2, 0.9, 2.7]))
    _, hints = model_observations(lm, cam, 0.25)
    by_name = {name: i for i, name in MEDIAPIPE_POSE_LANDMARK_NAMES.items()}
    expected = [truth_cam[by_name[BONE_JOINT[bone]]] for bone in HINT_BONES]
    # The made-up body fits its own landmarks exactly: each hint is its joint's true position.
    np.testing.assert_allclose(hints.positions, cam.camera_to_world(np.array(expected)), atol=1e-6)
    assert hints.t == 0.25 and np.all(hints.confidence == 1.0)


def test_unseen_joints_are_nan_with_confidence_zero() -> None:
    cam = CameraModel.from_fov(640, 480, math.radians(70))
    lm, _ = synthetic_landmarks(cam, np.array([0.0, 1.0, 2.5]))
    vis = lm.visibility.copy()
    vis[[13, 26]] = 0.3  # the left elbow and the right knee hidden
    lm = PoseLandmarks(lm.image, vis, lm.presence, lm.world, 1.0, lm.roi, lm.aux)
    _, hints = model_observations(lm, cam, 0.0)
    hidden = [HINT_BONES.index("LeftLowerArm"), HINT_BONES.index("RightLowerLeg")]
    assert np.all(np.isnan(hints.positions[hidden])) and np.all(hints.confidence[hidden] == 0)
    assert np.all(np.isfinite(np.delete(hints.positions, hidden, axis=0)))
    _, none = model_observations(None, cam, 1.0)
    assert np.all(np.isnan(none.positions)) and none.confidence.sum() == 0


def test_hints_lie_on_their_landmarks_rays_at_the_fits_depth() -> None:
    cam = CameraModel.from_fov(
        1280, 720, math.radians(75), camera_pose((0.2, 1.3, -0.1), 0.15, -0.1),
        distortion=np.array([-0.25, 0.025, 0.0, 0.0, 0.0]),
    )  # fmt: skip
    lm = off_shape_landmarks(cam, 7)
    placed = place_world_landmarks(lm, cam)
    assert placed is not None
    _, hints = model_observations(lm, cam, 0.0)
    index = [11, 12, 13, 14, 23, 24, 25, 26]
    off = np.linalg.norm(cam.project(hints.positions) - lm.image[index, :2], axis=1)
    np.testing.assert_array_less(off, 0.5)
    np.testing.assert_allclose(cam.world_to_camera(hints.positions)[:, 2], placed[index, 2])


@pytest.mark.slow
def test_left_hints_are_the_performers_own_left_on_a_real_video() -> None:
    """The man in pose2sim's cam01 faces the camera (his face is in view), so his own left is
    on the image's right, which is world +x for the default camera (looking along +z, x to the
    image's right). His left shoulder, elbow and hip hints must lie at larger world x than his
    right ones, each elbow nearer the same side's hand (the six points, the performer's own)
    than the other hand, and each knee on the shorter path from the same side's hip to the same
    side's foot (a six point) than the other knee (his knees cross in the balance moves, so
    their order in x does not hold)."""
    h, w = video_frames()[0].shape[:2]
    cam = CameraModel.from_fov(w, h, math.radians(60))
    checks = []
    for i, lm in enumerate(tracked_video()):
        if lm is None:
            continue
        points, hints = model_observations(lm, cam, i * SIMULATED_DT)
        if np.all(hints.confidence > 0) and np.all(points.confidence > 0):
            checks.append(sides_agree(hints.positions, points.positions))
    assert len(checks) >= 90
    rates = np.mean(checks, axis=0)
    assert np.all(rates >= 0.95), dict(zip(SIDE_CHECKS, rates.round(3), strict=True))


def test_joints_file_round_trips_with_nan_and_names_a_bad_value(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    samples = []
    for k in range(5):
        pos, conf = rng.normal(size=(8, 3)), rng.uniform(0.5, 1.0, 8)
        pos[k], conf[k] = np.nan, 0.0
        samples.append(JointHints(k / 30, pos, conf))
    path = tmp_path / "points.joints.csv"
    with JointHintsWriter(path) as w:
        for s in samples:
            w.write(s)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:5] == ["t", "LeftUpperArm_x", "LeftUpperArm_y", "LeftUpperArm_z",
                          "LeftUpperArm_confidence"]  # fmt: skip
    assert tuple(header) == HINT_COLUMNS and len(header) == 1 + 8 * 4
    track = read_joint_hints_csv(path)
    want = JointHintsTrack.from_samples(samples)
    np.testing.assert_array_equal(track.t, want.t)
    np.testing.assert_allclose(track.positions, want.positions, rtol=1e-8)
    np.testing.assert_allclose(track.confidence, want.confidence, rtol=1e-8)
    assert len(track) == 5 and np.isnan(track[2].positions[2]).all()
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace("nan", "oops", 1)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"points\.joints\.csv:4: .* is not a number: 'oops'"):
        read_joint_hints_csv(path)


def test_a_nan_joint_with_confidence_is_refused() -> None:
    pos = np.zeros((8, 3))
    pos[3] = np.nan
    with pytest.raises(InputError, match="confidence 0"):
        JointHints(0.0, pos, np.ones(8))
    with pytest.raises(InputError, match="shape"):
        JointHints(0.0, np.zeros((6, 3)), np.ones(6))


def test_the_default_joints_file_is_named_after_the_points_file() -> None:
    assert joint_hints_path("out/run1.csv") == Path("out/run1.joints.csv")
