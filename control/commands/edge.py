"""``fanfive broker`` and ``fanfive edge``: the options and the one library call of each
(:mod:`fanfive.control.edge`)."""

from __future__ import annotations

import argparse
import logging
import signal
import time
from types import FrameType

log = logging.getLogger("fanfive")

DEFAULT_DIR_HELP = "~/.fanfive/broker"


def broker_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dir",
        metavar="DIR",
        help=f"the deployment: config and credentials (default: {DEFAULT_DIR_HELP})",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=4222, help="client port (0: a free one)")
    p.add_argument("--edges", type=int, default=4, help="edge credentials to hold")
    p.add_argument(
        "--websocket", type=int, default=0, metavar="PORT", help="also NATS over WebSocket here"
    )


def broker(args: argparse.Namespace) -> str:
    from fanfive.control.edge.broker import DEFAULT_DEPLOYMENT_DIR, prepare_deployment, start_broker

    d = prepare_deployment(
        args.dir or DEFAULT_DEPLOYMENT_DIR, args.host, args.port, args.edges, args.websocket
    )
    with start_broker(d) as running:
        log.info("broker: %s (JetStream on; config %s)", d.url, d.config)
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("broker: listening on %s: reachable from other machines", args.host)
        log.info("capture: fanfive live SOURCE --publish %s --publish-credentials %s",
                 d.url, d.credentials_file("capture"))  # fmt: skip
        log.info("edges:   fanfive edge --nats %s --credentials %s (... edge-%d.toml)",
                 d.url, d.credentials_file("edge-1"), d.edges)  # fmt: skip
        if d.websocket:
            log.info("broker: WebSocket on ws://%s:%d", d.host, d.websocket)
        log.info("Ctrl-C to stop")

        def stop(signum: int, frame: FrameType | None) -> None:
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGTERM, stop)
        try:
            while running.running():
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)
        if not running.running():
            return f"broker: nats-server stopped by itself (see {d.dir / 'nats-server.log'})"
    return "broker stopped"


def edge_options(p: argparse.ArgumentParser) -> None:
    from fanfive.control.edge.booths import DEFAULT_BOOTH_SPACING_M, DEFAULT_BOOTHS

    p.add_argument("--nats", required=True, metavar="URL", help="the broker, nats://HOST:PORT")
    p.add_argument(
        "--credentials",
        metavar="TOML",
        help=f"this edge's credentials (default: {DEFAULT_DIR_HELP}/edge-1.toml)",
    )
    p.add_argument("--listen", metavar="HOST:PORT", help="participants in over OSC")
    p.add_argument("--web", metavar="HOST:PORT", help="participants in from browsers")
    p.add_argument("--crowd", type=int, default=0, metavar="N", help="a simulated crowd of N")
    p.add_argument("--avatars", metavar="HOST:PORT", help="every participant's copy out (OSC)")
    p.add_argument(
        "--booths", type=int, default=DEFAULT_BOOTHS, help="booths of the stage (first edge sets)"
    )
    p.add_argument(
        "--spacing", type=float, default=DEFAULT_BOOTH_SPACING_M, help="metres between booths"
    )
    p.add_argument("--seconds", type=float, default=0.0, help="stop after this long (0: never)")
    p.add_argument("--max-participants", type=int, default=64, help="OSC and browser at once")
    p.add_argument("--join-key", default="", help="with --web: a tab joins only with this key")
    p.add_argument(
        "--peers",
        default="",
        metavar="URL,URL",
        help="with --web: the other edges' pages (http://HOST:PORT/), where a tab moves when "
        "this edge dies",
    )
    p.add_argument("--summary", metavar="JSON", help="write the final figures here")


def edge(args: argparse.Namespace) -> str:
    from fanfive.control.edge.broker import DEFAULT_DEPLOYMENT_DIR
    from fanfive.control.edge.edge import EdgeSettings, run_edge

    settings = EdgeSettings(
        nats=args.nats,
        credentials=args.credentials or str(DEFAULT_DEPLOYMENT_DIR / "edge-1.toml"),
        listen=args.listen or "",
        web=args.web or "",
        crowd=args.crowd,
        avatars=args.avatars or "",
        booths=args.booths,
        spacing=args.spacing,
        seconds=args.seconds,
        max_participants=args.max_participants,
        join_key=args.join_key,
        peers=args.peers,
    )
    return run_edge(settings, args.summary).line()
