"""The demo's summary: a point with no bridged frames reads '-', never 'nan'."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fanfive.capture.points import PointsTrack
from fanfive.control.commands.demo import DemoSummary, point_errors


def test_nothing_to_score_reads_as_a_dash_not_nan() -> None:
    t = np.arange(4.0)
    truth = PointsTrack(t, np.zeros((4, 6, 3)), np.full((4, 6, 4), np.nan), np.ones((4, 6)))
    measured = PointsTrack(t, np.full((4, 6, 3), 0.002), truth.rotations, truth.confidence)
    scored = point_errors(measured, truth, np.ones((4, 6), bool))
    none = point_errors(measured, truth, np.zeros((4, 6), bool))
    summary = DemoSummary(
        4, 1.0, 5.0, scored, scored, none, np.zeros(6, int), "ik", "hf", 0.7, 0.04, Path("out")
    )
    report = summary.report()
    assert "nan" not in report
    assert "bridged   0 frames     - /     -" in report
    assert f"raw {1e3 * np.sqrt(3 * 0.002**2):5.1f}" in report
