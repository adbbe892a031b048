"""``fanfive solve``: a points file -> calibrated skeleton -> IK every sample -> a BVH file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.output_file import writable_output, written_whole
from fanfive.capture.points import PointsTrack, read_points_csv

from . import quaternion as quat
from .body_calibration import BodyCalibration, calibrate_body, height_calibration
from .bvh import write_bvh
from .calibration_file import read_calibration, write_calibration
from .ik import marker_joints
from .joint_hints import HintsTrack
from .skeleton import POINT_BONES, PoseTrack

CALIBRATION_SECONDS = 2.0
"""A live show waits this long for a calibration pose before it first solves."""


@dataclass(frozen=True)
class SolveSummary:
    """What :func:`solve_points_to_bvh` did: ``frames`` written at ``fps``, the calibration it
    used (its :meth:`~fanfive.pose.body.body_calibration.BodyCalibration.line`), and how closely
    the solved joints met the joints the seen points were worn on (median and largest distance,
    metres, before resampling; large where a point was out of the limbs' reach)."""

    frames: int
    fps: float
    calibration: str
    reach_median: float
    reach_max: float

    def line(self) -> str:
        return (
            f"{self.frames} frames at {self.fps:g} fps; {self.calibration}; points reached within "
            f"{self.reach_median * 1e3:.1f} mm median, {self.reach_max * 1e3:.1f} mm max"
        )


@dataclass(frozen=True)
class SolvedTrack:
    """What :func:`solve_points` gives: the calibration used, every sample's pose, per sample
    and point the joint its point was worn on as the calibration places it (the IK's target,
    metres, world frame, NaN where not seen) and the distance from the solved joint to it."""

    calibration: BodyCalibration
    poses: PoseTrack
    targets: np.ndarray
    gap: np.ndarray


def sample_rate(track: PointsTrack) -> float:
    """Frames per second of a track: the reciprocal of its median time step, rounded."""
    dt = np.diff(track.t)
    dt = dt[dt > 0]
    if dt.size == 0:
        return 30.0
    return float(max(1, round(1.0 / float(np.median(dt)))))


def solve_points(
    track: PointsTrack,
    height: float | None = None,
    calibration: BodyCalibration | None = None,
    head_place: np.ndarray | None = None,
    hints: HintsTrack | None = None,
    points: str = "markers",
) -> SolvedTrack:
    """Calibrate (unless ``calibration`` is given) and solve every sample of ``track``.

    The calibration is measured from the track's first seconds, whatever the performer did
    there (:func:`~fanfive.pose.body.body_calibration.calibrate_body`: a T-pose, an A-pose,
    arms down, or ordinary motion), unless ``height`` (metres) asks for the average adult of
    that height. ``head_place``: where the head point is worn; ``hints``: joint hints for
    the same samples (segment lengths, and where the elbows and knees point); ``points``: what
    the points are (:data:`~fanfive.pose.body.marker_placement.POINT_KINDS`: markers on the
    skin, the joints themselves, or a pose model's landmarks).
    """
    if calibration is None:
        if height is not None:
            calibration = height_calibration(height, head_place, points)
        else:
            calibration = calibrate_body(track, head_place, hints, points)
    solver = calibration.solver()
    solved = solver.solve_track(track, hints)
    targets = marker_joints(
        calibration.skeleton,
        track.positions,
        quat.multiply(track.rotations, calibration.mounting),
        calibration.marker_offsets,
        hints=None if hints is None else hints.usable_positions(),
    )
    gap = np.linalg.norm(solved.joint_positions[:, POINT_BONES] - targets, axis=-1)
    return SolvedTrack(calibration, solved, targets, gap)


def solve_points_to_bvh(
    points_path: str | Path,
    out_path: str | Path,
    height: float | None = None,
    fps: float | None = None,
    calibration_path: str | Path | None = None,
    save_calibration: str | Path | None = None,
    head_place: np.ndarray | None = None,
    points: str = "markers",
    hints: HintsTrack | None = None,
) -> SolveSummary:
    """Solve every sample of a points file and write the motion as BVH.

    The calibration (skeleton, how each marker is worn) is read from ``calibration_path``, or
    measured from the recording's first seconds (:func:`solve_points`); ``save_calibration``
    writes it for reuse; ``hints`` (one row per sample) guide the elbows and knees. The poses
    are resampled to ``fps`` (default: the points' own median
    rate): BVH needs a fixed frame time.
    """
    writable_output(out_path, "--out")
    if save_calibration is not None:
        writable_output(save_calibration, "--save-calibration")
    calibration = None if calibration_path is None else read_calibration(calibration_path)
    track = read_points_csv(points_path)
    if len(track) == 0:
        raise InputError(f"{points_path}: no samples")
    try:
        if hints is not None and len(hints) != len(track):
            raise InputError(f"the joint hints have {len(hints)} rows for {len(track)} samples")
        solved = solve_points(track, height, calibration, head_place, hints=hints, points=points)
    except InputError as exc:
        raise InputError(f"{points_path}: {exc}; give --height instead") from None
    rate = sample_rate(track) if fps is None else fps
    skeleton = solved.calibration.skeleton
    poses = solved.poses.resampled(skeleton, rate)
    if save_calibration is not None:
        write_calibration(save_calibration, solved.calibration, "--save-calibration")
    with written_whole(out_path, "--out") as partial:
        write_bvh(partial, skeleton, poses)
    gap = solved.gap[np.isfinite(solved.gap)]
    return SolveSummary(
        len(poses),
        rate,
        solved.calibration.line(),
        float(np.median(gap)) if gap.size else float("nan"),
        float(gap.max()) if gap.size else float("nan"),
    )
