"""Participants driven over OSC from a process of their own, failing over between edges.

``python osc_participants_driver.py SECONDS N PORT1,PORT2,...``: N participants (``drv00`` ...)
standing in a row, each sending its head and right hand at 30 Hz to 127.0.0.1 on the first port
of its own rotation of the list (participant k starts at port k mod len). Each sends through a
connected UDP socket: when its edge's port closes (the edge died) the kernel's ICMP "port
unreachable" fails the next send with ConnectionRefusedError, and the participant moves to the
next port of its list, as an OSC sender would. Prints one line per move: ``moved PID PORT``.
"""

from __future__ import annotations

import math
import socket
import sys
import time

from pythonosc.osc_message_builder import OscMessageBuilder

RATE_HZ = 30.0


def _message(address: str, pid: str, xyz: tuple[float, float, float]) -> bytes:
    b = OscMessageBuilder(address)
    b.add_arg(pid)
    for v in xyz:
        b.add_arg(float(v), "f")
    return bytes(b.build().dgram)


def main() -> None:
    seconds, n, ports = (
        float(sys.argv[1]),
        int(sys.argv[2]),
        [int(p) for p in sys.argv[3].split(",")],
    )
    pids = [f"drv{k:02d}" for k in range(n)]
    at = [k % len(ports) for k in range(n)]
    socks = []
    for k in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.connect(("127.0.0.1", ports[at[k]]))
        socks.append(s)
    start = time.monotonic()
    step = 0
    while time.monotonic() - start < seconds:
        t = time.monotonic() - start
        for k, pid in enumerate(pids):
            x, z = 1.5 * k, 3.0
            head = (x, 1.6 + 0.01 * math.sin(t), z)
            hand = (x + 0.2, 1.2 + 0.3 * math.sin(2 * t + k), z - 0.4)
            try:
                socks[k].send(_message("/fanfive/participant/head", pid, head))
                socks[k].send(_message("/fanfive/participant/right_hand", pid, hand))
            except ConnectionRefusedError:
                at[k] = (at[k] + 1) % len(ports)
                socks[k].close()
                socks[k] = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks[k].connect(("127.0.0.1", ports[at[k]]))
                print(f"moved {pid} {ports[at[k]]}", flush=True)
        step += 1
        time.sleep(max(0.0, start + step / RATE_HZ - time.monotonic()))


if __name__ == "__main__":
    main()
