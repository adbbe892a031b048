"""The CLI's malloc settings: per-frame arrays of 100,000 participants reuse the process's own
pages instead of page-faulting fresh ones from the OS every frame."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

# In a fresh interpreter, so this process's own heap and settings do not matter: a frame-like
# pattern (four arrays of 100,000 values, 0.8 MB each, written, then freed, as the controller's
# per-row arrays) repeated 50 times, its minor page faults counted after a warm-up, without and
# with the CLI's settings.
_FRAMES = """
import resource, sys
import numpy as np
if sys.argv[1] == "kept":
    from fanfive.control.commands.process_memory import keep_freed_memory
    assert keep_freed_memory()
def frame():
    rows = [np.empty(100_000) for _ in range(4)]
    for k, a in enumerate(rows):
        a.fill(k)
    return sum(float(a[-1]) for a in rows)
for _ in range(5):
    frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    frame()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run(
        [sys.executable, "-c", _FRAMES, mode], check=True, capture_output=True, text=True
    )
    return int(out.stdout)


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
    reason="the settings are glibc's",
)
def test_kept_memory_stops_per_frame_page_faults() -> None:
    default, kept = _faults("default"), _faults("kept")
    # 50 frames of 3.2 MB each: glibc's defaults give the freed top of the heap back (more
    # than twice the largest block is free) and fault it in again, up to 780 pages a frame;
    # kept, the same pages serve every frame.
    assert default > 50 * 100, default
    assert kept < 50, kept
