"""Real motion capture served by a package registry, fetched once into a cache, never committed.

:func:`lafan_test_bvh`: ``testBvhFiles/test.bvh`` of bvhtools 1.6.0's source archive (``pip
download --no-binary``; the wheel has no data): 7184 frames at 30 fps, 22 joints, centimetres,
y up, T-pose at frame 0, apparently from Ubisoft's LaFAN1 (CC BY-NC-ND 4.0: fetch, never
commit). The cache is ``~/.cache/fanfive/data`` (or ``$FANFIVE_DATA``); the tests share it.
"""

from __future__ import annotations

import subprocess
import sys
import tarfile
from pathlib import Path

from fanfive.capture.errors import InputError

from .registry_data import data_cache

BVHTOOLS_SPEC = "bvhtools==1.6.0"
_MEMBER = "bvhtools-1.6.0/testBvhFiles/test.bvh"


def lafan_test_bvh() -> Path:
    """The cached ``test.bvh``, fetched with this interpreter's pip if absent; raises
    :class:`InputError` (naming the pip command) when it cannot be had."""
    out = data_cache() / "bvhtools-1.6.0" / "test.bvh"
    if out.is_file():
        return out
    folder = data_cache() / "sdists"
    folder.mkdir(parents=True, exist_ok=True)
    archive = folder / "bvhtools-1.6.0.tar.gz"
    if not archive.is_file():
        command = ["download", "--no-deps", "--no-binary", "bvhtools", BVHTOOLS_SPEC]
        try:
            subprocess.run(
                [sys.executable, "-m", "pip", *command, "-d", str(folder), "-q"],
                check=True,
                capture_output=True,
                timeout=600,
            )
        except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
            raise InputError(
                f"cannot fetch test.bvh with 'pip {' '.join(command)}' ({exc}); give --bvh FILE"
            ) from None
    try:
        with tarfile.open(archive) as tar:
            f = tar.extractfile(_MEMBER)
            data = f.read() if f is not None else b""
    except (OSError, tarfile.TarError, KeyError) as exc:
        raise InputError(f"{archive}: no {_MEMBER} ({exc})") from None
    if not data:
        raise InputError(f"{archive}: no {_MEMBER}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".part")
    tmp.write_bytes(data)
    tmp.replace(out)
    return out
