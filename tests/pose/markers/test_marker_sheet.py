"""The printable marker sheet, checked by tools that are not fanfive's: poppler rasterises and
reads the PDF, OpenCV finds the markers on the raster, and the black squares are measured from
its pixels here; then the page is placed in a camera's view and tracked with the markers.toml
written beside it."""

from __future__ import annotations

import math
import shutil
import struct
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
import tomllib
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.control.commands.cli import main
from fanfive.pose.markers.detection import MarkerTracker
from fanfive.pose.markers.marker_set import MarkerSet

RASTER_DPI = 300
SIZE_TOLERANCE = 0.005
"""The issue's bound: each black square within 0.5 % of its stated side."""
PAPER_POINTS = {"a4": (595.276, 841.89), "letter": (612.0, 792.0)}
"""Page sizes in PostScript points as pdfinfo states them (ISO 216 A4, ANSI Letter)."""

needs_poppler = pytest.mark.skipif(
    shutil.which("pdftoppm") is None or shutil.which("pdfinfo") is None,
    reason="poppler-utils (pdftoppm, pdfinfo, pdftotext) not installed: apt-get install "
    "poppler-utils",
)


def _run_poppler(*args: str) -> str:
    """A poppler tool's output; any complaint on stderr (a malformed PDF) fails the test."""
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    return done.stdout


def _read_grey(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert image is not None, path
    return image


def _pdftoppm(pdf: Path, dpi: int = RASTER_DPI) -> list[np.ndarray]:
    """Every page of ``pdf`` as poppler renders it, grey, ``dpi`` pixels per inch."""
    prefix = pdf.with_name(pdf.stem + "-raster")
    _run_poppler("pdftoppm", "-r", str(dpi), "-gray", str(pdf), str(prefix))
    names = sorted(
        pdf.parent.glob(prefix.name + "-*.pgm"), key=lambda p: int(p.stem.rsplit("-")[-1])
    )
    return [_read_grey(p) for p in names]


def _markers_file(path: Path) -> dict[int, tuple[str, float]]:
    """id -> (dictionary, stated side in metres), read from the TOML file with tomllib."""
    data = tomllib.loads(path.read_text())
    return {int(m["id"]): (data["dictionary"], float(m["size"])) for m in data["marker"]}


def _find(page: np.ndarray, dictionary: str) -> dict[int, np.ndarray]:
    """OpenCV's own detector on the raster: id -> (4, 2) corners, pixels."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    corners, ids, _ = cv2.aruco.ArucoDetector(d).detectMarkers(page)
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


def _black_square_px(page: np.ndarray, corners: np.ndarray, cells: int) -> tuple[float, float]:
    """Width and height in pixels of the black square around ``corners``, from ink coverage:
    along each pixel row through the middle of the top border cell the ink (1 - grey/255)
    summed across the square is its width, edge pixels counting by the part they cover; the
    same down the columns of the left border cell gives its height."""
    x0, y0 = corners.min(axis=0)
    x1, y1 = corners.max(axis=0)
    cell = (x1 - x0) / cells
    ink = 1.0 - page.astype(float) / 255.0
    pad = 6
    rows = np.arange(math.ceil(y0 + 0.25 * cell), math.floor(y0 + 0.75 * cell))
    cols = np.arange(math.ceil(x0 + 0.25 * cell), math.floor(x0 + 0.75 * cell))
    width = ink[rows][:, round(x0) - pad : round(x1) + pad].sum(axis=1).mean()
    height = ink[:, cols][round(y0) - pad : round(y1) + pad].sum(axis=0).mean()
    return float(width), float(height)


def _measured_errors(
    pages: list[np.ndarray], stated: dict[int, tuple[str, float]], dpi: float
) -> dict[int, float]:
    """id -> worst relative error of the measured black square's width and height."""
    dictionary = next(iter(stated.values()))[0]
    cells = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)).markerSize + 2
    errors: dict[int, float] = {}
    for page in pages:
        for marker_id, corners in _find(page, dictionary).items():
            assert marker_id not in errors, f"id {marker_id} printed twice"
            side_m = stated[marker_id][1]
            w, h = _black_square_px(page, corners, cells)
            measured_m = np.array([w, h]) * 0.0254 / dpi
            errors[marker_id] = float(np.max(np.abs(measured_m / side_m - 1.0)))
    return errors


@pytest.fixture
def mixed_set(tmp_path: Path) -> Path:
    """A set with sizes 6-9 cm and a dictionary other than the default."""
    path = tmp_path / "mine.toml"
    lines = ['dictionary = "DICT_5X5_100"']
    for k, (marker_id, size) in enumerate(
        zip([7, 11, 13, 17, 19, 23], [0.09, 0.06, 0.06, 0.08, 0.07, 0.07], strict=True)
    ):
        point = ["head", "left_hand", "right_hand", "waist", "left_foot", "right_foot"][k]
        lines += ["[[marker]]", f"id = {marker_id}", f'point = "{point}"', f"size = {size}"]
    path.write_text("\n".join(lines) + "\n")
    return path


@needs_poppler
@pytest.mark.slow
@pytest.mark.parametrize("paper", ["a4", "letter"])
def test_printed_black_squares_measure_their_stated_size_within_half_a_percent(
    tmp_path: Path, paper: str, mixed_set: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, extra in (("default", []), ("mixed", ["--markers", str(mixed_set)])):
        pdf = tmp_path / name / "markers.pdf"
        assert main(["markers", "--out", str(pdf), "--paper", paper, *extra]) == 0
        stated = _markers_file(pdf.with_suffix(".toml"))
        info = _run_poppler("pdfinfo", str(pdf))
        w_pt, h_pt = PAPER_POINTS[paper]
        assert f"Page size:       {w_pt:g} x {h_pt:g} pts" in info
        errors = _measured_errors(_pdftoppm(pdf), stated, RASTER_DPI)
        assert sorted(errors) == sorted(stated), "every marker found once, with its id"
        worst = max(errors.values())
        print(f"{paper} {name}: worst black-square error {worst * 100:.3f} %")
        assert worst <= SIZE_TOLERANCE


@needs_poppler
def test_each_marker_is_labelled_with_where_to_wear_it_and_which_way_up(tmp_path: Path) -> None:
    pdf = tmp_path / "markers.pdf"
    assert main(["markers", "--out", str(pdf), "--paper", "letter"]) == 0
    text = " ".join(_run_poppler("pdftotext", "-layout", str(pdf), "-").split())
    for k, (point, where) in enumerate(
        [
            ("HEAD", "forehead"),
            ("LEFT HAND", "back of the LEFT hand"),
            ("RIGHT HAND", "back of the RIGHT hand"),
            ("WAIST", "belt buckle"),
            ("LEFT FOOT", "instep of the LEFT foot"),
            ("RIGHT FOOT", "instep of the RIGHT foot"),
        ]
    ):
        assert f"{point} id {k} 100.0 mm square" in text
        assert f"wear: {where}" in text
    assert text.count("this edge up") == 6
    pages = int(_run_poppler("pdfinfo", str(pdf)).split("Pages:")[1].split()[0])
    assert text.count("150 mm ruler") == pages


def _png_pixels_per_metre(path: Path) -> float:
    """The PNG's pHYs chunk, read by walking its chunks (PNG specification, 11.3.5.3)."""
    data = path.read_bytes()
    at = 8
    while at < len(data):
        length, kind = struct.unpack(">I4s", data[at : at + 8])
        if kind == b"pHYs":
            x, y, unit = struct.unpack(">IIB", data[at + 8 : at + 17])
            assert unit == 1 and x == y
            return float(x)
        at += 12 + length
    raise AssertionError("no pHYs chunk")


@pytest.mark.slow
def test_png_pages_carry_their_dpi_and_squares_measure_true_at_it(tmp_path: Path) -> None:
    out = tmp_path / "markers.png"
    assert main(["markers", "--out", str(out), "--size", "0.07", "--dpi", "200"]) == 0
    pages = sorted(tmp_path.glob("markers-*.png"))
    assert len(pages) >= 2 and not out.exists()
    ppm = _png_pixels_per_metre(pages[0])
    assert ppm == pytest.approx(200 / 0.0254, abs=0.5)
    images = [_read_grey(p) for p in pages]
    errors = _measured_errors(images, _markers_file(tmp_path / "markers.toml"), ppm * 0.0254)
    assert sorted(errors) == list(range(6))
    print(f"PNG at 200 dpi: worst black-square error {max(errors.values()) * 100:.3f} %")
    assert max(errors.values()) <= SIZE_TOLERANCE


def _place_page(
    page: np.ndarray, camera: CameraModel, r_cp: np.ndarray, t_cp: np.ndarray
) -> np.ndarray:
    """The raster ``page`` (300 dpi) seen by ``camera`` with the paper's top-left corner at
    ``t_cp`` (camera frame, metres) and its axes (x right, y down the page) turned by ``r_cp``:
    a perspective warp of the raster over a dim background, then print and camera losses."""
    shrink = 4  # the page at 75 dpi is still finer than its image, so the warp only averages
    small = cv2.resize(page, None, fx=1 / shrink, fy=1 / shrink, interpolation=cv2.INTER_AREA)
    m_per_px = shrink * 0.0254 / RASTER_DPI
    # pixel (u, v) of ``small`` -> camera point r_cp @ (u m, v m, 0) + t_cp -> image.
    to_page = np.array([[m_per_px, 0, 0.5 * m_per_px], [0, m_per_px, 0.5 * m_per_px], [0, 0, 1]])
    plane = np.column_stack([r_cp[:, 0], r_cp[:, 1], t_cp])
    h = camera.matrix @ plane @ to_page
    w, hh = camera.image_size
    image = cv2.warpPerspective(small, h / h[2, 2], (w, hh), flags=cv2.INTER_LINEAR, borderValue=70)
    # Paper and toner as a webcam sees them: grey white, dark grey black, a little defocus
    # and sensor noise.
    seen = cv2.GaussianBlur(25.0 + image * (210.0 / 255.0), (0, 0), 0.8)
    rng = np.random.default_rng(0)
    return np.clip(seen + rng.normal(0, 2.0, image.shape), 0, 255).astype(np.uint8)


@needs_poppler
@pytest.mark.slow
def test_printed_page_in_a_camera_view_is_tracked_with_the_right_ids_and_depth(
    tmp_path: Path, mixed_set: Path
) -> None:
    pdf = tmp_path / "markers.pdf"
    assert main(["markers", "--out", str(pdf), "--markers", str(mixed_set)]) == 0
    stated = _markers_file(pdf.with_suffix(".toml"))
    camera = CameraModel.from_fov(1280, 720, math.radians(70))
    r_cp = Rotation.from_euler("yx", [25, -15], degrees=True).as_matrix()
    t_cp = np.array([-0.10, -0.14, 1.3])
    tracker = MarkerTracker(MarkerSet.load(pdf.with_suffix(".toml")))
    m_per_px = 0.0254 / RASTER_DPI
    found: list[int] = []
    errors, depth_ratios = [], []
    for page in _pdftoppm(pdf):
        on_page = _find(page, "DICT_5X5_100")
        tracked = tracker.measure(_place_page(page, camera, r_cp, t_cp), camera, 0.0)
        det = tracked.poses.detections
        assert sorted(det.ids.tolist()) == sorted(on_page)
        found += det.ids.tolist()
        # Truth: each marker's centre measured on the raster, carried through the page's pose.
        for i, marker_id in enumerate(det.ids.tolist()):
            centre_page = (on_page[marker_id].mean(axis=0) + 0.5) * m_per_px
            truth = r_cp @ np.array([*centre_page, 0.0]) + t_cp
            seen = tracked.poses.translations[i, tracked.choice[i]]
            errors.append(float(np.linalg.norm(seen - truth) / np.linalg.norm(truth)))
            depth_ratios.append(float(seen[2] / truth[2]))
    bias = float(np.median(depth_ratios)) - 1.0
    print(
        f"ids {sorted(found)}; centres within {max(errors) * 100:.2f} % of their distance, "
        f"median depth {bias * 100:+.2f} %"
    )
    assert sorted(found) == sorted(stated)
    # Each marker's own depth noise (35-50 px squares, blurred) stays within 1 %; a print or
    # a markers.toml whose sizes disagreed would move them all together, as the median shows.
    assert max(errors) < 0.01
    assert abs(bias) < SIZE_TOLERANCE


@needs_poppler
def test_poppler_says_so_when_a_pdf_is_broken(tmp_path: Path) -> None:
    """The validity check can fail: poppler reports a wrong cross-reference on stderr."""
    pdf = tmp_path / "markers.pdf"
    assert main(["markers", "--out", str(pdf), "--size", "0.06"]) == 0
    _run_poppler("pdfinfo", str(pdf))
    data = pdf.read_bytes()
    at = data.index(b" 00000 n ", data.index(b"xref\n"))
    broken = tmp_path / "broken.pdf"
    broken.write_bytes(data[: at - 3] + b"999" + data[at:])
    with pytest.raises(AssertionError):
        _run_poppler("pdfinfo", str(broken))


@needs_poppler
def test_the_measurement_sees_a_one_percent_scale_error(tmp_path: Path) -> None:
    """The size check can fail: a page rasterised 1 % larger than the measurement assumes
    measures 1 % off."""
    pdf = tmp_path / "markers.pdf"
    assert main(["markers", "--out", str(pdf), "--size", "0.06"]) == 0
    page = _pdftoppm(pdf, round(RASTER_DPI * 1.01))
    errors = _measured_errors(page, _markers_file(pdf.with_suffix(".toml")), RASTER_DPI)
    assert len(errors) == 6
    assert min(errors.values()) == pytest.approx(0.01, abs=0.001)
