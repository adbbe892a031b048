"""Thread priorities, so the threads that must answer at once (a frame's arrival, the capture)
get a busy machine's cores first and the bulk work takes what is left.

Two Linux levers, both per thread (threads started afterwards inherit them):

- :func:`lower_thread_priority`: the nice level of the bulk work (a frame loop, an encoder);
  the process's other threads stay where they were.
- :func:`shorten_time_slice`: the time slice a latency-bound thread asks for (Linux's EEVDF
  scheduler, 6.12 on). A thread that wakes for a short job with a short slice gets an early
  virtual deadline, so it takes a core from a longer-sliced busy thread at once instead of
  waiting for that thread's slice (1.4 ms here, the default on two cores) to run out.

Where the OS has neither (macOS, Windows, older kernels) nothing changes.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct
import threading
from pathlib import Path

LATENCY_SLICE_S = 1e-4
"""The slice asked for a latency-bound thread: the shortest Linux grants (0.1 ms)."""

_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274}
"""The ``sched_setattr`` system call's number (no C library wrapper before glibc 2.41)."""
_SCHED_ATTR = struct.Struct("=IIQiIQQQ")
"""``struct sched_attr``, its first version (48 bytes): size, policy, flags, nice, priority,
runtime (for a normal thread: the slice, ns), deadline, period."""


def lower_thread_priority(levels: int) -> bool:
    """Lower the calling thread's CPU priority by ``levels`` nice levels (Linux); False where the
    OS does not allow it."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + levels)
    except (AttributeError, OSError):  # no per-thread priorities here (macOS, Windows)
        return False
    return True


def time_slice(tid: int) -> float | None:
    """Thread ``tid``'s time slice in seconds (Linux's ``/proc``, EEVDF kernels); None where
    the kernel does not say."""
    try:
        for line in Path(f"/proc/{tid}/sched").read_text().splitlines():
            if line.startswith("se.slice"):
                return int(line.split(":")[1]) / 1e9
    except (OSError, ValueError):
        pass
    return None


def shorten_time_slice(seconds: float = LATENCY_SLICE_S, tid: int | None = None) -> bool:
    """Ask for a time slice of ``seconds`` (0.1-100 ms) for thread ``tid`` (default: the
    calling one; another process's thread needs the same user), keeping its nice level. Only a
    normal (``SCHED_OTHER``) thread is changed. True when the kernel now reports that slice
    (:func:`time_slice`); False where it cannot (not Linux, a kernel before 6.12)."""
    number = _SCHED_SETATTR.get(platform.machine())
    if number is None or not hasattr(os, "sched_getscheduler"):
        return False
    tid = threading.get_native_id() if tid is None else tid
    try:
        if os.sched_getscheduler(tid) != os.SCHED_OTHER:
            return False
        nice = os.getpriority(os.PRIO_PROCESS, tid)
    except OSError:
        return False
    attr = ctypes.create_string_buffer(
        _SCHED_ATTR.pack(_SCHED_ATTR.size, os.SCHED_OTHER, 0, nice, 0, int(seconds * 1e9), 0, 0)
    )
    call = ctypes.CDLL(None, use_errno=True).syscall
    if call(ctypes.c_long(number), ctypes.c_long(tid), attr, ctypes.c_long(0)) != 0:
        return False
    slice_s = time_slice(tid)
    return slice_s is not None and abs(slice_s - seconds) < 1e-6
