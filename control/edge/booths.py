"""Booths shared by every edge: no two copies on one spot, and a participant who comes back
through another edge gets the booth they had.

The booths are one grid for the whole stage (:func:`~fanfive.control.controller.placement.
grid_slots`, key ``layout`` of :data:`~.subjects.BOOTHS_BUCKET`: the first edge writes it, the
others use it). Who holds which booth lives in the same key-value bucket, two keys per seated
participant:

- ``booth.<n>`` = ``<participant id>``: the booth's holder. Taking a free booth is a ``create``
  (it fails if the key exists: the server decides between two edges at once); taking over the
  booth of a participant who comes back is an ``update`` at the revision read (it fails if
  anyone changed it since).
- ``seat.<participant id>`` = ``<n>``: where that participant sits, so any edge finds it.

A participant gone from an edge for :data:`RELEASE_AFTER_S` frees its booth: both keys are
deleted, the booth's only at the revision this edge wrote (if another edge has taken the
participant over since, the delete fails and the booth stays theirs).

:class:`BoothBook` does this on the NATS client's loop; the edge's frame loop only reads its
``booth_of`` table (:meth:`BoothBook.seated`: the sample cut to seated participants) and
:class:`SharedBooths`, the controller's placement from that table. A participant is given to
the controller once seated (one round trip, or three on a first visit).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import logging
import random
import time
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.control.controller.placement import Placement, grid_slots
from fanfive.control.participants.table import Membership, ParticipantsSample

from .subjects import BOOTHS_BUCKET

log = logging.getLogger(__name__)

LAYOUT_KEY = "layout"
RELEASE_AFTER_S = 30.0
"""A participant gone this long frees their booth: long enough to reconnect through another
edge after a crash (the OSC table's 2 s timeout plus a client's retry), short enough that a
stage of booths does not fill with people who left."""
ADMIT_EVERY_S = 2.0
"""While participants are still waiting for booths, the seated ones join the controller at
most this often: each admission re-syncs every row and plans the joiners' hands (13 s for
25,000 joining at once on a loaded machine, in the controller), so a crowd seated over some
seconds joins in a few batches rather than on every frame. With nobody waiting (a few
participants come back from a dead edge) they join at once."""
MAX_IN_FLIGHT = 256
"""Key-value requests one edge keeps in flight at once (they pipeline over one connection)."""
DEFAULT_BOOTHS = 100_000
DEFAULT_BOOTH_SPACING_M = 2.0


@dataclasses.dataclass(frozen=True)
class BoothLayout:
    """The stage's booths: ``count`` floor spots on a grid ``spacing`` metres apart."""

    count: int
    spacing: float

    def __post_init__(self) -> None:
        if self.count < 1 or not self.spacing > 0:
            raise InputError(f"booths: need count >= 1 and spacing > 0, got {self}")

    def slots(self) -> np.ndarray:
        """(count, 3) floor points, metres, world frame."""
        return grid_slots(self.count, self.spacing)

    def to_json(self) -> bytes:
        return json.dumps({"count": self.count, "spacing": self.spacing}).encode()

    @classmethod
    def from_json(cls, data: bytes) -> BoothLayout:
        try:
            doc = json.loads(data)
            return cls(int(doc["count"]), float(doc["spacing"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"booths bucket: key {LAYOUT_KEY!r} is not a layout ({exc})") from None


class SharedBooths(Placement):
    """The controller's placement from a :class:`BoothBook`: each row's spot is its
    participant's booth (every participant it is given is seated)."""

    def __init__(self, book: BoothBook) -> None:
        self.book = book
        self.slots = book.layout.slots()
        self.reset()

    def reset(self) -> None:
        self.booth_of_row = np.zeros(0, dtype=np.intp)
        self.roots = np.zeros((0, 3))

    def apply(self, change: Membership, joined_heads: np.ndarray) -> None:
        seat = self.book.booth_of
        new = np.fromiter((seat[p] for p in change.joined), dtype=np.intp, count=change.n_joined)
        self.booth_of_row = np.concatenate([self.booth_of_row[change.keep], new])
        self.roots = self.slots[self.booth_of_row]


class BoothBook:
    """This edge's view of the shared booths (see the module docstring).

    Args:
        kv: the booths bucket (a nats-py ``KeyValue``), used on ``loop``.
        client: its NATS connection.
        loop: the NATS client's event loop.
        layout: the stage's booths.
        clock: seconds, for releasing booths of participants gone.
    """

    def __init__(
        self,
        kv: Any,
        client: Any,
        loop: asyncio.AbstractEventLoop,
        layout: BoothLayout,
        clock: Any = time.monotonic,
    ) -> None:
        self.kv, self.client, self.loop, self.layout, self.clock = kv, client, loop, layout, clock
        self.booth_of: dict[str, int] = {}
        """Participant id -> booth, for every participant seated here (read by the frame loop;
        written on the NATS loop: a dict's single-key operations are atomic)."""
        self._revision: dict[str, int] = {}
        self._pending: set[str] = set()
        self._gone: dict[str, float] = {}
        self._next = random.randrange(layout.count)
        self._jobs: asyncio.Queue[tuple[Any, str]] | None = None
        self._workers: list[asyncio.Task[None]] = []
        self._last_ids: tuple[str, ...] = ()
        self._cut: tuple[int, tuple[str, ...], np.ndarray | None] | None = None
        self._cut_at = -np.inf
        self._seatings = 0
        self.claimed = self.resumed = self.conflicts = self.released = self.failed = 0

    # ---- the frame loop's side -----------------------------------------------------------------
    def seated(self, sample: ParticipantsSample) -> ParticipantsSample:
        """``sample`` cut to the participants seated here; asks for booths for the others and
        notes who left. While nobody comes, goes or is newly seated the cut keeps one ids
        tuple (the controller's fast path)."""
        if sample.ids is not self._last_ids and sample.ids != self._last_ids:
            self._arrivals(sample.ids)
            self._last_ids = sample.ids
            self._cut = None
        now = self.clock()
        fresh = self._cut is not None and self._cut[0] == self._seatings
        storm = self._pending and self._cut is not None and now - self._cut_at < ADMIT_EVERY_S
        if not fresh and not storm:
            self._cut_at = now
            seat = self.booth_of
            got = np.fromiter((p in seat for p in sample.ids), dtype=bool, count=len(sample.ids))
            if got.all():
                self._cut = (self._seatings, sample.ids, None)
            else:
                ids = tuple(p for p, m in zip(sample.ids, got.tolist(), strict=True) if m)
                self._cut = (self._seatings, ids, got)
        assert self._cut is not None
        _, ids, mask = self._cut
        if mask is None:
            return sample
        return ParticipantsSample(
            sample.t,
            ids,
            sample.head[mask],
            sample.right_hand[mask],
            *(
                None if a is None else a[mask]
                for a in (
                    sample.head_rotation,
                    sample.left_shoulder,
                    sample.right_shoulder,
                    sample.interaction,
                )
            ),
        )

    def _arrivals(self, ids: tuple[str, ...]) -> None:
        now = self.clock()
        present = set(ids)
        for pid in set(self._last_ids) - present:
            self._gone[pid] = now
        new = [p for p in ids if p not in self.booth_of and p not in self._pending]
        for pid in present.intersection(self._gone):
            del self._gone[pid]
        if new:
            self._pending.update(new)
            self.loop.call_soon_threadsafe(self._seat_all, new)

    def seat_now(self, ids: tuple[str, ...], timeout: float) -> float:
        """Seat ``ids`` before serving (a simulated crowd, all present from its start) and wait
        until each has a booth; the seconds it took. Raises an :class:`InputError` if not done
        in ``timeout`` seconds."""
        start = self.clock()
        self._pending.update(ids)
        self.loop.call_soon_threadsafe(self._seat_all, list(ids))
        while self._pending:
            if self.clock() - start > timeout:
                raise InputError(f"booths: {len(self._pending)} not seated in {timeout:g} s")
            time.sleep(0.05)
        return self.clock() - start

    def release_gone(self) -> None:
        """Free the booths of participants gone for :data:`RELEASE_AFTER_S` (call now and
        then)."""
        now = self.clock()
        old = [p for p, t in self._gone.items() if now - t > RELEASE_AFTER_S]
        for pid in old:
            del self._gone[pid]
        if old:
            self.loop.call_soon_threadsafe(self._release_all, old)

    # ---- the NATS loop's side --------------------------------------------------------------------
    def _seat_all(self, pids: list[str]) -> None:
        self._enqueue([(self._seat, pid) for pid in pids])

    def _release_all(self, pids: list[str]) -> None:
        self._enqueue([(self._release, pid) for pid in pids])

    def _enqueue(self, jobs: list[tuple[Any, str]]) -> None:
        """Queue jobs for the :data:`MAX_IN_FLIGHT` workers (started on first use, on the
        loop: a task per participant waiting on a semaphore would cost O(waiters) per wake)."""
        if self._jobs is None:
            self._jobs = asyncio.Queue()
            self._workers = [self.loop.create_task(self._work()) for _ in range(MAX_IN_FLIGHT)]
        for job in jobs:
            self._jobs.put_nowait(job)

    async def _work(self) -> None:
        assert self._jobs is not None
        while True:
            job, pid = await self._jobs.get()
            await job(pid)

    async def _seat(self, pid: str) -> None:
        from nats.js.errors import KeyNotFoundError

        try:
            try:
                seat = await self.kv.get(f"seat.{pid}")
                booth = int(seat.value)
            except (KeyNotFoundError, ValueError):
                booth = -1
            if booth >= 0 and await self._take_over(pid, booth):
                self.resumed += 1
            else:
                await self._claim(pid)
                self.claimed += 1
        except Exception as exc:  # the broker away, the stage full: tried again later
            self.failed += 1
            log.debug("booth for %s: %s", pid, exc)
        finally:
            self._pending.discard(pid)

    async def _take_over(self, pid: str, booth: int) -> bool:
        from nats.js.errors import KeyNotFoundError, KeyWrongLastSequenceError

        try:
            held = await self.kv.get(f"booth.{booth}")
        except KeyNotFoundError:
            return False
        if held.value.decode() != pid:
            return False
        try:
            rev = await self.kv.update(f"booth.{booth}", pid.encode(), last=held.revision)
        except KeyWrongLastSequenceError:
            self.conflicts += 1
            return False
        self._seated(pid, booth, rev)
        return True

    async def _claim(self, pid: str) -> None:
        from nats.js.errors import KeyWrongLastSequenceError

        for _ in range(self.layout.count):
            booth = self._next
            self._next = (self._next + 1) % self.layout.count
            try:
                rev = await self.kv.create(f"booth.{booth}", pid.encode())
            except KeyWrongLastSequenceError:
                self.conflicts += 1
                continue
            # The seat is an index for coming back; written without waiting for the ack (one
            # round trip less per participant; if it were lost they get a new booth on return).
            await self.client.publish(f"$KV.{BOOTHS_BUCKET}.seat.{pid}", str(booth).encode())
            self._seated(pid, booth, rev)
            return
        raise InputError(f"booths: all {self.layout.count} booths are taken")

    def _seated(self, pid: str, booth: int, revision: int) -> None:
        self._revision[pid] = revision
        self.booth_of[pid] = booth
        self._seatings += 1

    async def _release(self, pid: str) -> None:
        from nats.js.errors import APIError

        booth, rev = self.booth_of.pop(pid, None), self._revision.pop(pid, None)
        if booth is None or rev is None:
            return
        try:
            await self.kv.delete(f"booth.{booth}", last=rev)
            await self.kv.delete(f"seat.{pid}")
            self.released += 1
        except APIError:  # taken over by another edge since: theirs now
            pass
        except Exception as exc:
            log.debug("releasing booth %d of %s: %s", booth, pid, exc)


async def stage_layout(kv: Any, wanted: BoothLayout) -> BoothLayout:
    """The stage's booth layout: the bucket's, or ``wanted`` written there if it has none."""
    from nats.js.errors import KeyNotFoundError, KeyWrongLastSequenceError

    try:
        await kv.create(LAYOUT_KEY, wanted.to_json())
        return wanted
    except KeyWrongLastSequenceError:
        pass
    try:
        return BoothLayout.from_json((await kv.get(LAYOUT_KEY)).value)
    except KeyNotFoundError:
        return wanted
