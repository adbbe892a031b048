"""Reading fanfive's CSV files by column name: one place that checks the header and numbers
the rows, so every reader names the file, the missing column and the line in its errors."""

from __future__ import annotations

import csv
from collections.abc import Iterator, Sequence
from pathlib import Path

from .errors import InputError


def rows_by_column(
    path: Path, columns: Sequence[str], what: str
) -> Iterator[tuple[int, list[str]]]:
    """``(line number, the named columns' fields)`` for every non-empty row of ``path``.

    ``what`` names the file's kind in errors ("points file"). A missing file, an empty file, a
    missing column or a short row is an :class:`InputError` naming the file (and line).
    """
    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    try:
        yield from _rows(path, columns, what)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text {what} (byte {exc.start} is not UTF-8)") from None


def _rows(path: Path, columns: Sequence[str], what: str) -> Iterator[tuple[int, list[str]]]:
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise InputError(f"{path}: empty {what} (no header)")
        index = {name.strip(): i for i, name in enumerate(header)}
        for col in columns:
            if col not in index:
                raise InputError(f"{path}: missing column '{col}'")
        cols = [index[c] for c in columns]
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) < len(header):
                raise InputError(f"{path}:{line_no}: {len(row)} fields, expected {len(header)}")
            yield line_no, [row[c] for c in cols]
