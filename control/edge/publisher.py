"""The capture side (``fanfive live … --publish nats://HOST:PORT``): each processed frame's
performer state published once, the calibrated skeleton kept in the stage bucket.

:class:`PerformerPublisher` is an output of the live loop. ``send`` encodes the frame
(:mod:`~.wire`) and queues it on the NATS client's thread (it never waits on the network: a
broker away costs the show nothing; the client buffers, then drops). When the pipeline's
calibration changes (the first, a refined one, the frozen one) it is put into
:data:`~.subjects.STAGE_BUCKET` as the calibration file's JSON; frames carry the revision of the
last one the broker stored, so an edge knows which skeleton a pose was solved on and fetches it
when it changes.
"""

from __future__ import annotations

import logging
import secrets
import time
from collections.abc import Callable
from typing import Any

from fanfive.control.live.pipeline import LivePipeline
from fanfive.control.live.session import SessionSettings
from fanfive.pose.body.body_calibration import BodyCalibration
from fanfive.pose.body.calibration_file import calibration_json

from .broker import DEFAULT_DEPLOYMENT_DIR
from .credentials import Credentials, read_credentials
from .nats_thread import NatsThread
from .subjects import CALIBRATION_KEY, PERFORMER_FRAMES, STAGE_BUCKET
from .wire import encode_frame

log = logging.getLogger(__name__)

RETRY_S = 1.0
"""Wait before storing a calibration again after the broker refused or missed it."""


class PerformerPublisher:
    """Publishes every result it is sent (see the module docstring).

    Args:
        url: the broker, ``nats://HOST:PORT``.
        credentials: the capture user's.
        calibration: the pipeline's current calibration (None while calibrating).
    """

    def __init__(
        self,
        url: str,
        credentials: Credentials,
        calibration: Callable[[], BodyCalibration | None],
    ) -> None:
        self.calibration = calibration
        self.nats = NatsThread(url, credentials, "fanfive-capture", self._lost, self._back)
        self.kv = self.nats.call(self._bucket())
        self.seq = 0
        self.stream = secrets.randbits(32)
        self.revision = 0
        self._putting: BodyCalibration | None = None
        self._stored: BodyCalibration | None = None
        self._retry_at = 0.0

    async def _bucket(self) -> Any:
        return await self.nats.client.jetstream().key_value(STAGE_BUCKET)

    def _lost(self) -> None:
        log.warning("publish: broker %s lost; frames are dropped until it is back", self.nats.url)

    def _back(self) -> None:
        log.info("publish: broker %s back", self.nats.url)

    def send(self, result: Any) -> None:
        """Publish this frame (``result``: a :class:`~fanfive.control.live.pipeline.
        LiveResult`); store a calibration not stored yet."""
        c = self.calibration()
        new = c is not None and c is not self._stored and c is not self._putting
        if new and time.monotonic() >= self._retry_at:
            self._putting = c
            self.nats.submit(self._store(c))
        data = encode_frame(
            self.seq, result.points, result.pose, time.time_ns(), self.revision, self.stream
        )
        self.nats.publish(PERFORMER_FRAMES, data)
        self.seq += 1

    async def _store(self, c: BodyCalibration) -> None:
        try:
            revision = await self.kv.put(CALIBRATION_KEY, calibration_json(c).encode())
        except Exception:
            self._putting, self._retry_at = None, time.monotonic() + RETRY_S
            raise
        self._stored, self._putting, self.revision = c, None, int(revision)
        log.info("publish: calibration stored (revision %d)", revision)

    def close(self) -> None:
        self.nats.close()


def show_publisher(settings: SessionSettings, pipeline: LivePipeline) -> PerformerPublisher:
    """The live show's ``--publish`` output: to ``settings.publish`` as the capture user of
    ``settings.publish_credentials`` (default: ``fanfive broker``'s default deployment), with
    the pipeline's calibration."""
    path = settings.publish_credentials or str(DEFAULT_DEPLOYMENT_DIR / "capture.toml")
    publisher = PerformerPublisher(
        settings.publish, read_credentials(path), lambda: pipeline.calibration
    )
    log.info("performer stream: publishing to %s", settings.publish)
    return publisher
