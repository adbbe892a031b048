"""The synthetic source's defaults frame the whole performer: every true point of every script,
for the whole script, projects inside the image with a margin."""

from __future__ import annotations

import numpy as np
import pytest

from fanfive.capture.synthetic.performer import SCRIPTS
from fanfive.capture.synthetic.source import SyntheticSource, SynthOptions
from fanfive.control.commands.cli import build_parser

MARGIN_PX = 20
"""A marker's centre this far inside the edge leaves most of a 0.10 m marker in view at 2.5 m."""


@pytest.mark.parametrize("script", sorted(SCRIPTS))
@pytest.mark.parametrize("size", ["1280x720", "640x480"])
def test_default_camera_sees_every_point_of_every_script(script: str, size: str) -> None:
    source = SyntheticSource(SynthOptions(script=script, size=size, seconds=10))
    w, h = source.camera.image_size
    truth = source.renderer.performer.truth(np.arange(0.0, 10.0, 0.05))
    px = source.camera.project(truth.positions.reshape(-1, 3))
    assert np.all(px[:, 0] > MARGIN_PX) and np.all(px[:, 0] < w - MARGIN_PX)
    assert np.all(px[:, 1] > MARGIN_PX) and np.all(px[:, 1] < h - MARGIN_PX)


def test_a_level_camera_would_lose_the_feet_so_the_default_is_tilted() -> None:
    """The check above can fail: with the old level default the feet leave the image."""
    level = SyntheticSource(SynthOptions(pitch=0.0))
    feet = level.camera.project(level.truth_at(0.0).positions[4:])
    assert np.all(feet[:, 1] > level.camera.image_size[1])
    assert SynthOptions().pitch == pytest.approx(np.degrees(np.arctan2(1.2 - 1.65 / 2, 2.5)))
    assert SynthOptions(pitch=6.0).pitch == 6.0


def test_synth_help_lists_every_script() -> None:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    synth = sub.choices["synth"]  # type: ignore[union-attr]
    text = synth.format_help()
    assert all(name in text for name in SCRIPTS)
