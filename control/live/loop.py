"""The real-time loop: capture -> track -> filter -> IK -> controller -> outputs.

Two threads: the capture thread reads the source as fast as it delivers, queues every frame for
the recorder's encoder thread (when recording; it never waits for it) and hands the newest to the
processing thread through a :class:`~fanfive.control.live.latest.LatestSlot`, so a slow stage
skips stale frames instead of queueing them and latency never creeps. The processing thread
runs the pipeline on the newest frame and sends the results. Latency is measured on the session
clock (``time.monotonic``) from the moment the capture thread received a frame to the moment its
messages were sent.

The loop survives a frame that fails in any stage (counted, logged once per kind of error),
a source that stops (it ends the session cleanly) and a malformed network message (the
participant listener ignores it), and a recording that fails (a full disk stops the recording,
not the show). Ctrl-C and SIGTERM stop it cleanly: the recording is closed with every frame it
queued in it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from fanfive.capture.errors import InputError, StreamError
from fanfive.capture.frame import Frame
from fanfive.capture.points import SixPoints
from fanfive.capture.sources.base import FrameSource

from .latency import LATENCY_STAGE, LatencyStats
from .latest import LatestSlot
from .outputs import send_each
from .recording import SessionRecorder
from .stop_signals import restore_signals, stop_on_signals

log = logging.getLogger(__name__)

STOP_WAIT_S = 3.0
"""How long a stopping loop waits for the capture thread to see the stop by itself before it
closes the source under it (to wake a device that stopped delivering). A source delivering
frames is seen to stop within a frame; a decoder must not be released mid-read: OpenCV's
FFmpeg capture released while another thread reads aborted or crashed the process in 3 of 3
runs of 20 tries (H.264 1080p), and one 1080p read of a starved machine took over the 0.5 s
waited before."""


class FrameResult(Protocol):
    """What the pipeline produced for one frame."""

    @property
    def points(self) -> SixPoints: ...
    @property
    def stage_seconds(self) -> dict[str, float]: ...


class Pipeline(Protocol):
    def process(self, frame: Frame, participants: Any) -> FrameResult: ...
    def reset(self) -> None: ...


class Output(Protocol):
    def send(self, result: Any) -> None: ...
    def close(self) -> None: ...


class ParticipantFeed(Protocol):
    """Where the participants come from (e.g. the OSC listener); ``snapshot`` is thread-safe."""

    def snapshot(self, clock: float) -> Any: ...


@dataclass
class LiveSummary:
    frames_in: int = 0
    frames_out: int = 0
    dropped: int = 0
    failed: int = 0
    latency_p50_ms: float = float("nan")
    latency_p95_ms: float = float("nan")
    stage_p50_ms: dict[str, float] = field(default_factory=dict)

    def line(self) -> str:
        return (
            f"{self.frames_in} frames in, {self.frames_out} processed, {self.dropped} skipped "
            f"as stale, {self.failed} failed; capture->send p50 {self.latency_p50_ms:.1f} ms, "
            f"p95 {self.latency_p95_ms:.1f} ms"
        )


class LiveLoop:
    """Runs a pipeline on a live source until the source ends, ``stop()`` or a signal.

    Args:
        source: the frame source (already open).
        pipeline: turns a frame and the participants into a :class:`FrameResult`.
        outputs: each gets every result (VMC, VRChat OSC, VMT, files ...).
        participants: the participant feed, or None.
        recorder: records every captured frame and every processed result, or None.
        seconds: stop after this much session time, or None.
        status_interval: seconds between status lines in the log.
        stats: where the loop measures its rates and latencies (default a new one); a stage
            view reads the same one.
    """

    def __init__(
        self,
        source: FrameSource,
        pipeline: Pipeline,
        outputs: Sequence[Output] = (),
        participants: ParticipantFeed | None = None,
        recorder: SessionRecorder | None = None,
        seconds: float | None = None,
        status_interval: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        stats: LatencyStats | None = None,
    ) -> None:
        self.source, self.pipeline, self.outputs = source, pipeline, list(outputs)
        self.participants, self.recorder = participants, recorder
        self.seconds, self.status_interval, self.clock = seconds, status_interval, clock
        self.stats = stats if stats is not None else LatencyStats()
        self.failed = 0
        self._slot: LatestSlot[tuple[int | None, float, Frame]] = LatestSlot()
        self._stop = threading.Event()
        self._errors_seen: set[str] = set()
        self._points_seen = 0
        self._participants_seen = 0

    def stop(self) -> None:
        self._stop.set()

    # ---- capture thread -----------------------------------------------------------------
    def _capture(self) -> None:
        try:
            for count, frame in enumerate(self.source):
                if self._stop.is_set():
                    break
                now = self.clock()
                self.stats.frame_in(now)
                # Recording only queues the frame for the encoder thread: no latency added.
                number = count if self.recorder is None else self.recorder.frame(frame, now)
                self._slot.put((number, now, frame))
        except (StreamError, InputError) as exc:  # the source failed or a file is damaged
            log.error("%s", exc)
        except Exception as exc:
            log.exception("capture stopped: %s", exc)
        finally:
            self._slot.close()

    # ---- processing -------------------------------------------------------------------------
    def _process_one(self, number: int | None, captured: float, frame: Frame) -> None:
        """Run the pipeline on ``frame`` (recorded as ``number``; None: not queued for the
        recorder, which then takes it first if it can)."""
        if number is None and self.recorder is not None:
            number = self.recorder.taken(frame)
        took = self.clock()
        snapshot = self.participants.snapshot(took) if self.participants is not None else None
        try:
            result = self.pipeline.process(frame, snapshot)
        except Exception as exc:  # a bad frame must not end a live show
            self.failed += 1
            kind = type(exc).__name__
            if kind not in self._errors_seen:
                self._errors_seen.add(kind)
                log.warning(
                    "frame %d failed (%s: %s); further %s are counted", frame.index, kind, exc, kind
                )
            return
        send_each(self.outputs, result, self._errors_seen)
        sent = self.clock()
        if self.recorder is not None:
            self.recorder.processed(number, frame.t, took, result.points, snapshot)
        stages = dict(result.stage_seconds)
        stages[LATENCY_STAGE] = sent - captured
        stages["wait"] = took - captured
        self.stats.frame_out(sent, stages)
        self._points_seen = int((result.points.confidence > 0).sum())
        self._participants_seen = len(getattr(snapshot, "ids", ()) or ())

    def _status(self, now: float) -> str:
        s = self.stats.recent(now)
        rec = self.recorder
        recording = ""
        if rec is not None and rec.stopped is not None:
            recording = " | recording stopped"
        elif rec is not None and rec.unrecorded:
            recording = f" | unrecorded {rec.unrecorded}"
        return (
            f"fps in {s.fps_in:5.1f} out {s.fps_out:5.1f} | {LATENCY_STAGE} p50 "
            f"{1e3 * s.latency_p50:5.1f} ms p95 {1e3 * s.latency_p95:5.1f} ms (last "
            f"{s.seconds:g} s) | skipped {self._slot.dropped} "
            f"| failed {self.failed} | points {self._points_seen}/6 "
            f"| participants {self._participants_seen}{recording}"
        )

    def run(self) -> LiveSummary:
        """Run until the source ends, the time is up, ``stop()``, Ctrl-C or SIGTERM."""
        previous = stop_on_signals(self._stop)
        capture = threading.Thread(target=self._capture, name="capture", daemon=True)
        start = self.clock()
        next_status = start + self.status_interval
        capture.start()
        try:
            while not self._stop.is_set():
                item = self._slot.take(timeout=0.2)
                now = self.clock()
                if item is None:
                    if not capture.is_alive():
                        break
                else:
                    self._process_one(*item)
                if self.seconds is not None and now - start >= self.seconds:
                    break
                if now >= next_status:
                    log.info("%s", self._status(now))
                    next_status = now + self.status_interval
        except KeyboardInterrupt:
            log.info("interrupted")
        finally:
            self._stop.set()
            # A source between frames sees the stop at its next frame; one waiting on a device
            # is closed to wake it (not at once: a decoder released mid-read may crash).
            capture.join(timeout=STOP_WAIT_S)
            self.source.close()
            capture.join(timeout=5.0)
            if self.recorder is not None:
                self.recorder.close()
            for out in self.outputs:
                out.close()
            restore_signals(previous)
        return self.summary()

    def summary(self) -> LiveSummary:
        s = self.stats
        return LiveSummary(
            frames_in=s.frames_in,
            frames_out=s.frames_out,
            dropped=self._slot.dropped,
            failed=self.failed,
            latency_p50_ms=1e3 * s.percentile(LATENCY_STAGE, 50),
            latency_p95_ms=1e3 * s.percentile(LATENCY_STAGE, 95),
            stage_p50_ms={k: 1e3 * s.percentile(k, 50) for k in s.stages()},
        )
