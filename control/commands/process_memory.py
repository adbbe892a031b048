"""Freed memory kept in the process, so per-frame arrays do not page-fault.

The controller makes new arrays every frame (a frame's outputs must stay as they were while a
sender thread or the recording still holds them): at 100,000 participants a few dozen of
0.8-4 MB each. glibc's malloc serves blocks above its mmap threshold (128 KiB, raised only
when such a block is freed) with fresh pages from the OS and gives the top of the heap back once
more than its trim threshold (twice that) is free, so each frame's arrays came back as new pages:
200 to 1,000 minor page faults a frame at 100,000 participants, measured, each a few
microseconds on a virtual machine. :func:`keep_freed_memory` sets both thresholds once for the
process (what ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_`` would at its start):
blocks up to 32 MiB come from the heap and up to 256 MiB of freed heap stays with the process.
Other C libraries are left as they are.
"""

from __future__ import annotations

import ctypes
import platform

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20
"""Largest block served from the heap (glibc's own upper limit for this setting)."""
TRIM_THRESHOLD_BYTES = 256 << 20
"""Freed heap kept by the process before any is given back to the OS."""


def keep_freed_memory() -> bool:
    """Set glibc's malloc thresholds for this process; False (nothing changed) elsewhere."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL(None)
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None:
        return False
    return bool(
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
