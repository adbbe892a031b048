"""The camera's encoding curve: which one a source gets, that undoing it reads a blurred black
square at its true size, and that a bad value is one line naming the option."""

from __future__ import annotations

import numpy as np
import pytest

from fanfive.control.commands.cli import main
from fanfive.pose.markers.corner_refinement import WEBCAM_GAMMA, encoding_gamma_for, refine_edges


@pytest.mark.parametrize(
    "source, given, expected",
    [
        ("synthetic", None, 1.0),
        ("synthetic:seconds=2,fps=30", None, 1.0),
        ("webcam:0", None, WEBCAM_GAMMA),
        ("clip.mp4", None, WEBCAM_GAMMA),
        ("clip.mp4", 0.0, WEBCAM_GAMMA),
        ("clip.mp4", 1.0, 1.0),
        ("synthetic", 2.4, 2.4),
    ],
)
def test_each_source_gets_its_curve_unless_told(source, given, expected) -> None:
    assert encoding_gamma_for(source, given) == expected


def _blurred_square(gamma: float, side: float, blur_px: int) -> tuple[np.ndarray, np.ndarray]:
    """A black square of ``side`` px on white paper, smeared horizontally over ``blur_px`` px
    in linear light (motion blur), then encoded with a ``gamma`` power; its true corners."""
    n, scale = 160, 8  # drawn at 8x, averaged down: sub-pixel edges
    big = np.full((n * scale, n * scale), 0.85)
    x0 = (n - side) / 2
    lo, hi = round(x0 * scale), round((x0 + side) * scale)
    big[lo:hi, lo:hi] = 0.04
    light = big.reshape(n, scale, n, scale).mean(axis=(1, 3))
    kernel = np.ones(blur_px) / blur_px
    light = np.apply_along_axis(lambda r: np.convolve(r, kernel, mode="same"), 1, light)
    image = np.round(255 * light ** (1 / gamma)).astype(np.uint8)
    # Pixel centres at integers: the square spans x0 - 0.5 .. x0 + side - 0.5.
    a, b = x0 - 0.5, x0 + side - 0.5
    return image, np.array([[[a, a], [b, a], [b, b], [a, b]]])


def test_undoing_the_curve_reads_a_motion_blurred_square_at_its_true_size() -> None:
    image, truth = _blurred_square(2.2, 48.0, 9)
    start = truth + np.array([0.6, -0.4])
    right, _ = refine_edges(image, start, 6, 2.2)
    encoded, _ = refine_edges(image, start, 6, 1.0)

    def width(c: np.ndarray) -> float:  # across the motion: the blurred edges
        return float(np.mean(c[0, [1, 2], 0] - c[0, [0, 3], 0]))

    true_width = width(truth)
    assert abs(width(right) - true_width) < 0.15  # px, of a 9 px smear
    assert width(encoded) < true_width - 0.5  # encoded levels: too small, hence too far


def test_a_bad_encoding_gamma_is_one_line_naming_the_option(tmp_path, capsys) -> None:
    argv = ["track", "synthetic:seconds=0.1", "--out", str(tmp_path / "p.csv")]
    assert main([*argv, "--encoding-gamma", "9"]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line]
    assert len(err) == 1 and "--encoding-gamma" in err[0]
