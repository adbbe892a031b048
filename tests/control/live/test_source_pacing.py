"""The live show paces recorded and rendered sources to the wall clock, never live ones."""

from __future__ import annotations

import pytest

from fanfive.control.live.show import _realtime


@pytest.mark.parametrize("spec", ["webcam:0", "oak", "rtsp://127.0.0.1:8554/cam", "udp://@:5000"])
def test_live_sources_are_not_paced(spec: str) -> None:
    assert _realtime(spec) == {}


@pytest.mark.parametrize("spec", ["show.mp4", "synthetic:seconds=3", "rec/video.avi"])
def test_recorded_and_rendered_sources_are_paced(spec: str) -> None:
    assert _realtime(spec) == {"realtime": True}
