"""What a printed page shows, in metres on the paper, and its raster at a print resolution.

Page coordinates: metres from the paper's top-left corner, x to the right, y down the page.
Grey levels: 0 black, 1 white (the paper). Text is Courier (a PDF base font, on every PDF
reader and printer) so its width is known without a font file: every glyph advances
:data:`TEXT_ADVANCE_EM` of the font size.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .png import METRES_PER_INCH

TEXT_ADVANCE_EM = 0.6
"""Courier's advance width, 600/1000 em for every glyph (Adobe's Courier AFM)."""
CAP_HEIGHT_EM = 0.57
"""Courier's capital height, 571/1000 em (Adobe's Courier AFM); the raster's letters match it."""
_SUBPIXEL_BITS = 8
_HERSHEY_CAP_PX = cv2.getTextSize("H", cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)[0][1]


@dataclass(frozen=True)
class Fill:
    """Closed polygons, each (K, 2) page metres, filled in one grey; they must not overlap
    (a shape with holes is drawn as the pieces around them)."""

    polygons: tuple[np.ndarray, ...]
    grey: float = 0.0


@dataclass(frozen=True)
class Line:
    """A polyline (K, 2) page metres, stroked ``width`` metres wide."""

    points: np.ndarray
    width: float
    grey: float = 0.0


@dataclass(frozen=True)
class Text:
    """One line of ASCII text, its baseline starting at (``x``, ``y``) page metres; ``size``
    is the font size (em) in metres."""

    x: float
    y: float
    size: float
    text: str
    grey: float = 0.0

    def __post_init__(self) -> None:
        if not self.text.isascii() or not self.text.isprintable():
            raise ValueError(f"page text must be printable ASCII: {self.text!r}")

    @property
    def width(self) -> float:
        """Advance width of the line, metres."""
        return text_width(self.text, self.size)


Item = Fill | Line | Text


@dataclass(frozen=True)
class Page:
    """One sheet of paper, ``width`` × ``height`` metres, and what is printed on it."""

    width: float
    height: float
    items: tuple[Item, ...]


def text_width(text: str, size: float) -> float:
    """Advance width in metres of ``text`` set in Courier of ``size`` metres."""
    return len(text) * TEXT_ADVANCE_EM * size


def rectangle(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """(4, 2) corners of an axis-aligned rectangle, page metres, clockwise on the paper."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def page_shape_px(page: Page, dpi: float) -> tuple[int, int]:
    """(height, width) in pixels of ``page`` rasterised at ``dpi``."""
    ppm = dpi / METRES_PER_INCH
    return round(page.height * ppm), round(page.width * ppm)


def rasterise(page: Page, dpi: float) -> np.ndarray:
    """``page`` as an (H, W) uint8 grey image at ``dpi`` pixels per inch: pixel (i, j) covers
    page metres [j, j + 1) × [i, i + 1) divided by the pixels per metre. Fills cover the pixels
    whose centres they contain, so an edge lands within half a pixel of its place."""
    ppm = dpi / METRES_PER_INCH
    out = np.full(page_shape_px(page, dpi), 255, np.uint8)
    one = 1 << _SUBPIXEL_BITS

    def px(points: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(points) * ppm - 0.5) * one).astype(np.int32)

    for item in page.items:
        grey = round(item.grey * 255)
        if isinstance(item, Fill):
            cv2.fillPoly(out, [px(p) for p in item.polygons], grey, cv2.LINE_8, _SUBPIXEL_BITS)
        elif isinstance(item, Line):
            thick = max(1, round(item.width * ppm))
            cv2.polylines(out, [px(item.points)], False, grey, thick, cv2.LINE_AA, _SUBPIXEL_BITS)
        else:
            _raster_text(out, item, ppm)
    return out


def _raster_text(out: np.ndarray, text: Text, ppm: float) -> None:
    """OpenCV's Hershey letters at Courier's cap height, squeezed to fit Courier's width."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    scale = CAP_HEIGHT_EM * text.size * ppm / _HERSHEY_CAP_PX
    natural = cv2.getTextSize(text.text, font, scale, 1)[0][0]
    scale *= min(1.0, text.width * ppm / max(natural, 1))
    thickness = max(1, round(scale * 1.6))
    origin = (round(text.x * ppm), round(text.y * ppm))
    cv2.putText(out, text.text, origin, font, scale, round(text.grey * 255), thickness, cv2.LINE_AA)
