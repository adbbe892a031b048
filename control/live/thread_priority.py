"""Lowering one thread's CPU priority, so the threads that must answer at once (a frame's
arrival, the capture) get a busy machine's cores first and the bulk work takes what is left.

Linux keeps a nice level per thread: lowering the calling thread's leaves the process's other
threads (and the ones it started before) where they were; threads it starts afterwards inherit
it. Where the OS has no per-thread priorities (macOS, Windows) nothing changes.
"""

from __future__ import annotations

import os
import threading


def lower_thread_priority(levels: int) -> bool:
    """Lower the calling thread's CPU priority by ``levels`` nice levels (Linux); False where the
    OS does not allow it."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + levels)
    except (AttributeError, OSError):  # no per-thread priorities here (macOS, Windows)
        return False
    return True
