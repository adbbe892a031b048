"""The printable sheet of a marker set: every marker at true size, labelled, with a ruler.

``fanfive markers --out markers.pdf`` lays the set's markers out on A4 or US Letter pages
(:func:`sheet_pages`) and writes them as a vector PDF or as PNG pages carrying their DPI
(:func:`write_marker_sheet`), with the marker set file the tracker reads (``markers.toml``)
beside them. On the page each marker is:

* its black square at the set's size (the side the tracker's depth comes from), drawn from
  OpenCV's own bit pattern of the id, one vector path (no seams between cells);
* inside a white quiet zone one marker cell wide (the margin the detector needs, and the one
  the synthetic renderer prints), whose outer corners are marked for cutting;
* under a label: body point, id and size; where to wear it (the places
  :mod:`fanfive.pose.body.marker_placement` assumes); and an arrow at the edge that goes up
  (toward the head, fingers or shin, so the marker reads upright to the camera).

Every page carries a 150 mm ruler to check the print's scale; printing with "fit to page"
shrinks it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.output_file import written_whole
from fanfive.capture.points import POINT_NAMES
from fanfive.pose.printing.drawing import (
    Fill,
    Item,
    Line,
    Page,
    Text,
    rasterise,
    rectangle,
    text_width,
)
from fanfive.pose.printing.pdf import pdf_bytes
from fanfive.pose.printing.png import check_dpi, with_png_dpi

from .marker_set import MarkerSet

PAPERS: dict[str, tuple[str, float, float]] = {
    "a4": ("A4", 0.210, 0.297),
    "letter": ("US Letter", 0.2159, 0.2794),
}
"""Paper sizes by option name: (shown name, width, height in metres; ISO 216, ANSI/ASME Y14.1)."""
PAGE_MARGIN_M = 0.012
"""Blank edge of every page: home printers cannot print the outer 3-6.4 mm."""
TEXT_M = 0.0035
"""Label font size (about 10 pt)."""
LINE_M = 1.35 * TEXT_M
GAP_M = 0.006
"""Space between two markers' cut lines."""
RULER_M = 0.150
"""Length of the ruler on every page: fits A4 and Letter, long enough to show a 1 % error."""
THIN_M = 0.0002
"""Width of ruler ticks and cut marks (0.2 mm, a hairline)."""

WEAR: tuple[tuple[str, str], ...] = (
    ("forehead, on a headband", "toward the top of the head"),
    ("back of the LEFT hand", "toward the fingers"),
    ("back of the RIGHT hand", "toward the fingers"),
    ("belt buckle, front of the waist", "toward the head"),
    ("instep of the LEFT foot (laces)", "toward the shin"),
    ("instep of the RIGHT foot (laces)", "toward the shin"),
)
"""Per point in the six-point order: where the marker is worn and where its top edge points."""


@dataclass(frozen=True)
class _Cell:
    """One marker's block on a page: its label lines and its paper square (metres)."""

    row: int
    width: float
    height: float
    paper: float
    quiet: float
    label: tuple[str, ...]


def _cells_per_side(marker_set: MarkerSet) -> int:
    """Cells along a marker's black square: the id's bits plus a one-cell black border."""
    return int(marker_set.cv_dictionary.markerSize) + 2


def _label(marker_set: MarkerSet, row: int) -> tuple[str, ...]:
    point = int(marker_set.points[row])
    where, up = WEAR[point]
    name = POINT_NAMES[point].replace("_", " ").upper()
    lines = [
        f"{name}  id {int(marker_set.ids[row])}  {marker_set.sizes[row] * 1e3:.1f} mm square",
        f"wear: {where}",
        f"this edge up: {up}",
    ]
    moved = np.any(marker_set.offsets[row] != 0) or not np.allclose(
        marker_set.rotations[row], np.eye(3)
    )
    if moved:
        lines.insert(2, "placed by offset/rotation_deg in the .toml")
    return tuple(lines)


def _cell(marker_set: MarkerSet, row: int) -> _Cell:
    side = float(marker_set.sizes[row])
    quiet = side / _cells_per_side(marker_set)
    paper = side + 2 * quiet
    label = _label(marker_set, row)
    # The arrow takes two character widths in front of the last line.
    widest = max(text_width(line, TEXT_M) for line in label) + 2 * 0.6 * TEXT_M
    return _Cell(row, max(paper, widest), len(label) * LINE_M + paper, paper, quiet, label)


def _marker_paths(marker_set: MarkerSet, row: int, x: float, y: float) -> Fill:
    """The black cells of marker ``row`` with its black square's top-left at (x, y) metres,
    merged into one rectangle per run of black cells along a cell row."""
    n = _cells_per_side(marker_set)
    bits = cv2.aruco.generateImageMarker(marker_set.cv_dictionary, int(marker_set.ids[row]), n)
    cell = float(marker_set.sizes[row]) / n
    black = bits < 128
    runs = []
    for i in range(n):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], black[i].astype(int), [0]])))
        for j0, j1 in zip(edges[::2], edges[1::2], strict=True):
            runs.append(rectangle(x + j0 * cell, y + i * cell, x + j1 * cell, y + (i + 1) * cell))
    return Fill(tuple(runs))


def _cut_marks(x0: float, y0: float, side: float) -> list[Item]:
    """L-shaped marks at the four corners of a square of ``side`` metres from (x0, y0)."""
    arm = min(0.004, side / 4)
    marks: list[Item] = []
    for cx, dx in ((x0, 1), (x0 + side, -1)):
        for cy, dy in ((y0, 1), (y0 + side, -1)):
            corner = np.array([[cx + dx * arm, cy], [cx, cy], [cx, cy + dy * arm]])
            marks.append(Line(corner, THIN_M, 0.5))
    return marks


def _up_arrow(x: float, baseline: float) -> Fill:
    """A filled triangle pointing up the page, one cap height tall, starting at ``x``."""
    h = 0.75 * TEXT_M
    return Fill((np.array([[x, baseline], [x + h, baseline], [x + h / 2, baseline - h]]),))


def _draw_cell(marker_set: MarkerSet, cell: _Cell, x: float, y: float) -> list[Item]:
    items: list[Item] = []
    for k, line in enumerate(cell.label):
        baseline = y + (k + 0.8) * LINE_M
        if k == len(cell.label) - 1:
            items.append(_up_arrow(x, baseline))
            items.append(Text(x + 2 * 0.6 * TEXT_M, baseline, TEXT_M, line))
        else:
            items.append(Text(x, baseline, TEXT_M, line))
    top = y + len(cell.label) * LINE_M
    items += _cut_marks(x, top, cell.paper)
    items.append(_marker_paths(marker_set, cell.row, x + cell.quiet, top + cell.quiet))
    return items


def _ruler(x0: float, y: float) -> list[Item]:
    """:data:`RULER_M` of millimetre ticks hanging from a line at ``y``, centimetres numbered."""
    n_mm = round(RULER_M * 1e3)
    items: list[Item] = [Line(np.array([[x0, y], [x0 + RULER_M, y]]), THIN_M)]
    for mm in range(n_mm + 1):
        x = x0 + mm * 1e-3
        length = 0.005 if mm % 10 == 0 else 0.0035 if mm % 5 == 0 else 0.002
        items.append(Line(np.array([[x, y], [x, y + length]]), THIN_M))
        if mm % 10 == 0:
            label = str(mm // 10)
            small = 0.7 * TEXT_M
            items.append(Text(x - text_width(label, small) / 2, y + 0.0085, small, label))
    caption = f"{RULER_M * 1e3:.0f} mm ruler, 0 to {n_mm // 10} cm: measure it to check the print"
    items.append(Text(x0, y - 0.4 * LINE_M, TEXT_M, caption))
    return items


def sheet_pages(marker_set: MarkerSet, paper: str = "a4") -> list[Page]:
    """The set's markers laid out in rows on pages of ``paper`` (a key of :data:`PAPERS`), in
    the set's order, each page with a header and a ruler."""
    if paper not in PAPERS:
        raise InputError(f"--paper '{paper}': choose from {', '.join(PAPERS)}")
    paper_name, width, height = PAPERS[paper]
    left, right = PAGE_MARGIN_M, width - PAGE_MARGIN_M
    top = PAGE_MARGIN_M + 2 * LINE_M + GAP_M
    bottom = height - PAGE_MARGIN_M - 0.012 - LINE_M - GAP_M  # the ruler and its caption
    placed: list[list[tuple[_Cell, float, float]]] = [[]]
    x, y, row_height = left, top, 0.0
    for row in range(len(marker_set.ids)):
        cell = _cell(marker_set, row)
        if cell.width > right - left or cell.height > bottom - top:
            raise InputError(
                f"marker id {int(marker_set.ids[row])}: its "
                f"{marker_set.sizes[row] * 1e3:.0f} mm square does not fit on {paper_name} paper"
            )
        if x + cell.width > right:
            x, y, row_height = left, y + row_height + GAP_M, 0.0
        if y + cell.height > bottom:
            placed.append([])
            x, y, row_height = left, top, 0.0
        placed[-1].append((cell, x, y))
        x += cell.width + GAP_M
        row_height = max(row_height, cell.height)
    pages = []
    for number, cells in enumerate(placed, start=1):
        header = [
            Text(
                left,
                PAGE_MARGIN_M + 0.8 * LINE_M,
                TEXT_M,
                f"fanfive body markers, {marker_set.dictionary}, page {number} of {len(placed)}",
            ),
            Text(
                left,
                PAGE_MARGIN_M + 1.8 * LINE_M,
                TEXT_M,
                "print at 100 % ('actual size'), never 'fit to page'; keep paper flat and matte",
            ),
        ]
        body = [item for cell, cx, cy in cells for item in _draw_cell(marker_set, cell, cx, cy)]
        ruler = _ruler(left, height - PAGE_MARGIN_M - 0.012)
        pages.append(Page(width, height, (*header, *body, *ruler)))
    return pages


@dataclass(frozen=True)
class SheetFiles:
    """What :func:`write_marker_sheet` wrote: the page file(s) and the marker set file, which
    it left as it was when that file already described the same markers."""

    pages: tuple[Path, ...]
    page_count: int
    paper: str
    marker_file: Path
    marker_file_kept: bool

    def line(self) -> str:
        files = ", ".join(str(p) for p in self.pages)
        kept = " (it already lists these markers: left as it was)" if self.marker_file_kept else ""
        what = f"{self.page_count} page{'s' if self.page_count > 1 else ''} of {self.paper}"
        return f"wrote {files} ({what}) and {self.marker_file}{kept}"


def _png_names(out: Path, n: int) -> list[Path]:
    """``out`` for a single page; ``stem-1.png`` ... for several."""
    if n == 1:
        return [out]
    return [out.with_name(f"{out.stem}-{k}{out.suffix}") for k in range(1, n + 1)]


def _keeps_marker_file(path: Path, marker_set: MarkerSet, force: bool) -> bool:
    """Whether the marker set file ``path`` stays as it is; raises :class:`InputError` if it
    exists, lists other markers (or is no marker set) and ``force`` is not given."""
    if not path.exists():
        return False
    try:
        if MarkerSet.load(path).same_markers(marker_set):
            return True
    except InputError:
        pass
    if force:
        return False
    raise InputError(
        f"{path}: exists and does not list these markers; move it away or pass --force "
        "to replace it"
    )


def write_marker_sheet(
    marker_set: MarkerSet,
    out: str | Path,
    paper: str = "a4",
    dpi: float = 300.0,
    force: bool = False,
) -> SheetFiles:
    """Write the sheet to ``out`` (``.pdf``: one document; ``.png``: one image per page at
    ``dpi``, ``stem-1.png`` ... when there are several) and the marker set file beside it
    (``out`` with ``.toml``). An existing marker set file is never silently replaced: kept if
    it lists the same markers, else an :class:`InputError` unless ``force``."""
    out = Path(out)
    kind = out.suffix.lower()
    if kind not in (".pdf", ".png"):
        raise InputError(f"--out {out}: must end in .pdf or .png")
    if kind == ".png":
        check_dpi(dpi)
    pages = sheet_pages(marker_set, paper)
    marker_file = out.with_suffix(".toml")
    kept = _keeps_marker_file(marker_file, marker_set, force)
    if kind == ".pdf":
        names = [out]
        title = f"fanfive body markers ({marker_set.dictionary})"
        with written_whole(out, "--out") as partial:
            partial.write_bytes(pdf_bytes(pages, title))
    else:
        names = _png_names(out, len(pages))
        for name, page in zip(names, pages, strict=True):
            ok, png = cv2.imencode(".png", rasterise(page, dpi))
            if not ok:
                raise InputError(f"--out {name}: OpenCV could not encode the page")
            with written_whole(name, "--out") as partial:
                partial.write_bytes(with_png_dpi(png.tobytes(), dpi))
    if not kept:
        comment = (
            f"fanfive marker set, printed as {names[0].name}: sizes are the black squares' "
            "sides in metres.\nRead by fanfive track/live --markers; the format is in README.md."
        )
        with written_whole(marker_file, "--out") as partial:
            partial.write_text(marker_set.to_toml(comment))
    return SheetFiles(tuple(names), len(pages), PAPERS[paper][0], marker_file, kept)
