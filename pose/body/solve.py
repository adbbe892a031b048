"""``fanfive solve``: a points file -> calibrated skeleton -> IK every sample -> a BVH file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.output_file import writable_output, written_whole
from fanfive.capture.points import PointsTrack, read_points_csv

from .bvh import write_bvh
from .calibration import calibrate_skeleton, measure_mounting
from .ik import PoseSolver
from .skeleton import POINT_BONES, Skeleton

CALIBRATION_SECONDS = 2.0
"""The recording's first seconds are its calibration pose (T or A)."""


def calibration_samples(track: PointsTrack) -> PointsTrack:
    """The samples of ``track``'s first :data:`CALIBRATION_SECONDS` (its calibration pose)."""
    first = track.t <= track.t[0] + CALIBRATION_SECONDS
    return PointsTrack(
        track.t[first], track.positions[first], track.rotations[first], track.confidence[first]
    )


@dataclass(frozen=True)
class SolveSummary:
    """What :func:`solve_points_to_bvh` did: ``frames`` written at ``fps``, the skeleton's
    ``height`` (metres) and how it was obtained (``"height"`` or ``"calibration pose"``), and
    how closely the solved joints met the points that were seen (median and largest distance,
    metres, before resampling; large where a point was out of the limbs' reach)."""

    frames: int
    fps: float
    height: float
    skeleton_from: str
    reach_median: float
    reach_max: float

    def line(self) -> str:
        return (
            f"{self.frames} frames at {self.fps:g} fps, skeleton {self.height:.2f} m "
            f"(from {self.skeleton_from}), points reached within "
            f"{self.reach_median * 1e3:.1f} mm median, {self.reach_max * 1e3:.1f} mm max"
        )


def sample_rate(track: PointsTrack) -> float:
    """Frames per second of a track: the reciprocal of its median time step, rounded."""
    dt = np.diff(track.t)
    dt = dt[dt > 0]
    if dt.size == 0:
        return 30.0
    return float(max(1, round(1.0 / float(np.median(dt)))))


def solve_points_to_bvh(
    points_path: str | Path,
    out_path: str | Path,
    height: float | None = None,
    fps: float | None = None,
) -> SolveSummary:
    """Solve every sample of a points file and write the motion as BVH.

    The recording is expected to start with :data:`CALIBRATION_SECONDS` of T- or A-pose: the
    markers' mounting (marker axes to bone axes) is measured there, and so is the skeleton
    unless ``height`` (metres) asks for the average adult of that height instead. The poses
    are resampled to ``fps`` (default: the points' own median rate): BVH needs a fixed frame
    time.
    """
    writable_output(out_path, "--out")
    track = read_points_csv(points_path)
    if len(track) == 0:
        raise InputError(f"{points_path}: no samples")
    calibration = calibration_samples(track)
    if height is not None:
        skeleton = Skeleton.from_height(height)
        source = "height"
    else:
        try:
            skeleton = calibrate_skeleton(calibration)
        except InputError as exc:
            raise InputError(f"{points_path}: {exc}; give --height instead") from None
        source = "calibration pose"
    mounting = measure_mounting(calibration, skeleton)
    rate = sample_rate(track) if fps is None else fps
    solved = PoseSolver(skeleton, mounting).solve_track(track)
    gap = np.linalg.norm(solved.joint_positions[:, POINT_BONES] - track.positions, axis=-1)
    gap = gap[np.isfinite(gap)]
    poses = solved.resampled(skeleton, rate)
    with written_whole(out_path, "--out") as partial:
        write_bvh(partial, skeleton, poses)
    return SolveSummary(
        len(poses),
        rate,
        skeleton.height,
        source,
        float(np.median(gap)) if gap.size else float("nan"),
        float(gap.max()) if gap.size else float("nan"),
    )
