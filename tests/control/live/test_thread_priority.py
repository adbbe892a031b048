"""Thread priorities: a lowered nice level and a shortened time slice are that thread's only (the
caller's others unchanged) and threads it starts inherit them."""

from __future__ import annotations

import os
import platform
import sys
import threading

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


def test_only_the_calling_thread_is_lowered_and_threads_it_starts_inherit_it() -> None:
    main = threading.get_native_id()
    before = _nice(main)
    seen: dict[str, int] = {}

    def lowered() -> None:
        me = threading.get_native_id()
        seen["before"] = _nice(me)
        seen["ok"] = lower_thread_priority(3)
        seen["after"] = _nice(me)
        child = threading.Thread(target=lambda: seen.update(child=_nice(threading.get_native_id())))
        child.start()
        child.join()

    thread = threading.Thread(target=lowered)
    thread.start()
    thread.join()
    assert seen["ok"] is True
    assert seen["after"] == min(19, seen["before"] + 3)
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
    seen: dict[str, object] = {}

    def latency_bound() -> None:
        me = threading.get_native_id()
        lower_thread_priority(2)
        seen["nice"] = _nice(me)
        seen["ok"] = shorten_time_slice(2.5e-4)
        seen["slice"], seen["nice_after"] = time_slice(me), _nice(me)
        child = threading.Thread(
            target=lambda: seen.update(child=time_slice(threading.get_native_id()))
        )
        child.start()
        child.join()

    thread = threading.Thread(target=latency_bound)
    thread.start()
    thread.join()
    assert seen["ok"] is True
    assert seen["slice"] == pytest.approx(2.5e-4) and seen["child"] == pytest.approx(2.5e-4)
    assert seen["nice_after"] == seen["nice"]
    assert time_slice(main) == before != pytest.approx(2.5e-4)


def test_a_slice_for_a_thread_that_is_not_there_is_refused() -> None:
    assert shorten_time_slice(tid=2**22 + 12345) is False
