"""Latency and rate statistics of the live loop, over a sliding window.

The capture thread adds frames in, the processing thread frames out, and the stage view's
sender thread reads :meth:`LatencyStats.recent`; one lock keeps those apart (held for an
append or a copy, never while computing)."""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

LATENCY_STAGE = "capture->send"
"""The stage the live status reports: from the capture thread receiving a frame to every
output having been given its result (session clock)."""
RECENT_S = 5.0
"""The live status's window: rates and latencies over the last this many seconds."""


@dataclass(frozen=True)
class RecentRates:
    """The live loop's rates over its last ``seconds``: frames in and out per second (from the
    measured frame times, NaN with fewer than two) and the :data:`LATENCY_STAGE` latency's
    50th and 95th percentiles, seconds (NaN with none)."""

    seconds: float
    fps_in: float
    fps_out: float
    latency_p50: float
    latency_p95: float


def _array(values: deque[float]) -> np.ndarray:
    return np.fromiter(values, float, len(values))


def _percentiles(values: np.ndarray, qs: tuple[float, ...]) -> np.ndarray:
    """The ``qs``-th percentiles (0-100) of ``values``, interpolated linearly between the
    sorted values as ``np.percentile`` does, which took 8 times as long on 150 values (130
    against 16 us, load 7): the stage's status line makes them for every frame. NaN for none."""
    if not len(values):
        return np.full(len(qs), np.nan)
    ordered = np.sort(values)
    return np.interp(np.asarray(qs) / 100.0 * (len(ordered) - 1), np.arange(len(ordered)), ordered)


class LatencyStats:
    """Per-stage latencies (seconds) and frame times over the last ``window`` frames."""

    def __init__(self, window: int = 600) -> None:
        self.window = window
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        with self._lock:
            self._stages: dict[str, deque[float]] = {}
            self._frame_in: deque[float] = deque(maxlen=self.window)
            self._frame_out: deque[float] = deque(maxlen=self.window)
            self.frames_in = 0
            self.frames_out = 0

    def frame_in(self, now: float) -> None:
        with self._lock:
            self.frames_in += 1
            self._frame_in.append(now)

    def frame_out(self, now: float, stages: dict[str, float]) -> None:
        """A frame fully processed at ``now``; ``stages`` are its latencies in seconds."""
        with self._lock:
            self.frames_out += 1
            self._frame_out.append(now)
            for name, value in stages.items():
                self._stages.setdefault(name, deque(maxlen=self.window)).append(value)

    @staticmethod
    def _rate(times: np.ndarray) -> float:
        if len(times) < 2 or times[-1] <= times[0]:
            return float("nan")
        return float((len(times) - 1) / (times[-1] - times[0]))

    def fps_in(self) -> float:
        with self._lock:
            times = _array(self._frame_in)
        return self._rate(times)

    def fps_out(self) -> float:
        with self._lock:
            times = _array(self._frame_out)
        return self._rate(times)

    def percentile(self, stage: str, q: float) -> float:
        """The ``q``-th percentile (0-100) of ``stage``'s latency in seconds, NaN if none."""
        with self._lock:
            values = _array(self._stages.get(stage, deque()))
        return float(_percentiles(values, (q,))[0])

    def recent(self, now: float, seconds: float = RECENT_S) -> RecentRates:
        """The rates and the :data:`LATENCY_STAGE` latency of the frames in and out in the
        ``seconds`` before ``now`` (session clock). Every frame out has that stage, so its
        last values are those frames'."""
        with self._lock:
            times_in = _array(self._frame_in)
            times_out = _array(self._frame_out)
            latency = _array(self._stages.get(LATENCY_STAGE, deque()))
        times_in = times_in[times_in >= now - seconds]
        times_out = times_out[times_out >= now - seconds]
        latency = latency[len(latency) - min(len(times_out), len(latency)) :]
        p50, p95 = _percentiles(latency, (50.0, 95.0)).tolist()
        return RecentRates(seconds, self._rate(times_in), self._rate(times_out), p50, p95)

    def stages(self) -> list[str]:
        with self._lock:
            return list(self._stages)
