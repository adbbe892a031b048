"""A one-item hand-over between threads that keeps only the newest value.

A slow consumer never works on stale data: a value not taken before the next one arrives is
overwritten and counted as dropped, so latency cannot creep up as a queue would let it.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """Newest-value slot; ``put`` never blocks, ``take`` waits for a value not yet taken."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._fresh = False
        self._closed = False
        self.dropped = 0

    def put(self, value: T) -> None:
        with self._cond:
            if self._fresh:
                self.dropped += 1
            self._value, self._fresh = value, True
            self._cond.notify_all()

    def take(self, timeout: float | None = None) -> T | None:
        """The newest untaken value; None when closed and empty, or on timeout."""
        with self._cond:
            self._cond.wait_for(lambda: self._fresh or self._closed, timeout=timeout)
            if not self._fresh:
                return None
            self._fresh = False
            return self._value

    def close(self) -> None:
        """No more values will come; a waiting ``take`` returns what is left, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
