"""The stage view's live status line: how the show runs now, from the live loop's own measured
times (:meth:`~fanfive.control.live.latency.LatencyStats.recent`, seen here through
:class:`MeasuredRates`, since the live show builds on this package) and the participants the
last processed frame served.

It names capture fps in, output fps out, the capture -> output latency's p50 and p95 over the
last seconds, the participants (OSC, browser, total), the high-fives so far and the browser
participants' ids (for the operator's kick and ban).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

WEB_PREFIX = "web-"
"""Ids the page gives its participants; OSC ids with it are the page's to give (the listener
refuses none today, so the page's numbering starts where no OSC sender would guess it)."""
SHOWN_IDS = 24
"""Browser participants the status line names."""


class Rates(Protocol):
    """The live loop's rates over its last ``seconds``
    (:class:`~fanfive.control.live.latency.RecentRates`): frames a second in and out, and the
    capture -> output latency's percentiles, seconds; NaN where not measured."""

    @property
    def seconds(self) -> float: ...
    @property
    def fps_in(self) -> float: ...
    @property
    def fps_out(self) -> float: ...
    @property
    def latency_p50(self) -> float: ...
    @property
    def latency_p95(self) -> float: ...


class MeasuredRates(Protocol):
    """Where the live loop measures (:class:`~fanfive.control.live.latency.LatencyStats`)."""

    def recent(self, now: float) -> Rates: ...


def _number(value: float, digits: int = 1) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"


def status_line(rates: Rates | None, ids: Sequence[str], high_fives: int, waiting: int = 0) -> str:
    """The status line (markdown) for ``rates`` (None: not measured in this process), the
    participants ``ids`` the show serves now, ``high_fives`` so far and ``waiting``
    participants joined but without a copy yet (the performer not yet calibrated)."""
    web = [pid for pid in ids if pid.startswith(WEB_PREFIX)]
    parts = []
    if rates is not None:
        p50, p95 = 1e3 * rates.latency_p50, 1e3 * rates.latency_p95
        parts.append(
            f"fps in {_number(rates.fps_in)}, out {_number(rates.fps_out)}; latency "
            f"p50 {_number(p50)} ms, p95 {_number(p95)} ms (last {rates.seconds:g} s)"
        )
    who = f"participants {len(ids)} (OSC {len(ids) - len(web)}, browser {len(web)})"
    if waiting:
        who += f", {waiting} waiting for the performer's calibration"
    parts.append(who)
    parts.append(f"high-fives so far {high_fives}")
    shown = ", ".join(web[:SHOWN_IDS]) + (" ..." if len(web) > SHOWN_IDS else "")
    return "; ".join(parts) + f". Browser participants: {shown or 'none'}."
