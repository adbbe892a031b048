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
        # Every packet that reached the listener is counted: alice's accepted, the flood's
        # ignored. The listener yields the cores to the show, so on a loaded machine the
        # kernel may drop some of the flood before the listener reads it.
        assert stats.accepted + stats.ignored == stats.packets, stats
        assert 1_000 <= stats.ignored <= 10_000, stats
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


def test_a_recorded_show_logs_every_osc_message_on_the_session_clock(tmp_path):
    """Messages decoded in the listener's process reach messages.csv as they were sent, each
    at its arrival time (``time.monotonic`` there) on the frames' time base."""
    import csv
    import json

    from fanfive.capture.camera_model import CameraModel
    from fanfive.capture.frame import Frame
    from fanfive.control.live.recording import SessionRecorder
    from fanfive.control.live.show import RecordedTable
    from fanfive.control.participants.osc import ADDRESS_INTERACTION, ADDRESS_LEAVE

    camera = CameraModel.from_fov(64, 48, 1.2)
    rec = SessionRecorder(tmp_path / "rec", camera, "")
    first = time.monotonic()
    rec.frame(Frame(np.zeros((48, 64, 3), np.uint8), 5.0, 0, camera), first)  # t = 5 s then
    sent = [
        (ADDRESS_HEAD, ["amy", 0.0, 1.5, 2.0, 0.0, 0.0, 0.0, 2.0]),
        (ADDRESS_RIGHT_HAND, ["amy", 0.25, 1.25, 1.75]),
        (ADDRESS_INTERACTION, ["amy", "handshake"]),
        (ADDRESS_LEAVE, ["amy"]),
    ]
    with ParticipantsListener("127.0.0.1", 0, table=RecordedTable(rec)) as listener:
        client = SimpleUDPClient(*listener.address)
        for address, args in sent:
            client.send_message(address, args)
        end = time.monotonic() + 30
        while listener.stats.packets < len(sent) and time.monotonic() < end:
            time.sleep(0.01)
        last = time.monotonic()
    rec.close()
    with open(tmp_path / "rec" / "messages.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["address"] for r in rows] == ["head", "right_hand", "interaction", "leave"]
    assert [json.loads(r["args"]) for r in rows] == [
        ["amy", 0.0, 1.5, 2.0, 0.0, 0.0, 0.0, 1.0],
        ["amy", 0.25, 1.25, 1.75],
        ["amy", 1.0],
        ["amy"],
    ]
    times = [float(r["t"]) for r in rows]
    assert 5.0 <= times[0] and times == sorted(times) and times[-1] <= 5.0 + last - first
