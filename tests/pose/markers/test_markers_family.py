"""The marker stage on the webcam family, the family harness's statistics, and its CLI."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fanfive.capture.synthetic.family.clip import render_clip
from fanfive.capture.synthetic.family.scene import sample_clip
from fanfive.control.commands.cli import main
from fanfive.pose.evaluation.markers_family import (
    ClipResult,
    apriltag3_missing,
    cell_rows,
    measure_clip,
    measure_family,
    verdict,
)

TEST_SEED = 9
"""Neither a tuning seed (0, 1) nor the reported one (2)."""


def _fake(index: int, errors: dict[str, np.ndarray]) -> ClipResult:
    spec = dataclasses.replace(sample_clip(9, index), distance=1.5, size=0.07)
    n = {m: e.size for m, e in errors.items()}
    return ClipResult(
        spec,
        errors,
        {m: e for m, e in errors.items()},
        {m: np.zeros(k) for m, k in n.items()},
        dict(n),
        max(n.values()),
        {m: np.ones(6) for m in errors},
        {m: np.ones(6) for m in errors},
    )


def test_a_cell_is_lost_only_when_the_interval_of_the_difference_says_so() -> None:
    rng = np.random.default_rng(0)
    results = []
    for i in range(12):
        ref = np.abs(rng.normal(0, 0.01, 24))
        results.append(
            _fake(
                i,
                {
                    "opencv-apriltag": ref,
                    "fanfive": ref * rng.uniform(0.97, 1.03),  # the same, within noise
                    "opencv-subpix": ref * 2.0,  # twice as far off: lost
                    "opencv-none": ref * 0.5,  # half: ahead
                },
            )
        )
    rows = {r.method: r for r in cell_rows(results)}
    assert verdict(rows["fanfive"], "opencv-apriltag") == "median tie, p95 tie"
    assert verdict(rows["opencv-subpix"], "opencv-apriltag") == "median lost, p95 lost"
    assert verdict(rows["opencv-none"], "opencv-apriltag") == "median ahead, p95 ahead"
    lo, hi = rows["opencv-subpix"].median_ci
    assert lo < rows["opencv-subpix"].median_mm < hi
    assert rows["fanfive"].detection_rate == 1.0


@pytest.mark.slow
def test_held_apart_clips_fanfive_beats_subpix_and_its_old_self_without_the_depth_bias() -> None:
    methods = ("fanfive", "fanfive-plain", "opencv-subpix")
    results = measure_family(4, TEST_SEED, methods)
    err = {m: np.concatenate([r.errors[m] for r in results]) * 1e3 for m in methods}
    depth = {m: np.concatenate([r.depth_errors[m] for r in results]) * 1e3 for m in methods}
    found = {m: sum(r.found[m] for r in results) for m in methods}
    assert np.median(err["fanfive"]) < 0.6 * np.median(err["opencv-subpix"])
    assert np.median(err["fanfive"]) < 0.7 * np.median(err["fanfive-plain"])
    # Encoded edges make black squares look small, hence far: the blur-aware stage reads
    # within a third of the old stage's bias.
    assert abs(np.median(depth["fanfive"])) < abs(np.median(depth["fanfive-plain"])) / 3
    assert found["fanfive"] >= found["opencv-subpix"] > 0  # the same detector underneath


@pytest.mark.slow
def test_apriltag3_reference_finds_the_same_tag36h11_ids_with_a_pose() -> None:
    reason = apriltag3_missing()
    if reason:
        pytest.skip(reason)
    index = next(
        i
        for i in range(80)
        if (s := sample_clip(TEST_SEED, i)).dictionary == "DICT_APRILTAG_36h11"
        and s.distance < 2.5
        and s.size > 0.09
        and s.width >= 960
        and s.motion == "rest"
    )
    spec = dataclasses.replace(sample_clip(TEST_SEED, index), frames=2)
    clip = render_clip(spec)
    result = measure_clip(clip, ("apriltag3", "opencv-subpix"))
    assert result.found["apriltag3"] > 0 and result.found["opencv-subpix"] > 0
    assert np.median(result.errors["apriltag3"]) < 0.1  # metres: its own pose, plausible


@pytest.mark.slow
def test_filter_only_family_report_has_raw_and_filtered_rows_and_no_baselines(capsys) -> None:
    assert (
        main(["markers-accuracy", "--family", "1", "--seed", str(TEST_SEED), "--filter-only"]) == 0
    )
    out = capsys.readouterr().out
    assert "fanfive-filtered" in out and "Raw against filtered" in out and "jitter cut" in out
    assert "opencv-subpix" not in out and "opencv-none" not in out and "Fast motion" not in out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--family", "0"], "--family"),
        (["--family", "2", "--jobs", "0"], "--jobs"),
        (["--family", "2", "--fast-clips", "-1"], "--fast-clips"),
    ],
)
def test_bad_family_options_are_one_line_and_exit_2(args, needle, capsys) -> None:
    assert main(["markers-accuracy", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
