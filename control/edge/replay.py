"""A recorded performer as the capture process: a points file solved once, then published at a
fixed rate through the same :class:`~.publisher.PerformerPublisher` the live show uses, so a
deployment can be exercised (``fanfive bench scale``, the tests) without a camera competing for
the cores.

At publish time ``t`` (seconds from the start) the frame is the recording's sample nearest to
``t`` played forward then backward (a recording of 10 s plays 0..10 s, 10..0 s, ...: the motion
never jumps), stamped ``t``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.points import SixPoints, read_points_csv
from fanfive.pose.body.skeleton import SkeletonPose
from fanfive.pose.body.solve import solve_points

from .credentials import Credentials
from .publisher import PerformerPublisher


@dataclass(frozen=True)
class ReplayFrame:
    """What the publisher reads of a live result."""

    points: SixPoints
    pose: SkeletonPose | None


class PointsReplay:
    """``points_path`` solved (its own calibration), ready to publish at ``rate_hz``."""

    def __init__(self, points_path: str | Path, rate_hz: float = 60.0) -> None:
        self.track = read_points_csv(points_path)
        self.solved = solve_points(self.track)
        self.rate_hz = rate_hz
        self.span = float(self.track.t[-1] - self.track.t[0])

    def frame(self, t: float) -> ReplayFrame:
        """The frame published at ``t`` seconds (see the module docstring)."""
        tr, poses = self.track, self.solved.poses
        phase = t % (2 * self.span) if self.span > 0 else 0.0
        at = tr.t[0] + (phase if phase <= self.span else 2 * self.span - phase)
        k = int(np.clip(np.searchsorted(tr.t, at), 0, len(tr) - 1))
        points = SixPoints(t, tr.positions[k], tr.rotations[k], tr.confidence[k])
        pose = SkeletonPose(
            t, poses.root_positions[k], poses.local_rotations[k], poses.joint_positions[k]
        )
        return ReplayFrame(points, pose)

    def publish(
        self,
        url: str,
        credentials: Credentials,
        seconds: float,
        stop: threading.Event | None = None,
    ) -> int:
        """Publish for ``seconds`` (or until ``stop``) at :attr:`rate_hz` on the wall clock;
        returns the frames published."""
        publisher = PerformerPublisher(url, credentials, lambda: self.solved.calibration)
        stop = stop or threading.Event()
        start = time.monotonic()
        k = 0
        try:
            while k < seconds * self.rate_hz and not stop.is_set():
                publisher.send(self.frame(k / self.rate_hz))
                k += 1
                delay = start + k / self.rate_hz - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
        finally:
            publisher.close()
        return k
