"""Calibration targets: ChArUco boards and plain chessboards, their files and their detection.

A :class:`Board` is either a ChArUco board (``squares_x`` × ``squares_y`` squares, ArUco
markers of side ``marker`` in the white squares) or a chessboard (``squares_x`` ×
``squares_y`` *inner corners*). Board coordinates are OpenCV's: origin at the first inner
corner (chessboard) or the board's outer corner (ChArUco), x along a row, y down the printed
page, z into the page (right-handed), metres.

Board file (TOML, written beside ``board.png`` by ``fanfive board``)::

    kind = "charuco"          # or "chessboard"
    squares_x = 7
    squares_y = 5
    square = 0.035            # metres, as measured on the print
    marker = 0.026            # ChArUco only
    dictionary = "DICT_5X5_100"
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.output_file import written_whole
from fanfive.capture.toml_file import read_toml
from fanfive.pose.markers.marker_set import DICTIONARIES
from fanfive.pose.printing.png import check_dpi, with_png_dpi

MIN_VIEW_POINTS = 6
"""A view with fewer board points found than this is not used."""


@dataclass(frozen=True)
class Board:
    """A calibration target; lengths in metres (see the module docstring)."""

    kind: str = "charuco"
    squares_x: int = 7
    squares_y: int = 5
    square: float = 0.035
    marker: float = 0.026
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.kind not in ("charuco", "chessboard"):
            raise InputError(f"board: kind must be 'charuco' or 'chessboard', got '{self.kind}'")
        if self.squares_x < 3 or self.squares_y < 3:
            raise InputError(f"board: needs at least 3x3, got {self.squares_x}x{self.squares_y}")
        if not self.square > 0:
            raise InputError(f"board: square size must be positive metres, got {self.square}")
        if self.kind == "charuco":
            if not 0 < self.marker < self.square:
                raise InputError(
                    f"board: marker size {self.marker} must be positive and below the square "
                    f"size {self.square}"
                )
            if self.dictionary not in DICTIONARIES:
                raise InputError(f"board: unknown dictionary '{self.dictionary}'")

    @classmethod
    def chessboard(cls, pattern: str, square: float) -> Board:
        """A chessboard from ``"COLSxROWS"`` inner corners and the square side in metres."""
        cols, _, rows = pattern.lower().partition("x")
        try:
            return cls("chessboard", int(cols), int(rows), float(square), 0.0, "")
        except ValueError:
            raise InputError(
                f"--chessboard: expected COLSxROWS inner corners like 9x6, got '{pattern}'"
            ) from None

    def charuco(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square, self.marker, dictionary
        )

    def save(self, path: str | Path) -> None:
        lines = [f'kind = "{self.kind}"', f"squares_x = {self.squares_x}"]
        lines += [f"squares_y = {self.squares_y}", f"square = {self.square!r}"]
        if self.kind == "charuco":
            lines += [f"marker = {self.marker!r}", f'dictionary = "{self.dictionary}"']
        Path(path).write_text("\n".join(lines) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Board:
        data = read_toml(path, "board file")
        known = {"kind", "squares_x", "squares_y", "square", "marker", "dictionary"}
        for key in data:
            if key not in known:
                raise InputError(f"{path}: unknown key '{key}'")
        types = {"squares_x": int, "squares_y": int, "square": float, "marker": float}
        for key, typ in types.items():
            v = data.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise InputError(f"{path}: '{key}' must be a number")
            if typ is int and v is not None and not isinstance(v, int):
                raise InputError(f"{path}: '{key}' must be an integer")
        try:
            return cls(**data)
        except (InputError, TypeError) as exc:
            raise InputError(f"{path}: {exc}") from None

    def image(self, dpi: float = 300.0, margin_m: float = 0.01) -> np.ndarray:
        """A printable (H, W) uint8 image at ``dpi``, with its true square size written under it."""
        px_per_m = dpi / 0.0254
        square_px = round(self.square * px_per_m)
        w = self.squares_x * square_px
        h = self.squares_y * square_px
        margin = round(margin_m * px_per_m)
        if self.kind == "charuco":
            board = self.charuco().generateImage((w, h), marginSize=0)
        else:
            # squares_x x squares_y inner corners need one more square each way.
            ix, iy = np.meshgrid(np.arange(self.squares_x + 1), np.arange(self.squares_y + 1))
            cells = ((ix + iy) % 2 == 0).astype(np.uint8) * 255
            w, h = (self.squares_x + 1) * square_px, (self.squares_y + 1) * square_px
            board = cv2.resize(cells, (w, h), interpolation=cv2.INTER_NEAREST)
        lines = (self.describe(), "print at 100 %, then check the square with a ruler")
        font, text_h = cv2.FONT_HERSHEY_SIMPLEX, round(0.006 * px_per_m)
        widest = max(cv2.getTextSize(line, font, 1.0, 2)[0][0] for line in lines)
        # The caption's scale: its line height, shrunk if the widest line would not fit.
        scale = min(text_h / 22.0, 0.98 * w / widest)
        thickness = max(1, round(scale * 2))
        line_px = round(34 * scale)
        out = np.full((h + 2 * margin + line_px * len(lines), w + 2 * margin), 255, np.uint8)
        out[margin : margin + h, margin : margin + w] = board
        for k, line in enumerate(lines):
            y = h + margin + round((k + 0.8) * line_px)
            cv2.putText(out, line, (margin, y), font, scale, 0, thickness, cv2.LINE_AA)
        return out

    def describe(self) -> str:
        if self.kind == "charuco":
            return (
                f"ChArUco {self.squares_x}x{self.squares_y} {self.dictionary}: square "
                f"{self.square * 1e3:.1f} mm, marker {self.marker * 1e3:.1f} mm"
            )
        return (
            f"chessboard {self.squares_x}x{self.squares_y} inner corners, "
            f"square {self.square * 1e3:.1f} mm"
        )


@dataclass(frozen=True)
class BoardView:
    """Board points found in one image: object points (N, 3) metres, image points (N, 2) px."""

    name: str
    object_points: np.ndarray
    image_points: np.ndarray


class BoardDetector:
    """Finds a board's points in images; stateless between calls."""

    def __init__(self, board: Board) -> None:
        self.board = board
        if board.kind == "charuco":
            self._charuco = board.charuco()
            self._detector = cv2.aruco.CharucoDetector(self._charuco)
        else:
            n = board.squares_x * board.squares_y
            grid = np.mgrid[0 : board.squares_x, 0 : board.squares_y].T.reshape(-1, 2)
            self._object = np.column_stack([grid * board.square, np.zeros(n)])

    def detect(self, image: np.ndarray, name: str = "") -> BoardView | None:
        """The board's points in ``image``, or None with fewer than :data:`MIN_VIEW_POINTS`."""
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        if self.board.kind == "charuco":
            corners, ids, _, _ = self._detector.detectBoard(gray)
            if ids is None or len(ids) < MIN_VIEW_POINTS:
                return None
            obj, img = self._charuco.matchImagePoints(list(corners), ids)
            obj = np.asarray(obj, float).reshape(-1, 3)
            img = np.asarray(img, float).reshape(-1, 2)
            # Points all on one line cannot fix a homography.
            if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(axis=0), tol=1e-9) < 2:
                return None
            return BoardView(name, obj, img)
        pattern = (self.board.squares_x, self.board.squares_y)
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        ok, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
        if not ok:
            return None
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4)
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), criteria)
        return BoardView(name, self._object.copy(), corners.reshape(-1, 2).astype(float))


def board_from_options(
    board_file: str | None = None,
    chessboard: str | None = None,
    square: float | None = None,
    charuco: str | None = None,
    marker: float | None = None,
    dictionary: str | None = None,
) -> Board:
    """The board named by command-line options: a board file, ``--chessboard COLSxROWS`` with
    ``--square``, or ChArUco parameters (``--charuco COLSxROWS`` squares, ``--square``,
    ``--marker``, ``--dictionary``; unset ones take the defaults of ``fanfive board``)."""
    if board_file is not None:
        if chessboard or charuco:
            raise InputError("--board: give a board file or --chessboard/--charuco, not both")
        return Board.load(board_file)
    if chessboard is not None:
        if square is None:
            raise InputError("--chessboard needs --square METRES (the printed square side)")
        return Board.chessboard(chessboard, square)
    default = Board()
    cols, rows = default.squares_x, default.squares_y
    if charuco is not None:
        a, sep, b = charuco.lower().partition("x")
        if not sep or not a.isdigit() or not b.isdigit():
            raise InputError(f"--charuco: expected COLSxROWS squares like 7x5, got '{charuco}'")
        cols, rows = int(a), int(b)
    sq = default.square if square is None else square
    return Board(
        "charuco",
        cols,
        rows,
        sq,
        default.marker * sq / default.square if marker is None else marker,
        default.dictionary if dictionary is None else dictionary,
    )


def write_board(board: Board, out: str | Path, dpi: float = 300.0) -> Path:
    """Write the printable image ``out`` and the board file beside it (same name, ``.toml``)."""
    out = Path(out)
    check_dpi(dpi)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"):
        raise InputError(f"--out: '{out}' must be an image file (.png)")
    spec = out.with_suffix(".toml")
    ok, encoded = cv2.imencode(out.suffix, board.image(dpi))
    if not ok:
        raise InputError(f"--out {out}: OpenCV could not encode the image")
    data = encoded.tobytes()
    with written_whole(out, "--out") as partial:
        partial.write_bytes(with_png_dpi(data, dpi) if out.suffix.lower() == ".png" else data)
    with written_whole(spec, "--out") as partial:
        board.save(partial)
    return spec
