"""Thread priorities: a lowered nice level and a shortened time slice are that thread's only (the
caller's others unchanged) and threads it starts inherit them."""

from __future__ import annotations

import os
import platform
import sys
import threading
from collections.abc import Callable

import pytest

from fanfive.control.live.thread_priority import (
    lower_thread_priority,
    shorten_time_slice,
    time_slice,
)

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="per-thread nice levels are Linux's"
)


def _nice(tid: int) -> int:
    return os.getpriority(os.PRIO_PROCESS, tid)


def _changed_in_a_thread(
    change: Callable[[], object], read: Callable[[int], object]
) -> dict[str, object]:
    """In a new thread: ``read`` of it before, what ``change()`` returns, ``read`` after, and
    ``read`` of a thread it then starts ("child")."""
    seen: dict[str, object] = {}

    def run() -> None:
        me = threading.get_native_id()
        seen["before"] = read(me)
        seen["ok"] = change()
        seen["after"] = read(me)
        child = threading.Thread(target=lambda: seen.update(child=read(threading.get_native_id())))
        child.start()
        child.join()

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return seen


def test_only_the_calling_thread_is_lowered_and_threads_it_starts_inherit_it() -> None:
    main = threading.get_native_id()
    before = _nice(main)
    seen = _changed_in_a_thread(lambda: lower_thread_priority(3), _nice)
    assert seen["ok"] is True
    assert seen["after"] == min(19, int(seen["before"]) + 3)
    assert seen["child"] == seen["after"]
    assert _nice(main) == before


def _kernel_has_custom_slices() -> bool:
    """Linux 6.12 on: a normal thread's ``sched_setattr`` runtime is its slice."""
    major, minor = (int(x) for x in platform.release().split(".")[:2])
    return (major, minor) >= (6, 12) and platform.machine() in ("x86_64", "aarch64")


@pytest.mark.skipif(not _kernel_has_custom_slices(), reason="custom slices need Linux >= 6.12")
def test_a_shortened_slice_is_the_threads_own_keeps_its_nice_level_and_is_inherited() -> None:
    main = threading.get_native_id()
    before = time_slice(main)

    def lowered_and_shortened() -> bool:
        return lower_thread_priority(2) and shorten_time_slice(2.5e-4)

    seen = _changed_in_a_thread(lowered_and_shortened, lambda tid: (time_slice(tid), _nice(tid)))
    (slice_before, nice_before), after, child = seen["before"], seen["after"], seen["child"]
    assert seen["ok"] is True and slice_before != pytest.approx(2.5e-4)
    assert after == child == (pytest.approx(2.5e-4), min(19, nice_before + 2))
    assert time_slice(main) == before != pytest.approx(2.5e-4)


def test_a_slice_for_a_thread_that_is_not_there_is_refused() -> None:
    assert shorten_time_slice(tid=2**22 + 12345) is False
