"""The generated deployment: credentials per deployment, kept across restarts, private; the
broker's authorization refuses what a user may not do; no broker is one line and exit 2."""

from __future__ import annotations

import stat
import subprocess
import sys
import threading
import time

import pytest

from fanfive.control.edge.broker import Broker, Deployment, prepare_deployment
from fanfive.control.edge.credentials import Credentials
from fanfive.control.edge.nats_thread import BrokerUnavailable, NatsThread
from fanfive.control.edge.subjects import CALIBRATION_KEY, PERFORMER_FRAMES, STAGE_BUCKET


def test_credentials_are_generated_private_and_kept(tmp_path) -> None:  # type: ignore[no-untyped-def]
    a = prepare_deployment(tmp_path / "a", port=0, edges=2)
    b = prepare_deployment(tmp_path / "b", port=0, edges=2)
    users = ("admin", "capture", "edge-1", "edge-2")
    passwords = {u: a.credentials(u).password for u in users}
    assert len(set(passwords.values())) == len(users)  # none shared, none a default
    assert all(len(p) >= 32 for p in passwords.values())
    assert all(b.credentials(u).password != passwords[u] for u in users)
    for path in [a.config, *(a.credentials_file(u) for u in users)]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    again = prepare_deployment(tmp_path / "a", port=a.port, edges=3)
    assert all(again.credentials(u).password == passwords[u] for u in users)
    assert again.credentials_file("edge-3").is_file()
    assert f"127.0.0.1:{a.port}" in again.config.read_text()


def _client(d: Deployment, user: str, errors: list[Exception] | None = None) -> NatsThread:
    said = errors if errors is not None else []
    return NatsThread(d.url, d.credentials(user), f"test-{user}", on_error=said.append)


@pytest.mark.slow
def test_edge_publishing_on_the_performers_subject_is_refused(
    deployment: Deployment, broker: Broker
) -> None:
    got: list[bytes] = []
    arrived = threading.Event()

    async def on_frame(msg) -> None:  # type: ignore[no-untyped-def]
        got.append(msg.data)
        arrived.set()

    listener = _client(deployment, "edge-2")
    listener.call(listener.client.subscribe(PERFORMER_FRAMES, cb=on_frame))
    listener.call(listener.client.flush())
    errors: list[Exception] = []
    intruder = NatsThread(
        deployment.url, deployment.credentials("edge-1"), "x", on_error=errors.append
    )
    capture = _client(deployment, "capture")
    try:
        intruder.publish(PERFORMER_FRAMES, b"forged")
        intruder.call(intruder.client.flush())
        capture.publish(PERFORMER_FRAMES, b"genuine")
        capture.call(capture.client.flush())
        assert arrived.wait(5)
        time.sleep(0.3)
        assert got == [b"genuine"]
        assert any("permissions violation" in str(e).lower() for e in errors), errors

        async def write_stage() -> None:
            kv = await intruder.client.jetstream().key_value(STAGE_BUCKET)
            await kv.put(CALIBRATION_KEY, b"{}")

        with pytest.raises(Exception):  # noqa: B017 - the write times out: the broker drops it
            intruder.call(write_stage(), timeout=8)
    finally:
        for c in (intruder, capture, listener):
            c.close()


@pytest.mark.slow
def test_wrong_password_is_refused(deployment: Deployment, broker: Broker) -> None:
    with pytest.raises(BrokerUnavailable, match="Authorization Violation"):
        NatsThread(deployment.url, Credentials("edge-1", "guess"), "x")


def test_no_broker_at_start_is_one_line_and_exit_2(deployment: Deployment) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "fanfive.control.commands.cli", "edge", "--nats", deployment.url,
         "--credentials", str(deployment.credentials_file("edge-1")), "--crowd", "3"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and deployment.url in lines[0] and "fanfive broker" in lines[0]
