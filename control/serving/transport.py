"""Participant serving behind one interface: how participants reach a process and how their
copies go back, the same in the live show (``fanfive live``) and in an edge (``fanfive edge``).

A :class:`ParticipantTransport` is one way in: :class:`OscTransport` (the OSC listener),
:class:`WebTransport` (the browser page), :class:`SimulatedTransport` (a simulated crowd). Each
says what it opened (:meth:`~ParticipantTransport.lines`), gets every processed frame
(:meth:`~ParticipantTransport.send`: the browser page sends each tab its copy; OSC participants
get theirs from the ``--avatars`` output) and closes. OSC and browser participants share one
:class:`~fanfive.control.participants.osc.LiveParticipants` table (one rate limit, one timeout,
one recording); a simulated crowd is its own feed and takes no other participants.
:class:`ParticipantServing` is a process's transports with their one feed: the live loop's
participant feed (``snapshot``) and one of its outputs (``send``, ``close``).

The transports wrap the listener, the page and the crowd without reaching into them.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

from fanfive.control.crowd.simulated import SimulatedCrowd
from fanfive.control.participants.live_table import DEFAULT_MAX_PARTICIPANTS, LiveParticipants
from fanfive.control.participants.osc import ParticipantsListener
from fanfive.control.participants.table import ParticipantsSample

if TYPE_CHECKING:
    from fanfive.control.web.avatar.model import AvatarModel
    from fanfive.control.web.bridge import WebParticipants
    from fanfive.control.web.live_status import MeasuredRates

log = logging.getLogger(__name__)


class ParticipantTransport(Protocol):
    """One way participants reach this process (see the module docstring)."""

    def lines(self) -> list[str]:
        """What it opened, for the start-up log (addresses, URLs)."""
        ...

    def send(self, result: Any) -> None:
        """This processed frame (a :class:`~fanfive.control.live.pipeline.LiveResult`), for
        the participants it serves."""
        ...

    def close(self) -> None: ...


class OscTransport:
    """Participants over OSC (:class:`~fanfive.control.participants.osc.ParticipantsListener`)
    into a shared table; their
    copies go out through the ``--avatars`` output, not through here."""

    def __init__(self, listener: ParticipantsListener) -> None:
        self.listener = listener.start()

    def lines(self) -> list[str]:
        return ["participants in: listening on {}:{}".format(*self.listener.address)]

    def send(self, result: Any) -> None:
        pass

    def close(self) -> None:
        self.listener.close()


class WebTransport:
    """Participants from browsers (:class:`~fanfive.control.web.bridge.WebParticipants`) into a
    shared table; each tab gets its own copy back."""

    def __init__(self, web: WebParticipants) -> None:
        self.web = web

    def lines(self) -> list[str]:
        lines = [
            f"participants in: the page is at {self.web.url}",
            f"stage view: {self.web.stage_url} (operator token {self.web.operator_token})",
        ]
        if self.web.peers is not None:
            peers = ", ".join(self.web.peers) or "none (--peers)"
            lines.append(f"browser failover: a tab whose edge dies moves to {peers}")
        return lines

    def send(self, result: Any) -> None:
        self.web.send(result)

    def close(self) -> None:
        self.web.close()


class SimulatedTransport:
    """A simulated crowd as its own feed: session seconds count from the first snapshot.

    ``id_prefix`` goes before every member's id (``e1-p000000``), so crowds of several
    processes sharing one stage have distinct participants.
    """

    def __init__(self, crowd: SimulatedCrowd, id_prefix: str = "") -> None:
        self.crowd, self.id_prefix = crowd, id_prefix
        self._start: float | None = None
        self._ids: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())

    def lines(self) -> list[str]:
        return [f"participants: a simulated crowd of {self.crowd.n}"]

    def snapshot(self, clock: float) -> ParticipantsSample:
        if self._start is None:
            self._start = clock
        sample = self.crowd.sample(clock - self._start)
        if not self.id_prefix:
            return sample
        if sample.ids is not self._ids[0]:  # the crowd keeps one tuple while nobody comes or goes
            self._ids = (sample.ids, tuple(self.id_prefix + pid for pid in sample.ids))
        return dataclasses.replace(sample, ids=self._ids[1])

    def send(self, result: Any) -> None:
        pass

    def close(self) -> None:
        pass


class TableFeed:
    """The shared participant table as a feed: complete participants present now."""

    def __init__(self, table: LiveParticipants) -> None:
        self.table = table

    def snapshot(self, clock: float) -> ParticipantsSample:
        return self.table.snapshot(clock)


class ParticipantServing:
    """A process's participant transports and their one feed (see the module docstring)."""

    def __init__(
        self, feed: SimulatedTransport | TableFeed, transports: Sequence[ParticipantTransport]
    ) -> None:
        self.feed, self.transports = feed, list(transports)
        self._closed = False

    def lines(self) -> list[str]:
        return [line for t in self.transports for line in t.lines()]

    def snapshot(self, clock: float) -> ParticipantsSample:
        return self.feed.snapshot(clock)

    def send(self, result: Any) -> None:
        for transport in self.transports:
            transport.send(result)

    def close(self) -> None:
        """Close every transport (once; later calls do nothing)."""
        if self._closed:
            return
        self._closed = True
        for transport in self.transports:
            try:
                transport.close()
            except Exception as exc:  # one failing to close must not keep the others open
                log.warning("closing %s: %s", type(transport).__name__, exc)


def serve_participants(
    *,
    crowd: SimulatedCrowd | None = None,
    crowd_prefix: str = "",
    listen: tuple[str, int] | None = None,
    web: tuple[str, int] | None = None,
    table: LiveParticipants | None = None,
    max_participants: int = DEFAULT_MAX_PARTICIPANTS,
    join_key: str = "",
    avatar: AvatarModel | None = None,
    stats: MeasuredRates | None = None,
    peers: tuple[str, ...] | None = None,
) -> ParticipantServing | None:
    """Open the transports asked for: a simulated ``crowd`` (ids after ``crowd_prefix``), or
    OSC on ``listen`` (host, port) and the browser page on ``web`` (host, port), both into
    ``table`` (a new one if None; ``max_participants``, ``join_key``, ``avatar``, the live
    loop's ``stats``, for the stage view's status line, and an edge's failover ``peers`` are the
    page's).
    None when nothing is asked for. A transport that fails to open closes those opened before
    it and raises (an :class:`~fanfive.capture.errors.InputError` naming the option)."""
    if crowd is not None:
        simulated = SimulatedTransport(crowd, crowd_prefix)
        return ParticipantServing(simulated, [simulated])
    if listen is None and web is None:
        return None
    table = table if table is not None else LiveParticipants()
    opened: list[ParticipantTransport] = []
    try:
        if listen is not None:
            opened.append(OscTransport(ParticipantsListener(*listen, table=table)))
        if web is not None:
            from fanfive.control.web.bridge import WebParticipants

            page = WebParticipants(
                table, *web, max_participants, join_key, avatar=avatar, stats=stats, peers=peers
            )
            opened.append(WebTransport(page))
    except BaseException:
        ParticipantServing(TableFeed(table), opened).close()
        raise
    return ParticipantServing(TableFeed(table), opened)
