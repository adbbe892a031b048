"""The live pipeline's body calibration: a held pose freezes it after 2 s, ordinary motion
refines a first one until 10 s; a saved calibration is used from the first frame; the frozen
one reaches the recording (``calibration.json``) and reads back the same."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsTrack, SixPoints
from fanfive.capture.synthetic.performer import Performer
from fanfive.control.controller.placement import InFrontPlacement
from fanfive.control.live.calibration_record import CALIBRATION_FILE, calibration_writer
from fanfive.control.live.pipeline import LivePipeline
from fanfive.pose.body.body_calibration import BodyCalibration
from fanfive.pose.body.calibration_file import read_calibration
from fanfive.pose.filter.point_filter import PointFilter

CAMERA = CameraModel.from_fov(64, 48, 70.0)


def _run(
    script: str, seconds: float, given: BodyCalibration | None = None, out: Path | None = None
):
    pose = Performer(script, height=1.7).pose(np.arange(0, seconds, 1 / 30))
    track = PointsTrack(pose.t, pose.points, pose.marker_rotations, np.ones((len(pose.t), 6)))
    samples = {float(t): track[k] for k, t in enumerate(track.t)}

    def measure(frame: Frame) -> SixPoints:
        return samples[frame.t]

    frozen: list[BodyCalibration] = []
    pipeline = LivePipeline(
        measure,
        PointFilter("markers"),
        InFrontPlacement(0.8),
        calibration=given,
        on_calibrated=frozen.append if out is None else calibration_writer(out),
    )
    image = np.zeros((48, 64, 3), np.uint8)
    first_pose = None
    for k, t in enumerate(track.t):
        result = pipeline.process(Frame(image, float(t), k, CAMERA), None)
        if first_pose is None and result.pose is not None:
            first_pose = float(t)
    return pipeline, frozen, first_pose


def test_a_held_pose_is_frozen_after_two_seconds_and_written_into_the_recording(
    tmp_path: Path,
) -> None:
    pipeline, _, first_pose = _run("session", 3.0, out=tmp_path)
    assert pipeline.frozen and pipeline.calibration is not None
    assert pipeline.calibration.kind == "A-pose"
    assert first_pose is not None and 1.9 < first_pose < 2.2
    back = read_calibration(tmp_path / CALIBRATION_FILE)
    np.testing.assert_array_equal(back.skeleton.offsets, pipeline.calibration.skeleton.offsets)


def test_ordinary_motion_is_refined_until_ten_seconds_then_frozen() -> None:
    pipeline, frozen, first_pose = _run("show", 10.5)
    assert first_pose is not None and first_pose < 2.2  # a first calibration after 2 s
    assert len(frozen) == 1 and frozen[0].kind == "motion" and frozen[0].seconds >= 9.9
    assert pipeline.frozen and pipeline.calibration is frozen[0]


def test_a_saved_calibration_is_used_from_the_first_frame() -> None:
    held, _, _ = _run("session", 3.0)
    assert held.calibration is not None
    _, frozen, first_pose = _run("show", 0.5, given=held.calibration)
    assert first_pose == 0.0 and frozen == [held.calibration]
