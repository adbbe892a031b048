"""One performer frame through the whole pipeline: six points -> filter -> IK -> controller.

The live loop and ``fanfive replay`` run this per frame. Unless a saved calibration is given,
the first seconds of filtered points measure the performer's skeleton (unless a height is
given) and how each marker is worn
(:func:`~fanfive.pose.body.body_calibration.calibrate_body`): after
:data:`~fanfive.pose.body.solve.CALIBRATION_SECONDS` a pose held that long (T, A, arms down) is
the calibration; otherwise a first one from those seconds is refined from the ordinary motion
until :data:`~fanfive.pose.body.body_calibration.WINDOW_S`, then frozen. Until the first there is
no skeleton pose and no avatar copy, only points. ``on_calibrated`` hears of the frozen one (the
show writes it into its recording).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsTrack, SixPoints
from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.placement import Placement
from fanfive.control.participants.table import ParticipantsSample
from fanfive.pose.body.body_calibration import (
    HELD_POSES,
    WINDOW_S,
    BodyCalibration,
    calibrate_body,
    height_calibration,
)
from fanfive.pose.body.ik import PoseSolver, load_frame_kernel
from fanfive.pose.body.joint_hints import HintsTrack
from fanfive.pose.body.skeleton import Skeleton, SkeletonPose
from fanfive.pose.body.solve import CALIBRATION_SECONDS
from fanfive.pose.filter.hints_filter import HintsFilter

if TYPE_CHECKING:  # importing it compiles the filter kernel: show.build_pipeline does that
    from fanfive.pose.filter.point_filter import PointFilter

log = logging.getLogger(__name__)

DEFAULT_HEIGHT_M = 1.7
"""Performer height used when the calibration pose cannot be measured and none is given."""


@dataclass(frozen=True)
class LiveResult:
    """What one frame produced.

    Attributes:
        t: the frame's time, seconds.
        raw: the six points measured in this frame alone.
        points: the filtered six points (what the rest of the pipeline uses).
        pose: the performer's skeleton pose, None while calibrating.
        copies: every participant's avatar copy, None while calibrating or with nobody there.
        events: high-five contacts in this frame, None when there are no copies.
        participant_hands: (N, 3) the participants' right hands in ``copies.ids`` order.
        stage_seconds: time each stage took (``track``, ``filter``, ``ik``, ``control``).
        frame: the frame it came from (the stage view draws its image and ``raw`` on it),
            None where no frame was processed here (an edge's results).
    """

    t: float
    raw: SixPoints
    points: SixPoints
    pose: SkeletonPose | None = None
    copies: CopyPoses | None = None
    events: ContactEvents | None = None
    participant_hands: np.ndarray | None = None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    frame: Frame | None = None


class LivePipeline:
    """Per-frame pipeline for one performer and any number of participants.

    Args:
        measure: frame to six measured points (a marker or pose-model tracker).
        point_filter: the filter for the measured points.
        placement: where each participant's copy stands.
        height: the performer's height in metres; None measures it from the calibration pose.
        calibration_seconds: length of the calibration pose at the start, seconds.
        reset_measure: forgets the tracker's own state (ambiguity, ROI) on :meth:`reset`.
        calibration: a saved calibration, used from the first frame (no calibration pose).
        head_place: where the head marker is worn (3,), metres (default: the forehead).
        on_calibrated: called once with the calibration when it is frozen.
        joint_hints: the measure's joint hints of the frame it measured last, (8, 4) x, y, z
            and confidence per :data:`~fanfive.pose.body.joint_hints.HINT_BONES` row (the pose
            model's shoulders, elbows, hips and knees), for the IK; None: no hints.
        points: what the measured points are
            (:data:`~fanfive.pose.body.marker_placement.POINT_KINDS`; a pose model's:
            ``"model"``).
    """

    def __init__(
        self,
        measure: Callable[[Frame], SixPoints],
        point_filter: PointFilter,
        placement: Placement,
        height: float | None = None,
        calibration_seconds: float = CALIBRATION_SECONDS,
        reset_measure: Callable[[], None] | None = None,
        calibration: BodyCalibration | None = None,
        head_place: np.ndarray | None = None,
        on_calibrated: Callable[[BodyCalibration], None] | None = None,
        joint_hints: Callable[[], np.ndarray] | None = None,
        points: str = "markers",
    ) -> None:
        self.measure, self.filter, self.placement = measure, point_filter, placement
        self.joint_hints = joint_hints
        self.hints_filter = HintsFilter()
        self.points = points
        self.height, self.calibration_seconds = height, calibration_seconds
        self._reset_measure = reset_measure
        self._given, self.head_place, self.on_calibrated = calibration, head_place, on_calibrated
        load_frame_kernel()  # compiled or loaded now, not on the first solved live frame
        self.reset()

    def reset(self) -> None:
        """Forget every state: the tracker's, the filter's, the calibration and the copies."""
        if self._reset_measure is not None:
            self._reset_measure()
        self.filter.reset()
        self.hints_filter.reset()
        self.placement.reset()
        self._calibration: list[SixPoints] = []
        self._calibration_hints: list[np.ndarray] = []
        self.skeleton: Skeleton | None = None
        self.solver: PoseSolver | None = None
        self.controller: CopiesController | None = None
        self.calibration: BodyCalibration | None = None
        self.frozen = False
        if self._given is not None:
            self._use(self._given, frozen=True)

    def _use(self, calibration: BodyCalibration, frozen: bool) -> None:
        self.calibration, self.skeleton = calibration, calibration.skeleton
        self.solver = calibration.solver()
        self.controller = CopiesController(self.placement, calibration.skeleton)
        self.frozen = frozen
        log.info("%s%s", calibration.line(), "" if frozen else f" (refining until {WINDOW_S:g} s)")
        if frozen and self.on_calibrated is not None:
            self.on_calibrated(calibration)

    def _calibrate(self, points: SixPoints, hints: np.ndarray | None) -> None:
        """Collect the calibration's samples (and the joint hints beside them, (8, 4), if the
        measure gives any); calibrate after :attr:`calibration_seconds`, and again (frozen)
        after :data:`WINDOW_S` when no pose was held."""
        self._calibration.append(points)
        if hints is not None:
            self._calibration_hints.append(hints)
        elapsed = points.t - self._calibration[0].t
        if self.solver is not None and elapsed < WINDOW_S:
            return
        if self.solver is None and elapsed < self.calibration_seconds:
            return
        track = PointsTrack.from_samples(self._calibration)
        if self.height is not None:
            self._use(height_calibration(self.height, self.head_place, self.points), True)
            return
        seen = None
        if self._calibration_hints:
            rows = np.stack(self._calibration_hints)
            seen = HintsTrack(rows[..., :3], rows[..., 3])
        try:
            calibration = calibrate_body(track, self.head_place, seen, self.points)
        except InputError as exc:
            log.warning("calibration not measurable (%s); assuming %.2f m", exc, DEFAULT_HEIGHT_M)
            calibration = height_calibration(DEFAULT_HEIGHT_M, self.head_place, self.points)
        held = calibration.kind in HELD_POSES
        self._use(calibration, frozen=held or elapsed >= WINDOW_S)
        if self.frozen:
            self._calibration, self._calibration_hints = [], []

    def _hints(self, t: float) -> np.ndarray | None:
        """The measure's joint hints of this frame, filtered, as the IK takes them (8, 4)."""
        if self.joint_hints is None:
            return None
        raw = self.joint_hints()
        positions, confidence = self.hints_filter.update(t, raw[:, :3], raw[:, 3])
        return np.column_stack((positions, confidence))

    def process(self, frame: Frame, participants: ParticipantsSample | None) -> LiveResult:
        """Run every stage on ``frame`` with the participants present now."""
        clock = time.perf_counter
        t0 = clock()
        raw = self.measure(frame)
        t1 = clock()
        points = self.filter.update(raw)
        hints = self._hints(frame.t)
        t2 = clock()
        stages = {"track": t1 - t0, "filter": t2 - t1}
        if not self.frozen:
            self._calibrate(points, hints)
        if self.solver is None:
            return LiveResult(frame.t, raw, points, stage_seconds=stages, frame=frame)
        if not np.any(points.confidence > 0):  # nobody in view: no body to send, not a guess
            return LiveResult(frame.t, raw, points, stage_seconds=stages, frame=frame)
        pose = self.solver.solve(points, hints)
        t3 = clock()
        stages["ik"] = t3 - t2
        copies = events = hands = None
        if participants is not None and self.controller is not None:
            try:
                out = self.controller.update(frame.t, points, participants, pose)
                copies, events = out.copies, out.events
                hands = self.controller.table.in_row_order(participants.right_hand)
            except PerformerUnseen:
                pass
            stages["control"] = clock() - t3
        return LiveResult(frame.t, raw, points, pose, copies, events, hands, stages, frame)
