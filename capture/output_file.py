"""Writing a result file so that a mistake costs no work and a half-written file never looks
complete.

:func:`writable_output` checks an output path before the work that fills it starts: its folder
is made if missing, and a path that cannot be written (a folder in the way, no permission, a
file where a folder should be) is a one-line :class:`InputError` naming the option and the
operating system's reason. :func:`written_whole` writes through a hidden partial file beside the
target, renamed onto it only when the writing succeeded, so a crash or an error leaves either
the old file or none.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError


def writable_output(path: str | Path, option: str) -> Path:
    """``path`` as a :class:`Path`, its folder created; raises :class:`InputError` naming
    ``option`` (e.g. ``"--out"``) when it cannot be written there."""
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{option} {out}: is a folder; give a file name")
    blocker = next((p for p in out.parents if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        raise InputError(f"{option} {out}: {blocker} is a file, not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out.parent):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{option} {out}: cannot write in {out.parent} ({reason})") from None
    return out


@contextmanager
def written_whole(path: str | Path, option: str) -> Iterator[Path]:
    """Yield a partial path beside ``path`` (same suffix, so writers that choose a format by
    it still do); when the block ends without an error it replaces ``path``, else it is
    removed. Errors writing name ``option``."""
    out = writable_output(path, option)
    partial = out.with_name(f".{out.stem}.partial{out.suffix}")
    try:
        yield partial
        os.replace(partial, out)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{option} {out}: cannot write ({reason})") from None
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
