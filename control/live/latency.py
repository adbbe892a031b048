"""Latency and rate statistics of the live loop, over a sliding window."""

from __future__ import annotations

from collections import deque

import numpy as np


class LatencyStats:
    """Per-stage latencies (seconds) and frame times over the last ``window`` frames."""

    def __init__(self, window: int = 600) -> None:
        self.window = window
        self.reset()

    def reset(self) -> None:
        self._stages: dict[str, deque[float]] = {}
        self._frame_in: deque[float] = deque(maxlen=self.window)
        self._frame_out: deque[float] = deque(maxlen=self.window)
        self.frames_in = 0
        self.frames_out = 0

    def frame_in(self, now: float) -> None:
        self.frames_in += 1
        self._frame_in.append(now)

    def frame_out(self, now: float, stages: dict[str, float]) -> None:
        """A frame fully processed at ``now``; ``stages`` are its latencies in seconds."""
        self.frames_out += 1
        self._frame_out.append(now)
        for name, value in stages.items():
            self._stages.setdefault(name, deque(maxlen=self.window)).append(value)

    @staticmethod
    def _rate(times: deque[float]) -> float:
        if len(times) < 2 or times[-1] <= times[0]:
            return float("nan")
        return (len(times) - 1) / (times[-1] - times[0])

    def fps_in(self) -> float:
        return self._rate(self._frame_in)

    def fps_out(self) -> float:
        return self._rate(self._frame_out)

    def percentile(self, stage: str, q: float) -> float:
        """The ``q``-th percentile (0-100) of ``stage``'s latency in seconds, NaN if none."""
        values = self._stages.get(stage)
        return float(np.percentile(np.asarray(values), q)) if values else float("nan")

    def stages(self) -> list[str]:
        return list(self._stages)
