"""Participants over OSC drive the live show's controller (loopback); a flood of malformed
packets during the show leaves the loop running and the participant table unchanged."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from fanfive.capture.sources.video import VideoFileSource
from fanfive.control.live.loop import LiveLoop
from fanfive.control.live.session import SessionSettings
from fanfive.control.live.show import build_pipeline
from fanfive.control.participants.osc import (
    ADDRESS_HEAD,
    ADDRESS_RIGHT_HAND,
    ParticipantsListener,
)
from fanfive.fixtures import DEMO_RECORDING

from osc_loopback import malformed_packet

DEMO = DEMO_RECORDING
HAND_Y = 1.3  # metres: the participant holds the hand at this height


class Collect:
    """An output that keeps what the copies did."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, tuple[str, ...], np.ndarray]] = []

    def send(self, result) -> None:
        if result.copies is not None and len(result.copies):
            self.rows.append((result.t, result.copies.ids, result.copies.right_hand_target.copy()))

    def close(self) -> None:
        pass


@pytest.mark.slow
def test_osc_participant_drives_the_controller_through_a_flood_of_bad_packets():
    stop = threading.Event()
    with ParticipantsListener("127.0.0.1", 0) as listener:
        client = SimpleUDPClient(*listener.address)

        def participant() -> None:
            start = time.monotonic()
            while not stop.is_set():
                x = 0.15 * math.sin(time.monotonic() - start)
                client.send_message(ADDRESS_HEAD, ["alice", 0.0, 1.6, 3.2])
                client.send_message(ADDRESS_RIGHT_HAND, ["alice", x, HAND_Y, 2.9])
                time.sleep(0.03)

        def flood() -> None:
            rng = np.random.default_rng(5)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                for start in range(0, 10_000, 200):
                    for k in range(start, start + 200):
                        s.sendto(malformed_packet(rng, k), listener.address)
                    time.sleep(0.02)

        sender, flooder = threading.Thread(target=participant), threading.Thread(target=flood)
        sender.start()
        flooder.start()
        collect = Collect()
        try:
            with VideoFileSource(DEMO / "video.mp4", realtime=True, end=5.0) as video:
                settings = SessionSettings(source="demo", placement="in_front")
                pipeline = build_pipeline(settings, video.camera)
                summary = LiveLoop(video, pipeline, [collect], participants=listener).run()
        finally:
            # Alice goes on sending until the flood is over (on a loaded machine it may outlast
            # the show): she must still be there after it, her copy never dropped by it.
            flooder.join()
            time.sleep(0.2)  # let the last datagrams land
            present = listener.snapshot().ids
            stop.set()
            sender.join()
        stats = listener.stats
        assert listener.running
        assert stats.ignored == 10_000, stats
        assert present == ("alice",)
    assert summary.failed == 0
    assert summary.frames_out > 60
    assert collect.rows, "no copy was ever made (calibration or participants)"
    assert all(ids == ("alice",) for _, ids, _ in collect.rows)
    # After the copy settles (minimum-jerk, 0.8 s), its hand target is at the participant's
    # hand height: y is followed in the copy's frame, and up is up in every copy's frame.
    settle = collect.rows[0][0] + 1.0
    late = np.array([target[0, 1] for t, _, target in collect.rows if t >= settle])
    assert late.size > 10
    np.testing.assert_allclose(late, HAND_Y, atol=0.01)
