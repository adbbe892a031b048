"""Lowering one thread's priority: that thread's nice level only, the caller's others unchanged."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from fanfive.control.live.thread_priority import lower_thread_priority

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
