"""A live show from its settings (``fanfive live``) and its exact reproduction from a recording
(``fanfive replay``).

:func:`build_pipeline` turns :class:`~.session.SessionSettings` into the per-frame pipeline;
:func:`run_show` opens the source, the participant feed, the outputs and the recorder and runs
the :class:`~.live.LiveLoop`; :func:`replay_recording` runs the same pipeline over a recording's
frames — exactly the frames the live session processed, with exactly the participants each of
them saw — and writes the same files, so a replay reproduces the session's outputs.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsWriter, SixPoints
from fanfive.capture.sources.base import FrameSource, open_source
from fanfive.capture.sources.video import VideoFileSource
from fanfive.control.controller.placement import Placement, placement_for, ring_slots
from fanfive.control.crowd.simulated import CROWD_SPACING_M, SimulatedCrowd
from fanfive.control.participants.file import read_participants_csv
from fanfive.control.participants.osc import HEAD, LiveParticipants, ParticipantsListener
from fanfive.control.participants.table import ParticipantsSample
from fanfive.pose.filter.point_filter import PointFilter

from .loop import LiveLoop, LiveSummary, Output
from .outputs import AvatarsCsvOutput, network_outputs
from .pipeline import LivePipeline, LiveResult
from .recording import SessionRecorder, read_recording
from .session import SessionSettings, load_settings

log = logging.getLogger(__name__)

BOOTHS = 64
"""Booth slots on the ring around the stage (the participant listener's default limit)."""


def _measure(
    settings: SessionSettings,
) -> tuple[Callable[[Frame], SixPoints], Callable[[], None]]:
    """The per-frame six-point estimator the settings ask for, and its reset."""
    if settings.method == "model":
        from fanfive.pose.model.six_points import ModelPointsTracker

        model = ModelPointsTracker()
        return model.measure, model.reset
    from fanfive.pose.markers.detection import MarkerTracker
    from fanfive.pose.markers.marker_set import MarkerSet

    markers = MarkerSet.load(settings.markers) if settings.markers else MarkerSet.default()
    tracker = MarkerTracker(markers)
    return tracker, tracker.reset


def placement_for_show(settings: SessionSettings, crowd: SimulatedCrowd | None) -> Placement:
    """Where the copies stand: a simulated crowd's booths stand in front of its members,
    listened-to participants' on a ring of :data:`BOOTHS` (``fanfive highfive`` does the
    same)."""
    if crowd is not None:
        booths = crowd.booth_slots(CROWD_SPACING_M, settings.distance)
    else:
        booths = ring_slots(BOOTHS, settings.spacing)
    return placement_for(settings.placement, settings.distance, booths)


def build_pipeline(
    settings: SessionSettings, camera: CameraModel, crowd: SimulatedCrowd | None = None
) -> LivePipeline:
    """The per-frame pipeline of a show seen by ``camera`` (with a simulated ``crowd``)."""
    measure, reset = _measure(settings)
    preset = settings.filter or settings.method
    return LivePipeline(
        measure,
        PointFilter(preset, camera=camera),
        placement_for_show(settings, crowd),
        height=settings.height or None,
        reset_measure=reset,
    )


class CrowdFeed:
    """A simulated crowd as the live loop's participant feed (session seconds from its start)."""

    def __init__(self, crowd: SimulatedCrowd) -> None:
        self.crowd = crowd
        self._start: float | None = None

    def snapshot(self, clock: float) -> ParticipantsSample:
        if self._start is None:
            self._start = clock
        return self.crowd.sample(clock - self._start)


class RecordedTable(LiveParticipants):
    """The listener's participant table, also logging every message into the recording."""

    def __init__(
        self, recorder: SessionRecorder, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.recorder, self.clock = recorder, clock
        super().__init__()

    def update(self, kind: int, pid: str, xyz: Sequence[float], now: float) -> str:
        name = "head" if kind == HEAD else "right_hand"
        self.recorder.message(now, name, [pid, *map(float, xyz)])
        return super().update(kind, pid, xyz, now)

    def leave(self, pid: str) -> bool:
        self.recorder.message(self.clock(), "leave", [pid])
        return super().leave(pid)


def _open(settings: SessionSettings) -> FrameSource:
    if not settings.source:
        raise InputError("live: no source (give SOURCE or 'source' in the session file)")
    camera = CameraModel.load(settings.camera) if settings.camera else None
    return open_source(settings.source, camera=camera, **_realtime(settings.source))


def _realtime(spec: str) -> dict[str, bool]:
    """Recorded and synthetic sources are paced to the wall clock when run live."""
    kind = spec.partition(":")[0]
    return {} if kind in ("webcam", "oak") else {"realtime": True}


def run_show(settings: SessionSettings) -> LiveSummary:
    """Run a live show until its source ends, its time is up, Ctrl-C or SIGTERM."""
    source = _open(settings)
    crowd = SimulatedCrowd(settings.crowd) if settings.crowd else None
    try:
        pipeline = build_pipeline(settings, source.camera, crowd)
        recorder = (
            SessionRecorder(settings.record, source.camera, settings.to_toml())
            if settings.record
            else None
        )
        outputs: list[Output] = list(network_outputs(settings))
        if recorder is not None:
            outputs.append(AvatarsCsvOutput(recorder.dir))
        feed: CrowdFeed | ParticipantsListener | None = None
        if crowd is not None:
            feed = CrowdFeed(crowd)
        elif (e := settings.endpoint("listen")) is not None:
            table = RecordedTable(recorder) if recorder is not None else None
            listener = ParticipantsListener(e.host, e.port, table=table).start()
            log.info("participants in: listening on %s:%d", *listener.address)
            feed = listener
        try:
            loop = LiveLoop(
                source,
                pipeline,
                outputs,
                participants=feed,
                recorder=recorder,
                seconds=settings.seconds or None,
            )
            return loop.run()
        finally:
            if isinstance(feed, ParticipantsListener):
                feed.close()
    finally:
        source.close()


@dataclass(frozen=True)
class ReplaySummary:
    frames: int
    out_dir: Path

    def line(self) -> str:
        return f"replayed {self.frames} frames into {self.out_dir}"


def replay_recording(recording_dir: str | Path, out_dir: str | Path) -> ReplaySummary:
    """Reproduce a recorded show: ``points.csv``, ``avatars.csv`` and ``events.csv`` in
    ``out_dir``, for exactly the frames the live session processed."""
    rec = read_recording(recording_dir)
    settings = load_settings(rec.settings_toml)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seen: dict[float, ParticipantsSample] = {}
    if (rec.dir / "participants.csv").is_file():
        seen = {s.t: s for s in read_participants_csv(rec.dir / "participants.csv").samples}
    participants_on = bool(settings.crowd or settings.listen)
    crowd = SimulatedCrowd(settings.crowd) if settings.crowd else None
    with VideoFileSource(rec.video) as video:
        pipeline = build_pipeline(settings, video.camera, crowd)
        files = AvatarsCsvOutput(out)
        wanted = dict(zip(rec.processed_frames.tolist(), rec.processed_clock.tolist(), strict=True))
        done = 0
        with PointsWriter(out / "points.csv") as points:
            for frame in video:
                clock = wanted.get(frame.index)
                if clock is None:
                    continue
                sample = seen.get(clock, ParticipantsSample.empty(clock))
                result = _replay_one(pipeline, frame, sample if participants_on else None)
                points.write(result.points)
                files.send(result)
                done += 1
        files.close()
    return ReplaySummary(done, out)


def _replay_one(
    pipeline: LivePipeline, frame: Frame, participants: ParticipantsSample | None
) -> LiveResult:
    try:
        return pipeline.process(frame, participants)
    except Exception as exc:  # as the live loop: a failed frame is skipped, not fatal
        log.warning("frame %d failed in replay (%s)", frame.index, exc)
        return LiveResult(frame.t, SixPoints.unseen(frame.t), SixPoints.unseen(frame.t))
