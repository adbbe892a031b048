"""The edge's side of the performer's stream: every frame received, checked and counted, the
newest handed to the frame loop, the calibrated skeleton fetched from the stage bucket.

Runs on the NATS client's loop. Per message: decode (:func:`~.wire.decode_frame`; anything else
is counted in :attr:`FeedStats.malformed` and dropped), the hop time (receipt minus the
publisher's ``sent_ns``, milliseconds), the sequence check within the publisher's stream (a gap
counts frames ``lost``, a number at or below the last ``out_of_order``; a new stream number is
a restarted publisher: its frames are counted afresh in a new :class:`FeedStats`), then into a
:class:`~fanfive.control.live.latest.LatestSlot` (a frame loop that falls behind skips to the
newest: :attr:`FeedStats.received` counts every frame, the loop its own). A frame solved with a
calibration revision the edge has not got starts one fetch of the stage bucket's calibration.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.live.latest import LatestSlot
from fanfive.pose.body.skeleton import BONE_NAMES, Skeleton

from .nats_thread import NatsThread
from .subjects import CALIBRATION_KEY, PERFORMER_FRAMES, STAGE_BUCKET
from .wire import PerformerMessage, WireError, decode_frame

log = logging.getLogger(__name__)


@dataclass
class FeedStats:
    """What the feed received of the current publisher's stream (``restarts``: streams before
    it; ``malformed``: every malformed message). ``hop_ms``: each frame's publisher-to-edge
    time."""

    received: int = 0
    restarts: int = 0
    lost: int = 0
    out_of_order: int = 0
    malformed: int = 0
    first_seq: int = -1
    last_seq: int = -1
    hop_ms: list[float] = field(default_factory=list)

    def hop_percentile(self, q: float) -> float:
        return float(np.percentile(self.hop_ms, q)) if self.hop_ms else float("nan")


def skeleton_from_calibration(data: bytes) -> Skeleton:
    """The skeleton of a calibration file's JSON (the stage bucket's value)."""
    try:
        bones = json.loads(data)["bones"]
        return Skeleton(np.array([bones[name] for name in BONE_NAMES], dtype=float))
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"stage bucket: the calibration is not readable ({exc})") from None


class PerformerFeed:
    """Subscribes to the performer's frames on ``nats`` (see the module docstring)."""

    def __init__(self, nats: NatsThread) -> None:
        self.nats = nats
        self.stats = FeedStats()
        self.slot: LatestSlot[tuple[PerformerMessage, float]] = LatestSlot()
        self.skeleton: Skeleton | None = None
        self.revision = 0
        self.stream: int | None = None
        self._fetching = 0
        self.kv = nats.call(self._bind())
        nats.call(nats.client.subscribe(PERFORMER_FRAMES, cb=self._on_message))
        nats.call(self._fetch(0))  # a late edge has the skeleton before the first frame

    async def _bind(self) -> Any:
        return await self.nats.client.jetstream().key_value(STAGE_BUCKET)

    async def _on_message(self, msg: Any) -> None:
        now_ns = time.time_ns()
        s = self.stats
        try:
            frame = decode_frame(msg.data)
        except WireError as exc:
            s.malformed += 1
            if s.malformed == 1:
                log.warning("performer stream: %s (further ones are counted)", exc)
            return
        if frame.stream != self.stream:
            if self.stream is not None:
                log.info(
                    "performer stream: a new publisher (stream %08x); the last one's frames: "
                    "%d received, %d lost, %d out of order",
                    frame.stream, s.received, s.lost, s.out_of_order,
                )  # fmt: skip
                s = self.stats = FeedStats(restarts=s.restarts + 1, malformed=s.malformed)
            self.stream = frame.stream
        s.received += 1
        s.hop_ms.append((now_ns - frame.sent_ns) / 1e6)
        if s.last_seq < 0:
            s.first_seq = frame.seq
        elif frame.seq <= s.last_seq:
            s.out_of_order += 1
            return
        elif frame.seq > s.last_seq + 1:
            s.lost += frame.seq - s.last_seq - 1
        s.last_seq = frame.seq
        if frame.calibration > self.revision and frame.calibration != self._fetching:
            self._fetching = frame.calibration
            self.nats.loop.create_task(self._fetch(frame.calibration))
        self.slot.put((frame, time.monotonic()))

    async def _fetch(self, revision: int) -> None:
        from nats.js.errors import KeyNotFoundError

        try:
            entry = await self.kv.get(CALIBRATION_KEY)
        except KeyNotFoundError:
            return
        except Exception as exc:
            log.warning("performer stream: cannot fetch the calibration (%s)", exc)
            self._fetching = 0
            return
        try:
            skeleton = skeleton_from_calibration(entry.value)
        except InputError as exc:
            self.stats.malformed += 1
            log.warning("%s", exc)
            return
        if entry.revision > self.revision:
            self.skeleton, self.revision = skeleton, int(entry.revision)
            log.info(
                "performer's calibration: revision %d, %.3f m tall", entry.revision, skeleton.height
            )
