"""A URL source goes to OpenCV's FFmpeg capture unchanged: a stream on loopback delivers frames
named by the URL, and nothing answering is one line naming the URL, quickly (never a path
message). Only 127.0.0.1 is used."""

from __future__ import annotations

import functools
import http.server
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from fanfive.capture.errors import SourceUnavailable
from fanfive.capture.sources.base import is_url, open_source
from fanfive.capture.sources.webcam import NetworkStreamSource
from fanfive.control.commands.cli import main

from video_files import write_video


def closed_port() -> int:
    """A loopback TCP port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def http_root(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    """An HTTP server on loopback serving ``tmp_path``: (base URL, folder)."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(Quiet, directory=str(tmp_path))
    )
    thread = threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", tmp_path
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize(
    ("spec", "url"),
    [
        ("rtsp://127.0.0.1:8554/cam", True),
        ("https://example.invalid/live.m3u8", True),
        ("udp://@239.0.0.1:1234", True),
        ("rtmp://host/app/key", True),
        ("webcam:0", False),
        ("synthetic:fps=30", False),
        ("recordings/video.mp4", False),
        ("C:\\videos\\take1.mp4", False),
    ],
)
def test_urls_are_told_from_paths_and_other_sources(spec, url):
    assert is_url(spec) is url


@pytest.mark.parametrize("scheme", ["rtsp", "http", "https", "tcp"])
def test_nothing_answering_a_url_is_one_line_naming_it_quickly(scheme):
    url = f"{scheme}://127.0.0.1:{closed_port()}/live"
    start = time.monotonic()
    with pytest.raises(SourceUnavailable) as err:
        open_source(url)
    assert time.monotonic() - start < 3.0
    message = str(err.value)
    assert message.startswith(f"{url}: cannot open the network stream"), message
    assert "\n" not in message and "no such video file" not in message


def test_a_silent_udp_stream_gives_up_after_the_open_timeout():
    url = f"udp://127.0.0.1:{closed_port()}"
    start = time.monotonic()
    with pytest.raises(SourceUnavailable, match=r"no video within 0\.3 s"):
        NetworkStreamSource(url, open_timeout=0.3)
    assert time.monotonic() - start < 3.0


def test_a_stream_on_loopback_delivers_frames_named_by_its_url(http_root):
    base, folder = http_root
    write_video(folder / "live.mp4", [i / 30 for i in range(30)])
    url = f"{base}/live.mp4"
    with open_source(url) as src:
        assert isinstance(src, NetworkStreamSource) and src.name == url
        frame = src.read()
    assert frame is not None and frame.image.shape == (48, 64, 3)
    assert src.camera.image_size == (64, 48)


def test_probe_of_a_dead_url_is_one_line_exit_2(capsys):
    url = f"rtsp://127.0.0.1:{closed_port()}/x"
    assert main(["probe", url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"fanfive probe: error: {url}: cannot open the network stream")
