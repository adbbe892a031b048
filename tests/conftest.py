"""Shared test setup: the helper modules beside this file (``data_cache``, ``osc_loopback``,
``video_files`` ...) are importable from every test folder, since pytest puts this file's folder
on ``sys.path``. Tests marked ``slow`` are left out of the quick loop: ``pytest -m "not slow"``.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest


@pytest.fixture
def figure(record_property: Callable[[str, object], None]) -> Callable[[str], None]:
    """``figure("what: value")`` records one measured figure of the test; every passed test's
    figures are printed at the end of the run under "figures measured" (through pytest-xdist
    too), so the README's figures name the pytest command that measures them."""
    return lambda line: record_property("figure", line)


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    lines = [
        f"{report.nodeid}: {value}"
        for report in terminalreporter.stats.get("passed", [])
        for name, value in report.user_properties
        if name == "figure" and report.when == "call"
    ]
    if lines:
        terminalreporter.section("figures measured")
        for line in sorted(lines):
            terminalreporter.write_line(line)
