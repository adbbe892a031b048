"""The stage's status line names the measured rates and latency, and counts OSC and browser
participants apart."""

from __future__ import annotations

from fanfive.control.live.latency import RecentRates
from fanfive.control.web.live_status import status_line


def test_the_status_line_names_the_rates_latency_and_participants():
    rates = RecentRates(5.0, 29.94, 29.5, 0.01234, 0.0456)
    line = status_line(rates, ("web-0", "vr-7", "web-3"), 12)
    assert line.startswith(
        "fps in 29.9, out 29.5; latency p50 12.3 ms, p95 45.6 ms (last 5 s); "
        "participants 3 (OSC 1, browser 2); high-fives so far 12."
    )
    assert line.endswith("Browser participants: web-0, web-3.")


def test_unmeasured_figures_show_as_a_dash_and_joined_participants_wait():
    nan = float("nan")
    line = status_line(RecentRates(5.0, nan, nan, nan, nan), (), 0, waiting=2)
    assert "fps in -, out -; latency p50 - ms, p95 - ms" in line
    assert "participants 0 (OSC 0, browser 0), 2 waiting" in line
    assert status_line(None, (), 0).startswith("participants 0")
