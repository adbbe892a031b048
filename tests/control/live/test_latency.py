"""The live loop's recent rates: frames in and out a second and the capture -> send latency's
percentiles over the last seconds only, against numpy's own percentile."""

from __future__ import annotations

import math

import numpy as np

from fanfive.control.live.latency import LATENCY_STAGE, LatencyStats


def test_recent_rates_and_latency_count_only_the_last_seconds():
    stats = LatencyStats()
    latencies = []
    t = 0.0
    for k in range(300):  # 10 s at 30 fps, 50 ms each ...
        t = k / 30
        stats.frame_in(t)
        stats.frame_out(t + 0.05, {LATENCY_STAGE: 0.05, "track": 0.01})
    for k in range(1, 51):  # ... then 5 s at 10 fps, 10 to 20 ms
        t = 10.0 + k / 10
        latency = 0.01 + 0.01 * (k % 5) / 4
        latencies.append(latency)
        stats.frame_in(t)
        stats.frame_out(t + latency, {LATENCY_STAGE: latency})
    now = t + 0.02
    recent = stats.recent(now, seconds=4.95)  # the 10 fps part only
    assert recent.seconds == 4.95
    assert math.isclose(recent.fps_in, 10.0)
    out = np.array([10.0 + k / 10 + lat for k, lat in zip(range(1, 51), latencies, strict=True)])
    out = out[out >= now - 4.95]
    assert math.isclose(recent.fps_out, (len(out) - 1) / (out[-1] - out[0]))
    mine = latencies[-len(out) :]
    assert math.isclose(recent.latency_p50, np.percentile(mine, 50))
    assert math.isclose(recent.latency_p95, np.percentile(mine, 95))
    everything = [0.05] * 300 + latencies
    assert math.isclose(stats.percentile(LATENCY_STAGE, 95), np.percentile(everything, 95))


def test_recent_rates_are_nan_without_frames():
    recent = LatencyStats().recent(100.0)
    values = (recent.fps_in, recent.fps_out, recent.latency_p50, recent.latency_p95)
    assert all(math.isnan(v) for v in values)
