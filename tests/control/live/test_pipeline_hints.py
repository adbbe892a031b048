"""The live pipeline hands the measure's joint hints to the IK: hints saying "not seen" leave
the pose as without them, seen elbow hints move the elbows toward them."""

from __future__ import annotations

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.frame import Frame
from fanfive.capture.synthetic.performer import Performer
from fanfive.control.controller.placement import placement_for, ring_slots
from fanfive.control.live.pipeline import LivePipeline
from fanfive.pose.body.skeleton import BONE
from fanfive.pose.filter.point_filter import PointFilter

CAMERA = CameraModel.from_fov(64, 48, 1.2)


def _elbows(hints) -> np.ndarray:
    truth = Performer("show").truth(np.arange(0.0, 3.0, 1 / 30))
    pipeline = LivePipeline(
        lambda frame: truth[frame.index],
        PointFilter("markers"),
        placement_for("booths", 0.8, ring_slots(4)),
        height=1.65,
        joint_hints=hints,
    )
    image = np.zeros((48, 64, 3), np.uint8)
    poses = [pipeline.process(Frame(image, t, i, CAMERA), None).pose for i, t in enumerate(truth.t)]
    last = poses[-1]
    assert last is not None
    return last.joint_positions[[BONE["LeftLowerArm"], BONE["RightLowerArm"]]]


def test_unseen_hints_change_nothing_and_seen_ones_pull_the_elbows():
    unseen = np.column_stack([np.full((8, 3), np.nan), np.zeros(8)])
    plain = _elbows(None)
    np.testing.assert_array_equal(_elbows(lambda: unseen), plain)
    pulled = unseen.copy()
    target = plain + np.array([[-0.25, 0.0, 0.1], [0.25, 0.0, 0.1]])  # each out to its side
    pulled[2, :3], pulled[3, :3] = target
    pulled[2:4, 3] = 1.0
    moved = _elbows(lambda: pulled)
    assert np.all(np.linalg.norm(moved - target, axis=1) < np.linalg.norm(plain - target, axis=1))


def test_the_hints_reach_the_ik_filtered():
    """Elbow hints that jump 3 cm back and forth every frame shake the elbows less through the
    pipeline (its HintsFilter) than the same hints solved as they come."""
    truth = Performer("show").truth(np.arange(0.0, 3.0, 1 / 30))
    place = np.column_stack([np.full((8, 3), np.nan), np.zeros(8)])
    frames = []
    for k in range(len(truth.t)):
        hints = place.copy()
        for row, hand in ((2, 1), (3, 2)):
            hints[row, :3] = truth[k].positions[hand] + [0.0, 0.25, 0.03 * (-1) ** k]
            hints[row, 3] = 1.0
        frames.append(hints)
    now = iter(frames)
    current = {}

    def measure(frame):
        current["hints"] = next(now)
        return truth[frame.index]

    pipeline = LivePipeline(
        measure,
        PointFilter("markers"),
        placement_for("booths", 0.8, ring_slots(4)),
        height=1.65,
        joint_hints=lambda: current["hints"],
    )
    image = np.zeros((48, 64, 3), np.uint8)
    results = [pipeline.process(Frame(image, t, i, CAMERA), None) for i, t in enumerate(truth.t)]
    elbow = BONE["LeftLowerArm"]
    late = [k for k, r in enumerate(results) if r.pose is not None]
    assert len(late) > 10
    filtered = np.array([results[k].pose.joint_positions[elbow] for k in late])
    raw = np.array(
        [pipeline.solver.solve(results[k].points, frames[k]).joint_positions[elbow] for k in late]
    )
    shake = [np.median(np.linalg.norm(np.diff(e, 2, axis=0), axis=1)) for e in (filtered, raw)]
    assert shake[0] < 0.5 * shake[1], shake


def test_a_pose_models_points_are_calibrated_as_landmarks():
    """The live pipeline of a pose model (what `fanfive live --method model` builds) calibrates
    its points as the model's landmarks, not as markers on the skin."""
    from fanfive.pose.body.marker_placement import point_offsets

    truth = Performer("session").truth(np.arange(0.0, 3.0, 1 / 30))
    made = {}
    for kind in ("model", "markers"):
        pipeline = LivePipeline(
            lambda frame: truth[frame.index],
            PointFilter("model"),
            placement_for("booths", 0.8, ring_slots(4)),
            points=kind,
        )
        image = np.zeros((48, 64, 3), np.uint8)
        for i, t in enumerate(truth.t):
            pipeline.process(Frame(image, t, i, CAMERA), None)
        assert pipeline.calibration is not None
        made[kind] = pipeline.calibration
    height = made["model"].skeleton.height
    want = point_offsets(height, None, "model")  # scaled by its first height: within a mm
    np.testing.assert_allclose(made["model"].marker_offsets, want, atol=1e-3)
    assert not np.allclose(made["markers"].marker_offsets, made["model"].marker_offsets)


def test_the_live_calibration_measures_with_the_hints_too():
    """As `fanfive solve` does, the live pipeline's body calibration uses the joint hints of its
    window (segment lengths): given the performer's own shoulders, elbows, hips and knees, its
    calibration says it was hinted; without hints, not."""
    from fanfive.capture.synthetic.performer import JOINT_NAMES

    t = np.arange(0.0, 3.0, 1 / 30)
    pose = Performer("session").pose(t)
    truth = Performer("session").truth(t)
    names = [
        f"{side}_{j}" for j in ("shoulder", "elbow", "hip", "knee") for side in ("left", "right")
    ]
    rows = [JOINT_NAMES.index(n) for n in names]  # HINT_BONES' order
    now = {}

    def measure(frame):
        now["k"] = frame.index
        return truth[frame.index]

    def hints():
        return np.column_stack([pose.joints[now["k"], rows], np.ones(8)])

    made = {}
    for name, given in (("hinted", hints), ("plain", None)):
        pipeline = LivePipeline(
            measure,
            PointFilter("markers"),
            placement_for("booths", 0.8, ring_slots(4)),
            joint_hints=given,
        )
        image = np.zeros((48, 64, 3), np.uint8)
        for i, ti in enumerate(t):
            pipeline.process(Frame(image, ti, i, CAMERA), None)
        assert pipeline.calibration is not None
        made[name] = pipeline.calibration
    assert made["hinted"].hinted and not made["plain"].hinted
    assert "joint hints" in made["hinted"].line()
