"""A nats-py client for synchronous code: its asyncio loop runs in a daemon thread, the caller
runs coroutines on it (:meth:`NatsThread.call`) or hands it messages to publish
(:meth:`NatsThread.publish`, never waits).

The loop's thread asks for a short time slice
(:func:`~fanfive.control.live.thread_priority.shorten_time_slice`): it wakes for each message,
and on a busy machine the message is taken when it comes, not when another thread's slice ends.

The client reconnects by itself for ever (every :data:`RECONNECT_WAIT_S`); ``on_disconnect``
and ``on_reconnect`` hear of it. No broker at the start (or credentials it refuses) is one
:class:`BrokerUnavailable` naming the URL.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

from fanfive.capture.errors import InputError
from fanfive.control.live.thread_priority import shorten_time_slice

from .credentials import Credentials

log = logging.getLogger(__name__)

T = TypeVar("T")
CONNECT_TIMEOUT_S = 2.0
RECONNECT_WAIT_S = 0.5
CALL_TIMEOUT_S = 10.0


class BrokerUnavailable(InputError):
    """No broker answers at the URL, or it refused the credentials."""


class NatsThread:
    """One connection to ``url`` as ``credentials`` (see the module docstring).

    Args:
        url: ``nats://HOST:PORT``.
        credentials: the user (its own inbox prefix is used for replies).
        name: the connection's name, as the server's monitoring shows it.
        on_disconnect, on_reconnect: called on the client's thread.
        on_error: called with each asynchronous error the server reports (a permissions
            violation ...), on the client's thread.
    """

    def __init__(
        self,
        url: str,
        credentials: Credentials,
        name: str,
        on_disconnect: Callable[[], None] | None = None,
        on_reconnect: Callable[[], None] | None = None,
        on_error: Callable[[Exception], None] | None = None,
    ) -> None:
        try:
            import nats
        except ImportError:
            raise InputError("nats-py is not installed (pip install 'fanfive[nats]')") from None
        self.url = url
        self._connected_once = False
        self._closing = False
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run_loop, name=name, daemon=True)
        self._thread.start()

        async def quiet(*_: object) -> None:
            pass

        async def disconnected() -> None:
            if on_disconnect is not None and not self._closing:
                on_disconnect()

        async def reconnected() -> None:
            if on_reconnect is not None:
                on_reconnect()

        async def error(exc: Exception) -> None:
            if not self._connected_once:
                return  # the connect attempt's own failure: raised below
            if on_error is not None:
                on_error(exc)
            elif not isinstance(exc, (ConnectionError, OSError)):
                log.warning("%s: %s", url, exc)

        async def connect() -> Any:
            # The first attempt fails at once (no broker is a user's mistake, said in one
            # line); once connected the client reconnects for ever.
            client = await nats.connect(
                servers=[url],
                user=credentials.user,
                password=credentials.password,
                inbox_prefix=credentials.inbox,
                name=name,
                connect_timeout=CONNECT_TIMEOUT_S,
                allow_reconnect=False,
                max_reconnect_attempts=1,
                reconnect_time_wait=RECONNECT_WAIT_S,
                disconnected_cb=disconnected,
                reconnected_cb=reconnected,
                error_cb=error,
                closed_cb=quiet,
            )
            client.options["allow_reconnect"] = True
            client.options["max_reconnect_attempts"] = -1
            return client

        try:
            self.client = self.call(connect(), timeout=4 * CONNECT_TIMEOUT_S)
            self._connected_once = True
        except Exception as exc:
            self._stop_loop()
            why = "nothing listens there" if isinstance(exc, nats.errors.NoServersError) else exc
            why = str(why) or type(exc).__name__
            raise BrokerUnavailable(
                f"{url}: no broker answers as {credentials.user!r} ({why}); start one with "
                "'fanfive broker'"
            ) from None

    def _run_loop(self) -> None:
        shorten_time_slice()
        self.loop.run_forever()

    def call(self, coro: Coroutine[Any, Any, T], timeout: float = CALL_TIMEOUT_S) -> T:
        """Run ``coro`` on the client's loop and wait for its result (or its exception)."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def submit(self, coro: Coroutine[Any, Any, Any]) -> None:
        """Run ``coro`` on the client's loop without waiting; its failure is logged."""
        future = asyncio.run_coroutine_threadsafe(coro, self.loop)

        def done(f: Any) -> None:
            if not f.cancelled() and f.exception() is not None:
                log.warning("%s: %s", self.url, f.exception())

        future.add_done_callback(done)

    def publish(self, subject: str, data: bytes) -> None:
        """Queue ``data`` for ``subject`` (thread-safe, never waits; while the broker is away
        the client buffers a few MB, then drops)."""
        self.loop.call_soon_threadsafe(self._publish, subject, data)

    def _publish(self, subject: str, data: bytes) -> None:
        self.loop.create_task(self._publish_now(subject, data))

    async def _publish_now(self, subject: str, data: bytes) -> None:
        try:
            await self.client.publish(subject, data)
        except Exception as exc:  # the client's buffer is full while disconnected
            log.debug("publish on %s dropped: %s", subject, exc)

    @property
    def connected(self) -> bool:
        return bool(self.client.is_connected)

    def close(self) -> None:
        """Flush what is queued (up to 2 s), close the connection and stop the thread."""
        if not self.loop.is_running():
            return
        self._closing = True
        try:
            self.call(self._drain(), timeout=5.0)
        except Exception as exc:
            log.debug("closing %s: %s", self.url, exc)
        self._stop_loop()

    async def _drain(self) -> None:
        if self.client.is_connected:
            try:
                await self.client.flush(timeout=2)
            except Exception as exc:
                log.debug("flush %s: %s", self.url, exc)
        await self.client.close()
        others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in others:  # workers waiting for jobs (the booths') end with the connection
            task.cancel()
        await asyncio.gather(*others, return_exceptions=True)

    def _stop_loop(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=5)

    def __enter__(self) -> NatsThread:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
