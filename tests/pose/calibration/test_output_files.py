"""Result files of board, calibrate and calibrate-world: folders made, reasons named before any
work, the board printable at its true size with its whole caption."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.control.commands.cli import main
from fanfive.pose.calibration.board import Board


def _one_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for needle in needles:
        assert needle in err[0], err[0]
    return err[0]


def _png_chunks(data: bytes) -> dict[bytes, bytes]:
    """Every chunk of a PNG by type, each checked against its CRC (an independent reader)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, at = {}, 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at : at + 4])
        kind, body = data[at + 4 : at + 8], data[at + 8 : at + 8 + length]
        (crc,) = struct.unpack(">I", data[at + 8 + length : at + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        chunks[kind] = body
        at += 12 + length
    return chunks


def test_board_goes_into_a_new_folder_with_its_dpi_and_whole_caption(tmp_path, capsys) -> None:
    out = tmp_path / "new" / "deeper" / "board.png"
    assert main(["board", "--out", str(out), "--dpi", "200"]) == 0
    assert (out.parent / "board.toml").is_file()
    ppm_x, ppm_y, unit = struct.unpack(">IIB", _png_chunks(out.read_bytes())[b"pHYs"])
    assert unit == 1 and ppm_x == ppm_y == round(200 / 0.0254)
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    margin = round(0.01 * 200 / 0.0254)
    # Nothing but white in the right and bottom margins: the caption is not cut off.
    assert image[:, -margin + 2 :].min() == 255
    assert image[-4:, :].min() == 255
    # ... and there is a caption under the board.
    board_h = Board().squares_y * round(Board().square * 200 / 0.0254)
    assert image[margin + board_h + 5 :, :].min() == 0
    assert not list(out.parent.glob(".*partial*"))


def test_board_caption_fits_a_narrow_board(tmp_path) -> None:
    out = tmp_path / "narrow.png"
    assert main(["board", "--out", str(out), "--charuco", "3x5", "--square", "0.02",
                 "--marker", "0.015"]) == 0  # fmt: skip
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    margin = round(0.01 * 300 / 0.0254)
    assert image[:, -margin + 2 :].min() == 255


def test_board_into_an_impossible_place_says_why(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["board", "--out", str(blocker / "board.png")]) == 2
    _one_error(capsys, "--out", str(blocker), "is a file, not a folder")


def test_calibrate_checks_its_output_before_any_work(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # The source does not exist either: the --out check must come first.
    argv = ["calibrate", str(tmp_path / "no-such-video.mp4"), "--out", str(blocker / "c.yaml")]
    assert main(argv) == 2
    _one_error(capsys, "--out", "is a file, not a folder")


def test_calibrate_world_writes_into_a_new_folder(tmp_path, capsys) -> None:
    camera = tmp_path / "camera.yaml"
    CameraModel.from_fov(1280, 720, np.radians(70)).save(camera)
    out = tmp_path / "new" / "placed.yaml"
    argv = ["calibrate-world", "--camera", str(camera), "--height", "1.4", "--pitch", "10"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "pitch 10.0 deg down" in capsys.readouterr().out
    placed = CameraModel.load(out)
    assert np.isclose(placed.world_from_camera[1, 3], 1.4)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main([*argv, "--out", str(blocker / "c.yaml")]) == 2
    _one_error(capsys, "--out", "is a file, not a folder")


def test_calibrate_world_does_not_warn_of_the_pose_it_is_computing(
    tmp_path, caplog, monkeypatch
) -> None:
    from fanfive.capture import camera_model

    monkeypatch.setattr(camera_model, "_warned_default_pose", False)  # warned once a process
    camera = tmp_path / "intrinsics.yaml"
    CameraModel.from_fov(1280, 720, np.radians(70)).save(camera)
    text = camera.read_text()
    camera.write_text(text[: text.index("world_from_camera")])  # intrinsics only
    with caplog.at_level("WARNING"):
        argv = ["calibrate-world", "--camera", str(camera), "--height", "1.2"]
        assert main([*argv, "--out", str(tmp_path / "placed.yaml")]) == 0
    assert "world_from_camera" not in caplog.text
    with caplog.at_level("WARNING"):
        CameraModel.load(camera)  # other commands still say what they assume
    assert "no world_from_camera" in caplog.text
