"""``fanfive highfive``: the plot shows someone who high-fives, events come in time order, and
inputs that cannot meet (a participant nobody is, files on different clocks) are one line."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from fanfive.control.commands.cli import main
from fanfive.control.commands.highfive import run_highfive
from fanfive.control.participants.file import write_participants_csv
from fanfive.control.participants.table import ParticipantsSample
from fanfive.fixtures import DEMO_RECORDING

PERFORMER = DEMO_RECORDING / "truth.csv"


@pytest.mark.slow
def test_default_plot_shows_a_participant_who_high_fives_and_events_are_in_order(tmp_path):
    summary = run_highfive(PERFORMER, tmp_path, crowd=40, progress=False)
    assert len(summary.events) > 0
    assert summary.plot_participant in summary.events.participant
    with summary.events_csv.open() as f:
        times = [float(row["t"]) for row in csv.DictReader(f)]
    assert len(times) == len(summary.events) and times == sorted(times)


def test_a_plot_participant_nobody_is_is_one_line(tmp_path, capsys):
    argv = ["highfive", "--performer", str(PERFORMER), "--crowd", "3", "--out", str(tmp_path)]
    assert main([*argv, "--plot-participant", "nobody"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--plot-participant nobody: no such participant" in err[0]
    assert not (tmp_path / "avatars.csv").exists()


def _participants_at(path, times) -> None:
    samples = [
        ParticipantsSample(t, ("a",), np.array([[0.0, 1.6, 1.5]]), np.array([[0.2, 1.2, 1.2]]))
        for t in times
    ]
    write_participants_csv(path, samples)


def test_participants_on_another_clock_are_one_line(tmp_path, capsys):
    """A participants file on the host clock (t about 967 s) beside points from 0 s."""
    host_clock = tmp_path / "participants.csv"
    _participants_at(host_clock, np.arange(967.0, 977.0, 0.5))
    argv = ["highfive", "--performer", str(PERFORMER), "--participants", str(host_clock)]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "do not overlap" in err[0] and "one time base" in err[0]
    same_clock = tmp_path / "same.csv"
    _participants_at(same_clock, np.arange(0.0, 10.0, 0.5))
    argv = ["highfive", "--performer", str(PERFORMER), "--participants", str(same_clock)]
    assert main([*argv, "--out", str(tmp_path / "ok"), "-q"]) == 0
    assert "1 participants" in capsys.readouterr().out
