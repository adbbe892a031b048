"""Pages as a PDF file: vector shapes at their exact size, Courier text, nothing embedded.

A small writer of PDF 1.4 (ISO 32000-1's subset every reader opens): one catalogue, one page
tree, the base font Courier (no font file needed), and per page an uncompressed content stream
of filled paths (``f``, non-zero winding), stroked lines (``S``) and text (``Tj``). Lengths are
PostScript points (1/72 inch) with the origin at the paper's bottom-left, y up; the page's own
coordinates (metres from the top-left, y down) are converted here only.
"""

from __future__ import annotations

import numpy as np

from .drawing import Fill, Line, Page, Text
from .png import METRES_PER_INCH

POINTS_PER_METRE = 72.0 / METRES_PER_INCH


def _number(v: float) -> str:
    """A PDF real with 1/1000 point (0.35 µm) resolution, no exponent."""
    text = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")
    return f"({escaped})"


def _content(page: Page) -> bytes:
    def xy(p: np.ndarray) -> str:
        x, y = p[0] * POINTS_PER_METRE, (page.height - p[1]) * POINTS_PER_METRE
        return f"{_number(x)} {_number(y)}"

    ops: list[str] = []
    for item in page.items:
        grey = _number(item.grey)
        if isinstance(item, Fill):
            ops.append(f"{grey} g")
            for poly in item.polygons:
                ops.append(f"{xy(poly[0])} m " + " ".join(f"{xy(p)} l" for p in poly[1:]) + " h")
            ops.append("f")
        elif isinstance(item, Line):
            ops.append(f"{grey} G {_number(item.width * POINTS_PER_METRE)} w 0 J")
            ops.append(f"{xy(item.points[0])} m " + " ".join(f"{xy(p)} l" for p in item.points[1:]))
            ops.append("S")
        elif isinstance(item, Text):
            size = _number(item.size * POINTS_PER_METRE)
            at = xy(np.array([item.x, item.y]))
            ops.append(f"BT {grey} g /F1 {size} Tf {at} Td {_string(item.text)} Tj ET")
    return ("\n".join(ops) + "\n").encode("ascii")


def pdf_bytes(pages: list[Page], title: str) -> bytes:
    """A PDF document of ``pages``, one PDF page each, its media box the paper's size."""
    if not pages:
        raise ValueError("a PDF needs at least one page")
    objects: list[bytes] = []  # object number k + 1 is objects[k]
    n = len(pages)
    page_numbers = [4 + 2 * i for i in range(n)]
    objects.append(b"<< /Type /Catalog /Pages 2 0 R >>")
    kids = " ".join(f"{k} 0 R" for k in page_numbers)
    objects.append(f"<< /Type /Pages /Kids [{kids}] /Count {n} >>".encode())
    objects.append(
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Courier /Encoding /WinAnsiEncoding >>"
    )
    for page, number in zip(pages, page_numbers, strict=True):
        w, h = page.width * POINTS_PER_METRE, page.height * POINTS_PER_METRE
        box = f"0 0 {_number(w)} {_number(h)}"
        objects.append(
            f"<< /Type /Page /Parent 2 0 R /MediaBox [{box}] "
            f"/Resources << /Font << /F1 3 0 R >> >> /Contents {number + 1} 0 R >>".encode()
        )
        content = _content(page)
        objects.append(f"<< /Length {len(content)} >>\nstream\n".encode() + content + b"endstream")
    info = len(objects) + 1
    objects.append(f"<< /Title {_string(title)} /Producer (fanfive) >>".encode())
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for k, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{k} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R /Info {info} 0 R >>\n".encode()
    out += f"startxref\n{xref}\n%%EOF\n".encode()
    return bytes(out)
