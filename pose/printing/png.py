"""PNG files that carry their print resolution."""

from __future__ import annotations

import struct
import zlib

from fanfive.capture.errors import InputError

METRES_PER_INCH = 0.0254


def with_png_dpi(png: bytes, dpi: float) -> bytes:
    """``png`` with a ``pHYs`` chunk saying ``dpi`` (as pixels per metre), so viewers and
    printers print it at its true size; placed right after ``IHDR``, as the PNG standard asks."""
    ppm = round(dpi / METRES_PER_INCH)
    body = b"pHYs" + struct.pack(">IIB", ppm, ppm, 1)  # unit 1: metre
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body))
    end_of_ihdr = 8 + 4 + 4 + 13 + 4
    return png[:end_of_ihdr] + chunk + png[end_of_ihdr:]


MIN_DPI, MAX_DPI = 10, 1200
"""The print resolutions fanfive draws at (a 7x5 ChArUco board at 1200 dpi is 11,500 pixels
wide)."""


def check_dpi(dpi: float, option: str = "--dpi") -> None:
    """Raise :class:`InputError` naming ``option`` unless ``dpi`` is a printer's resolution."""
    if not MIN_DPI <= dpi <= MAX_DPI:
        raise InputError(
            f"{option} {dpi:g}: must be {MIN_DPI} to {MAX_DPI} (a printer's resolution)"
        )
