"""Loss-free recording of a live session (reading one back: :mod:`.recorded`; its video file:
:mod:`.recording_video`).

A recording directory holds:

* ``video.avi`` — every captured frame, lossless. From an MJPEG webcam (most webcams at 720p and
  above) it holds the camera's own JPEGs unchanged, which replay decodes exactly as the live
  source did (:mod:`fanfive.capture.jpeg`); from any other source FFmpeg's HuffYUV (``ffvhuff``)
  on planar RGB, so replay decodes exactly the pixels the live pipeline saw. PyAV writes it on a
  thread of its own fed by a queue of at most :data:`ENCODER_QUEUE_FRAMES`; the capture thread
  never waits for it, and a frame the queue cannot take is counted and logged (and marked in
  ``processed.csv`` when the pipeline processed it), never silently lost. Each frame goes to the
  file as soon as it is whole, so a crash loses only the frames still queued; a frame cut in
  half is recognised on reading and left out;
* ``video.timestamps.csv`` (``frame,t``) — each frame's own time, its row written once the frame
  is in the file;
* ``camera.yaml``, ``session.toml`` — the camera model and the settings the session ran with;
* ``clock.csv`` (``session_clock,t``) — the session clock when the first frame arrived, and
  that frame's time (see *Time*);
* ``processed.csv`` (``frame,t,taken``) — every frame the live pipeline processed (a slow stage
  skips stale frames): its number in the video (``-1``: not recorded, the encoder had fallen
  behind), its own time, and when the pipeline took it;
* ``messages.csv`` (``t,address,args``) — every participant message as received (args as JSON);
* ``participants.csv`` — the participants each processed frame saw, in the participants-file
  format, stamped with that frame's time: replay and ``fanfive highfive`` give the controller at
  each frame exactly what the live session gave it;
* ``points.csv`` — the six points the live pipeline produced, one row per processed frame;
* ``avatars.csv``, ``events.csv`` — what the avatar copies did, from an output attached with
  :meth:`SessionRecorder.attach`.

Time: every file shares one time base, the frames' own (``Frame.t``: seconds from the media's
timestamps or the source's clock), so ``points.csv`` and ``participants.csv`` go together into
``fanfive highfive``. Instants on the session clock (``time.monotonic``: when a message arrived,
when the pipeline took a frame) are converted with the offset between the two clocks measured at
the first frame, ``t = clock - (session_clock - t0)`` with ``clock.csv``'s row; messages that
arrive before the first frame wait for it.

Nothing recorded is overwritten: a directory holding any of these files is refused, and every
file is created new. CSV rows are written whole, straight to the file. A write error (a full
disk) stops the recording and not the show: one warning, then every file is closed and cut back
to its last whole row, and the video stays readable up to its last whole frame.

Cost at 1280x720 on a 2-core CPU (``fanfive bench record`` measures the show at 720p60 with
tracking and a crowd of 6: unrecorded, storing the camera's JPEGs, and HuffYUV). Storing the
camera's JPEGs costs about 0.2 ms a frame and the JPEGs' own size: 39 kB a frame on rendered
720p frames at quality 85 (0.14 GB a minute at 60 fps), 72 kB with sensor noise; a real
webcam's minute is its mean JPEG size x fps x 60. HuffYUV takes 12-14 ms a frame on the
encoder thread (22 ms of CPU over its two threads) and 0.8-1.4 MB a frame (1.45-2.5 GB a minute
at 30 fps); OpenCV's HuffYUV writer took 18-19 ms on one thread, FFV1 with 4-24 slices 65 ms,
lossless x264 42 ms. At 720p60 two cores hold tracking and HuffYUV together only in part, so
the show keeps priority (:data:`ENCODER_NICE`) and the frames the pipeline takes are recorded
first (:data:`ENCODER_RESERVE_FRAMES`). Killed with SIGKILL, the video ended 0.08-0.12 s before the
kill (8 runs at 720p30).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, Protocol

import av
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import PointsWriter, SixPoints
from fanfive.control.participants.file import (
    INTERACTION_COLUMN,
    PARTICIPANT_COLUMNS,
    participant_rows,
)
from fanfive.control.participants.table import INTERACTION_KINDS, ParticipantsSample

from .recording_video import (
    TIMESTAMPS_NAME,
    VIDEO_NAME,
    VideoWriter,
    reason,
    why,
)
from .thread_priority import lower_thread_priority

log = logging.getLogger(__name__)

ENCODER_QUEUE_FRAMES = 16
"""Frames waiting for the encoder at most: rides out a 0.25 s stall at 60 fps, and bounds what
a crash loses to 0.27 s at 60 fps (0.53 s at 30); 44 MB at 720p."""
ENCODER_RESERVE_FRAMES = 4
"""Places in the queue only the frames the live pipeline takes may fill: when the encoder
cannot keep up with the camera, it records the frames replay needs before the others."""
BYTES_PER_PIXEL = 1.52
"""Recorded bytes per pixel on noisy 720p frames (1.40 MB a frame); less on clean images."""

RECORDING_FILES: tuple[str, ...] = (
    VIDEO_NAME,
    TIMESTAMPS_NAME,
    "camera.yaml",
    "session.toml",
    "clock.csv",
    "processed.csv",
    "messages.csv",
    "participants.csv",
    "points.csv",
    "avatars.csv",
    "events.csv",
)
_EARLIER_VIDEOS = ("video.mkv",)  # the video of recordings made before video.avi

Opener = Callable[[Path], BinaryIO]
"""Creates a file of the recording for writing."""


def create_new(path: Path) -> BinaryIO:
    """A new file, unbuffered; an existing one is never replaced (``FileExistsError``)."""
    return open(path, "xb", buffering=0)


def check_record_dir(path: str | Path) -> Path:
    """``path`` if a recording can go there: nonexistent, empty, or holding none of a
    recording's files; else an :class:`InputError` naming ``--record``."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"--record {d}: is a file; give a directory")
    held = [name for name in (*RECORDING_FILES, *_EARLIER_VIDEOS) if (d / name).exists()]
    if held:
        raise InputError(
            f"--record {d}: already holds a recording ({', '.join(held[:3])}"
            f"{' ...' if len(held) > 3 else ''}); choose a new directory"
        )
    return d


@contextmanager
def _writing(name: str | Path) -> Iterator[None]:
    """Tags an OSError raised inside with the file being written (a failed write does not)."""
    try:
        yield
    except OSError as exc:
        exc.filename = exc.filename or str(name)
        raise


def trim_to_last_row(path: Path) -> None:
    """Cut ``path`` back to its last whole line (a row cut short by a failed write)."""
    with path.open("r+b") as f:
        end = f.seek(0, os.SEEK_END)
        pos = end
        while pos > 0:
            step = min(pos, 1 << 16)
            f.seek(pos - step)
            chunk = f.read(step)
            k = chunk.rfind(b"\n")
            if k >= 0:
                pos = pos - step + k + 1
                break
            pos -= step
        if pos < end:
            f.truncate(pos)


class _CsvFile:
    """A CSV file of the recording: each call writes whole rows at once, straight to the file."""

    def __init__(self, file: BinaryIO, name: str, header: Sequence[str]) -> None:
        self._file, self._name = file, name
        self.rows([header])

    def rows(self, rows: Iterable[Sequence[object]]) -> None:
        text = io.StringIO()
        csv.writer(text).writerows(rows)
        view = memoryview(text.getvalue().encode())
        with _writing(self._name):
            while view:
                n = self._file.write(view)
                view = view[len(view) if n is None else n :]

    def close(self) -> None:
        self._file.close()


ENCODER_NICE = 5
"""How much lower the encoder thread's priority is than the show's (Linux nice levels; its
FFmpeg worker threads inherit it). At 720p60 on two busy cores (12 s, 720 frames): at 0 the
show took 281-309 frames from the camera and processed 123-137; at 5, 424-440 and 202-205, with
all but 5-9 of those recorded; at 10, 463-507 and 231-250, but 139-165 of those not recorded."""


_Message = tuple[float, str, Sequence[object]]
"""A participant message: session clock seconds, address, args."""


class _FileOutput(Protocol):
    def send(self, result: Any) -> None: ...
    def close(self) -> None: ...


class RecordedOutput:
    """A live-loop output whose files belong to the recording (``avatars.csv``,
    ``events.csv``): it stops with the recording, and its write error stops the recording."""

    def __init__(self, recorder: SessionRecorder, output: _FileOutput) -> None:
        self.recorder, self.output = recorder, output
        self.closed = False

    def send(self, result: Any) -> None:
        def send() -> None:
            with _writing(type(self.output).__name__):
                self.output.send(result)

        self.recorder._write(send)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.recorder._write(self.output.close)


class SessionRecorder:
    """Writes a recording directory as the session runs (see the module docstring).

    Thread-safe: the capture thread calls :meth:`frame` (it never waits for the disk), the
    processing thread :meth:`processed`, the participant listener :meth:`message`.

    Args:
        out_dir: the recording directory (see :func:`check_record_dir`).
        camera: the camera model; the video has its image size.
        settings_toml: the session's settings, written as ``session.toml``.
        opener: creates each file (default :func:`create_new`); tests pass one that fails.

    Attributes:
        frames: frames queued for the video so far (numbered from 0); ``written``: of them,
            frames whole in the video and listed in ``video.timestamps.csv``; ``unrecorded``:
            captured frames the encoder could not take in time.
        stopped: why the recording stopped before :meth:`close` (a write error), or None.
    """

    def __init__(
        self,
        out_dir: str | Path,
        camera: CameraModel,
        settings_toml: str,
        opener: Opener = create_new,
    ) -> None:
        self.dir = check_record_dir(out_dir)
        self.frames = self.written = self.unrecorded = 0
        self.stopped: str | None = None
        self._closed = False
        self._state = threading.Lock()  # counters and the clock offset; never held over I/O
        self._io = threading.Lock()  # file writes, and stopping
        self._queue: queue.Queue[tuple[int, Frame] | None] = queue.Queue(ENCODER_QUEUE_FRAMES)
        self._times: dict[int, float] = {}
        self._first: tuple[float, float] | None = None  # (session clock, t) of the first frame
        self._deferred: Frame | None = None  # the newest frame, left for the pipeline to take
        self._clock_written = False
        self._files_open = True
        self._last_written_t: float | None = None
        self._early: list[_Message] = []
        self._attached: list[RecordedOutput] = []
        self._encode_seconds: list[float] = []  # per frame, for the closing summary
        created: list[Path] = []

        def new(name: str) -> BinaryIO:
            f = opener(self.dir / name)
            created.append(self.dir / name)
            return f

        def new_csv(name: str, header: Sequence[str]) -> _CsvFile:
            return _CsvFile(new(name), name, header)

        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            with new("session.toml") as f:
                f.write(settings_toml.encode())
            camera.save(self.dir / "camera.yaml")
            created.append(self.dir / "camera.yaml")
            self._video = VideoWriter(new(VIDEO_NAME), camera.image_size)
            self._stamps = new_csv(TIMESTAMPS_NAME, ("frame", "t"))
            self._clock = new_csv("clock.csv", ("session_clock", "t"))
            self._processed = new_csv("processed.csv", ("frame", "t", "taken"))
            self._messages = new_csv("messages.csv", ("t", "address", "args"))
            self._participants = new_csv(
                "participants.csv", (*PARTICIPANT_COLUMNS, INTERACTION_COLUMN)
            )
            self._points = PointsWriter(self.dir / "points.csv")
            created.append(self.dir / "points.csv")
        except FileExistsError as exc:
            self._remove(created)
            raise InputError(
                f"--record {self.dir}: already holds {Path(exc.filename).name}; "
                "choose a new directory"
            ) from None
        except (OSError, av.error.FFmpegError) as exc:
            self._remove(created)
            raise InputError(f"--record {self.dir}: cannot record there ({reason(exc)})") from None
        self._csvs = (
            self._stamps,
            self._clock,
            self._processed,
            self._messages,
            self._participants,
        )
        self._encoder = threading.Thread(target=self._encode_loop, name="recorder", daemon=True)
        self._encoder.start()

    @staticmethod
    def _remove(paths: list[Path]) -> None:
        for p in paths:
            p.unlink(missing_ok=True)

    @property
    def recording(self) -> bool:
        return self.stopped is None and not self._closed

    # ---- capture thread ---------------------------------------------------------------------
    def frame(self, frame: Frame, clock: float) -> int | None:
        """Queue a frame captured at session ``clock`` seconds; its number in the video, or None
        when it is not queued now: the recording has stopped, or the encoder is behind, when the
        last :data:`ENCODER_RESERVE_FRAMES` places in the queue wait for the frame the pipeline
        takes (see :meth:`taken`)."""
        with self._state:
            if self._first is None:
                self._first = (clock, frame.t)
            if not self.recording:
                return None
            self._not_taken()
            if not self._video.takes(frame):
                self._count_unrecorded(frame, "the frames before it came with the camera's JPEG")
                return None
            if self._queue.qsize() < ENCODER_QUEUE_FRAMES - ENCODER_RESERVE_FRAMES:
                number = self._put(frame)
                if number is not None:
                    return number
            self._deferred = frame
            return None

    def taken(self, frame: Frame) -> int | None:
        """The pipeline takes ``frame``, which :meth:`frame` did not queue: queue it now if it
        is still the newest captured frame and there is room; its number, or None."""
        with self._state:
            if self._deferred is not frame or not self.recording:
                return None
            self._deferred = None
            number = self._put(frame)
            if number is None:
                self._count_unrecorded(frame)
            return number

    def _put(self, frame: Frame) -> int | None:
        number = self.frames
        try:
            self._queue.put_nowait((number, frame))
        except queue.Full:
            return None
        self._times[number] = frame.t
        self.frames += 1
        return number

    def _not_taken(self) -> None:
        """A newer frame came: a frame left for the pipeline and not taken is not recorded."""
        if self._deferred is not None:
            self._count_unrecorded(self._deferred)
            self._deferred = None

    def _count_unrecorded(self, frame: Frame, why: str = "") -> None:
        self.unrecorded += 1
        if self.unrecorded == 1:
            log.warning(
                "recording: the frame at t = %.3f s is not recorded (%s; further ones are counted)",
                frame.t,
                why or "the encoder fell behind; the frames the pipeline takes go first",
            )

    # ---- processing thread and participant listener -----------------------------------------
    def processed(
        self,
        number: int | None,
        t: float,
        clock: float,
        points: SixPoints,
        participants: ParticipantsSample | None,
    ) -> None:
        """The live pipeline took the frame of time ``t`` (recorded as ``number``, None if not
        recorded) at session ``clock`` seconds, saw ``participants`` and produced ``points``."""
        with self._state:
            if self._first is None:
                self._first = (clock, t)
            taken = clock - (self._first[0] - self._first[1])

        def write() -> None:
            self._write_clock()
            if participants is not None and len(participants.ids):
                self._participants.rows(_with_choices(t, participants))
            self._processed.rows([(-1 if number is None else number, repr(t), repr(taken))])
            with _writing(self._points.path):
                self._points.write(points)

        self._write(write)

    def message(self, clock: float, address: str, args: Sequence[object]) -> None:
        """A participant message received at session ``clock`` seconds."""
        self.messages([(clock, address, args)])

    def messages(self, messages: Iterable[_Message]) -> None:
        """Participant messages, each ``(session clock seconds, address, args)`` as
        :meth:`message` takes them, written at once."""
        self._write(lambda: self._message_rows(list(messages)))

    def _message_rows(self, messages: list[_Message]) -> None:
        if self._first is None:
            self._early.extend(messages)
            return
        self._write_clock()
        offset = self._first[0] - self._first[1]
        self._messages.rows(
            (repr(clock - offset), address, json.dumps(list(args), allow_nan=True))
            for clock, address, args in messages
        )

    def _write_clock(self) -> None:
        """``clock.csv``'s row, and the messages that came before the first frame (once)."""
        if self._clock_written or self._first is None:
            return
        self._clock_written = True
        self._clock.rows([(repr(self._first[0]), repr(self._first[1]))])
        early, self._early = self._early, []
        self._message_rows(early)

    def attach(self, output: _FileOutput) -> RecordedOutput:
        """``output`` (writing into :attr:`dir`) as part of the recording."""
        recorded = RecordedOutput(self, output)
        self._attached.append(recorded)
        return recorded

    # ---- writing and stopping ---------------------------------------------------------------
    def _write(self, write: Callable[[], None]) -> None:
        """Run ``write`` while recording; a write error stops the recording."""
        with self._io:
            if self.stopped is not None or not self._files_open:
                return
            try:
                write()
            except OSError as exc:
                self._stop(reason(exc))

    def _stop(self, reason: str) -> None:
        """Stop recording (the caller holds ``_io``): every file closed and cut back to whole
        rows; the encoder thread closes the video."""
        if self.stopped is not None:
            return
        self.stopped = reason
        last = self._last_written_t
        log.warning(
            "recording stopped: %s; the show goes on unrecorded (%s keeps %d frames%s)",
            reason,
            self.dir,
            self.written,
            f", up to t = {last:.2f} s" if last is not None else "",
        )
        self._close_files()
        for name in RECORDING_FILES:
            path = self.dir / name
            if name.endswith(".csv") and path.is_file():
                try:
                    trim_to_last_row(path)
                except OSError as exc:
                    log.warning("recording: cannot cut %s back to whole rows (%s)", path, exc)

    def _close_files(self) -> None:
        self._files_open = False
        closers: list[Callable[[], None]] = [c.close for c in self._csvs]
        closers += [self._points.close, *(a.output.close for a in self._attached if not a.closed)]
        for a in self._attached:
            a.closed = True
        for close in closers:
            try:
                close()
            except OSError:
                pass  # the file is cut back to its whole rows after

    # ---- encoder thread ---------------------------------------------------------------------
    def _encode_loop(self) -> None:
        lower_thread_priority(
            ENCODER_NICE
        )  # the show first: capture and tracking get the CPU before the encoder
        try:
            while (item := self._queue.get()) is not None and self.stopped is None:
                number, frame = item
                start = time.perf_counter()
                done = self._video.write(number, frame)
                self._encode_seconds.append(time.perf_counter() - start)
                self._written(done)
            if self.stopped is None:
                self._written(self._video.finish())
        except Exception as exc:  # any failure of the video stops the recording, not the show
            with self._io:
                self._stop(f"{VIDEO_NAME}: {why(exc)}")
        finally:
            try:
                self._video.close()
            except Exception as exc:
                with self._io:
                    self._stop(f"{VIDEO_NAME}: {why(exc)}")

    def _written(self, numbers: list[int]) -> None:
        if not numbers:
            return
        with self._state:
            times = [self._times.pop(n) for n in numbers]

        def write() -> None:
            self._write_clock()
            self._stamps.rows((n, repr(t)) for n, t in zip(numbers, times, strict=True))
            self.written += len(numbers)
            self._last_written_t = times[-1]

        self._write(write)

    def close(self) -> None:
        """Finish the recording: the queued frames encoded, every file closed."""
        with self._state:
            if self._closed:
                return
            self._closed = True
            self._not_taken()
        while self._encoder.is_alive():
            try:
                self._queue.put(None, timeout=0.1)
                break
            except queue.Full:
                continue
        self._encoder.join()

        def finish() -> None:
            self._write_clock()
            if self._early:
                log.info("recording: no frame recorded; %d messages not written", len(self._early))
            self._close_files()

        self._write(finish)
        video = self.dir / VIDEO_NAME
        size = video.stat().st_size if video.is_file() else 0
        cost = ""
        if self._encode_seconds:
            ms = 1e3 * np.array(self._encode_seconds)
            cost = f", encoding {np.median(ms):.1f} ms a frame (p95 {np.percentile(ms, 95):.1f})"
        behind = ""
        if self.unrecorded:
            behind = f"; {self.unrecorded} captured frames not recorded"
        log.info(
            "recorded %d frames, %.2f GB, into %s%s%s",
            self.written,
            size / 1e9,
            self.dir,
            cost,
            behind,
        )


def _with_choices(t: float, sample: ParticipantsSample) -> Iterator[tuple[object, ...]]:
    """The participants-file rows of ``sample`` stamped ``t`` with each one's chosen
    interaction (empty: none chosen, the controller's default), so a replay or ``fanfive
    highfive --participants`` of the recording does what each participant chose."""
    codes = sample.interaction
    kinds = (
        [INTERACTION_KINDS[c] if c >= 0 else "" for c in codes.tolist()]
        if codes is not None
        else [""] * len(sample.ids)
    )
    return ((*row, kind) for row, kind in zip(participant_rows(t, sample), kinds, strict=True))
