"""A live show from its settings (``fanfive live``) and its exact reproduction from a recording
(``fanfive replay``).

:func:`build_pipeline` turns :class:`~.session.SessionSettings` into the per-frame pipeline;
:func:`run_show` opens the source, the participant feed, the outputs and the recorder, says what
it opened and what the performer does first, and runs the :class:`~.live.LiveLoop`;
:func:`replay_recording` runs the same pipeline over a recording's frames — exactly the frames the
live session processed, with exactly the participants each of them saw — and writes the same
files, so a replay reproduces the session's outputs.

A recording that ended early (a crash, a full disk, a file cut short) replays as far as its video
goes: replay says in one warning what the video lacks, and its summary line how many of the
processed frames it replayed; it still exits 0, since the outputs it wrote are right for those
frames.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsWriter, SixPoints
from fanfive.capture.sources.base import FrameSource, is_url, open_source
from fanfive.control.controller.placement import Placement, placement_for, ring_slots
from fanfive.control.crowd.simulated import CROWD_SPACING_M, SimulatedCrowd
from fanfive.control.participants.file import read_participants_csv
from fanfive.control.participants.inputs import InputBatch
from fanfive.control.participants.live_table import LiveParticipants
from fanfive.control.participants.table import ParticipantsSample
from fanfive.control.serving.transport import serve_participants
from fanfive.pose.body.body_calibration import WINDOW_S, BodyCalibration
from fanfive.pose.body.calibration_file import read_calibration
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.solve import CALIBRATION_SECONDS

from .calibration_record import calibration_writer, check_replayed, replay_calibration
from .latency import LatencyStats
from .loop import LiveLoop, LiveSummary, Output
from .outputs import AvatarsCsvOutput, network_outputs
from .pipeline import LivePipeline, LiveResult
from .recorded import RecordedVideo, VideoCheck, read_recording
from .recording import BYTES_PER_PIXEL, SessionRecorder, check_record_dir
from .session import Endpoint, SessionSettings, load_settings

log = logging.getLogger(__name__)

BOOTHS = 64
"""Booth slots on the ring around the stage (the participant listener's default limit)."""


def _measure(
    settings: SessionSettings,
) -> tuple[Callable[[Frame], SixPoints], Callable[[], None], Callable[[], np.ndarray] | None]:
    """The per-frame six-point estimator the settings ask for, its reset, and (for the pose
    model) the joint hints of the frame it measured last as the IK takes them, (8, 4)."""
    if settings.method == "model":
        from fanfive.pose.model.six_points import ModelPointsTracker

        model = ModelPointsTracker()

        def hints() -> np.ndarray:
            return np.column_stack([model.hints.positions, model.hints.confidence])

        return model.measure, model.reset, hints
    from fanfive.pose.markers.corner_refinement import encoding_gamma_for
    from fanfive.pose.markers.detection import MarkerTracker
    from fanfive.pose.markers.marker_set import MarkerSet

    markers = MarkerSet.load(settings.markers) if settings.markers else MarkerSet.default()
    gamma = encoding_gamma_for(settings.source, settings.encoding_gamma)
    tracker = MarkerTracker(markers, encoding_gamma=gamma)
    return tracker, tracker.reset, None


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
    settings: SessionSettings,
    camera: CameraModel,
    crowd: SimulatedCrowd | None = None,
    calibration: BodyCalibration | None = None,
) -> LivePipeline:
    """The per-frame pipeline of a show seen by ``camera`` (with a simulated ``crowd``),
    starting from ``calibration`` if given, else from the settings' calibration file if any.
    Its numba kernels are compiled here on the first run after installing (seconds), else
    loaded from numba's cache."""
    from fanfive.pose.filter.point_filter import PointFilter  # compiles the filter kernel

    measure, reset, hints = _measure(settings)
    preset = settings.filter or settings.method
    model = settings.method == "model"  # its points are landmarks, not markers on the skin
    return LivePipeline(
        measure,
        PointFilter(preset, camera=camera),
        placement_for_show(settings, crowd),
        height=settings.height or None,
        reset_measure=reset,
        calibration=calibration
        if calibration is not None or not settings.calibration
        else read_calibration(settings.calibration),
        head_place=None if model else parse_head_marker(settings.head_marker),
        joint_hints=hints,
        points="model" if model else "markers",
    )


class RecordedTable(LiveParticipants):
    """The listener's participant table, also logging every message into the recording."""

    def __init__(
        self, recorder: SessionRecorder, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.recorder, self.clock = recorder, clock
        super().__init__()

    def apply(self, batch: InputBatch) -> np.ndarray:
        self.recorder.messages(batch.messages())
        return super().apply(batch)

    def leave(self, pid: str) -> bool:
        self.recorder.message(self.clock(), "leave", [pid])
        return super().leave(pid)


def _open(settings: SessionSettings) -> FrameSource:
    if not settings.source:
        raise InputError("live: no source (give SOURCE or 'source' in the session file)")
    camera = CameraModel.load(settings.camera) if settings.camera else None
    return open_source(settings.source, camera=camera, **_realtime(settings.source))


def _realtime(spec: str) -> dict[str, bool]:
    """Recorded and synthetic sources are paced to the wall clock when run live; cameras and
    network streams are live already."""
    kind = spec.partition(":")[0]
    return {} if kind in ("webcam", "oak") or is_url(spec) else {"realtime": True}


OUTPUT_NAMES = {
    "vmc": "VMC",
    "vrchat": "VRChat OSC",
    "vmt": "VMT",
    "avatars": "avatar copies",
}
"""The network outputs of a show, by setting, as the start-up lines name them."""


def _nominal_fps(source: FrameSource) -> float | None:
    """The frame rate a source says it delivers, when it says (a video's, a rendering's)."""
    fps = getattr(source, "fps", None) or getattr(getattr(source, "options", None), "fps", None)
    return float(fps) if fps else None


def startup_lines(
    settings: SessionSettings, source: FrameSource, crowd: SimulatedCrowd | None
) -> list[str]:
    """What a show says when it starts: the source, the outputs, the participants, the
    recording."""
    w, h = source.camera.image_size
    fps = _nominal_fps(source)
    lines = [f"source: {source.name}, {w}x{h}" + (f", {fps:g} fps" if fps else "")]
    outputs = [
        f"{label} to {e.host}:{e.port}"
        for name, label in OUTPUT_NAMES.items()
        if (e := settings.endpoint(name)) is not None
    ]
    lines.append(
        "outputs: " + (", ".join(outputs) or "none (--vmc, --vrchat, --vmt, --avatars send)")
    )
    if crowd is not None:
        lines.append(f"participants: a simulated crowd of {crowd.n}")
    elif settings.endpoint("listen") is None and settings.endpoint("web") is None:
        lines.append("participants: none (--listen, --web or --crowd N)")
    if settings.record:
        size = ""
        if source.sends_jpeg:
            size = ", storing the camera's own JPEGs (a minute is their mean size x fps x 60)"
        elif fps:
            per_minute = BYTES_PER_PIXEL * w * h * fps * 60
            size = f", lossless: up to {per_minute / 1e9:.1f} GB a minute at {w}x{h} {fps:g} fps"
        lines.append(f"recording into {settings.record}{size}")
    return lines


def run_show(
    settings: SessionSettings,
    publish: Callable[[SessionSettings, LivePipeline], Output] | None = None,
) -> LiveSummary:
    """Run a live show until its source ends, its time is up, Ctrl-C or SIGTERM. With
    ``settings.publish``, ``publish`` makes the output that publishes each frame to the edges
    (``fanfive live`` passes :func:`fanfive.control.edge.publisher.show_publisher`: the edges
    build on the show, so the show does not import them)."""
    if settings.record:
        check_record_dir(settings.record)  # before anything slow
    avatar = None
    if settings.avatar:
        from fanfive.control.web.avatar.model import load_avatar

        avatar = load_avatar(settings.avatar)  # a bad file says so before anything slow
    source = _open(settings)
    crowd = SimulatedCrowd(settings.crowd) if settings.crowd else None
    try:
        for line in startup_lines(settings, source, crowd):
            log.info("%s", line)
        log.info("preparing the filter and IK kernels (compiled on the first run, about 10 s)")
        pipeline = build_pipeline(settings, source.camera, crowd)
        recorder = (
            SessionRecorder(settings.record, source.camera, settings.to_toml())
            if settings.record
            else None
        )
        outputs: list[Output] = list(network_outputs(settings))
        if recorder is not None:
            outputs.append(recorder.attach(AvatarsCsvOutput(recorder.dir)))
            pipeline.on_calibrated = calibration_writer(recorder.dir)
            if pipeline.frozen and pipeline.calibration is not None:
                pipeline.on_calibrated(pipeline.calibration)
        stats = LatencyStats()  # the loop measures, the stage view shows
        serving = serve_participants(
            crowd=crowd,
            listen=_address(settings.endpoint("listen")),
            web=_address(settings.endpoint("web")),
            table=RecordedTable(recorder) if recorder is not None else LiveParticipants(),
            max_participants=settings.max_participants,
            join_key=settings.join_key,
            avatar=avatar,
            stats=stats,
        )
        if serving is not None:
            outputs.append(serving)
            if crowd is None:  # the crowd was said with the source
                for line in serving.lines():
                    log.info("%s", line)
        if settings.publish:
            if publish is None:
                raise InputError("publish: this show was started without a publisher")
            outputs.append(publish(settings, pipeline))
        try:
            loop = LiveLoop(
                source,
                pipeline,
                outputs,
                participants=serving,
                recorder=recorder,
                seconds=settings.seconds or None,
                stats=stats,
            )
            if not pipeline.frozen:
                log.info(
                    "hold a T-pose, an A-pose or arms down for %g s to calibrate (or move: "
                    "calibrated from the motion in %g s)",
                    CALIBRATION_SECONDS,
                    WINDOW_S,
                )
            log.info(
                "Ctrl-C to stop"
                + (
                    f" (it stops by itself after {settings.seconds:g} s)"
                    if settings.seconds
                    else ""
                )
            )
            return loop.run()
        finally:
            if serving is not None:
                serving.close()
    finally:
        source.close()


def _address(endpoint: Endpoint | None) -> tuple[str, int] | None:
    return None if endpoint is None else (endpoint.host, endpoint.port)


@dataclass(frozen=True)
class ReplaySummary:
    """What a replay did: ``frames`` replayed of the ``processed`` frames the live session
    processed; ``video``: how the recording's video compared with its timestamps file;
    ``unrecorded``: processed frames the live session did not record."""

    frames: int
    processed: int
    out_dir: Path
    video: VideoCheck
    unrecorded: int = 0

    def line(self) -> str:
        if self.frames == self.processed:
            return f"replayed {self.frames} frames into {self.out_dir}"
        why = []
        if self.unrecorded:
            why.append(f"{self.unrecorded} were not recorded (the encoder fell behind)")
        missing = self.processed - self.unrecorded - self.frames
        if missing:
            why.append(f"{missing} are not in the video")
        return (
            f"replayed {self.frames} of {self.processed} processed frames into {self.out_dir} "
            f"({'; '.join(why)})"
        )


def replay_recording(recording_dir: str | Path, out_dir: str | Path) -> ReplaySummary:
    """Reproduce a recorded show: ``points.csv``, ``avatars.csv`` and ``events.csv`` in
    ``out_dir``, for exactly the frames the live session processed and its video holds (a
    warning says what it lacks)."""
    rec = read_recording(recording_dir)
    settings = load_settings(rec.settings_toml)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seen: dict[float, ParticipantsSample] = {}
    if (rec.dir / "participants.csv").is_file():
        seen = {s.t: s for s in read_participants_csv(rec.dir / "participants.csv").samples}
    participants_on = bool(settings.crowd or settings.listen or settings.web)
    crowd = SimulatedCrowd(settings.crowd) if settings.crowd else None
    camera = CameraModel.load(rec.dir / "camera.yaml")
    video = RecordedVideo(rec, camera)
    pipeline = build_pipeline(settings, camera, crowd, replay_calibration(rec.dir, settings))
    files = AvatarsCsvOutput(out)
    wanted = rec.processed_frames[rec.processed_frames >= 0]
    done = 0
    with PointsWriter(out / "points.csv") as points:
        for frame in video.frames(wanted.tolist()):
            sample = seen.get(frame.t, ParticipantsSample.empty(frame.t))
            result = _replay_one(pipeline, frame, sample if participants_on else None)
            points.write(result.points)
            files.send(result)
            done += 1
    files.close()
    check_replayed(rec.dir, pipeline.calibration)
    summary = ReplaySummary(
        done, len(rec.processed_frames), out, video.check, len(rec.processed_frames) - len(wanted)
    )
    if not video.check.complete:
        log.warning("replay: %s", video.check.line())
    if summary.unrecorded:
        log.warning(
            "replay: %d processed frames were not recorded (the encoder fell behind); the "
            "outputs after the first of them may differ from the live session's",
            summary.unrecorded,
        )
    return summary


def _replay_one(
    pipeline: LivePipeline, frame: Frame, participants: ParticipantsSample | None
) -> LiveResult:
    try:
        return pipeline.process(frame, participants)
    except Exception as exc:  # as the live loop: a failed frame is skipped, not fatal
        log.warning("frame %d failed in replay (%s)", frame.index, exc)
        return LiveResult(frame.t, SixPoints.unseen(frame.t), SixPoints.unseen(frame.t))
