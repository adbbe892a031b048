"""Marker detection, corners, poses, fusion and tracking, against rendered truth and real photos."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.capture.points import LEFT_HAND, RIGHT_HAND, read_points_csv
from fanfive.capture.sources.base import open_source
from fanfive.control.commands.cli import main
from fanfive.pose.evaluation.markers import (
    fusion_accuracy,
    marker_accuracy,
    random_marker_poses,
    render_markers,
)
from fanfive.pose.markers.detection import (
    AMBIGUITY_MARGIN_PX,
    AmbiguityResolver,
    Detections,
    MarkerDetector,
    MarkerPoses,
    MarkerTracker,
)
from fanfive.pose.markers.marker_set import MarkerSet

from data_cache import opencv_doc_file

CAMERA = CameraModel.from_fov(1280, 720, math.radians(70))


def _square(size: float) -> np.ndarray:
    h = size / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def test_default_marker_set_is_dict_4x4_ids_0_to_5_at_10_cm() -> None:
    ms = MarkerSet.default()
    assert ms.dictionary == "DICT_4X4_50"
    np.testing.assert_array_equal(ms.ids, np.arange(6))
    np.testing.assert_array_equal(ms.points, np.arange(6))
    np.testing.assert_array_equal(ms.sizes, 0.10)
    np.testing.assert_array_equal(ms.offsets, 0.0)
    np.testing.assert_array_equal(ms.lookup(np.array([5, 7, 0])), [5, -1, 0])


def test_marker_set_toml_with_several_markers_per_point(tmp_path) -> None:
    path = tmp_path / "markers.toml"
    path.write_text(
        'dictionary = "DICT_5X5_100"\nsize = 0.08\n'
        '[[marker]]\nid = 10\npoint = "waist"\noffset = [0.0, 0.0, 0.15]\n'
        '[[marker]]\nid = 11\npoint = "waist"\nrotation_deg = [0, 45, 0]\nsize = 0.06\n'
        '[[marker]]\nid = 3\npoint = "right_hand"\n'
    )
    ms = MarkerSet.load(path)
    assert ms.dictionary == "DICT_5X5_100"
    np.testing.assert_array_equal(ms.points, [3, 3, 2])
    np.testing.assert_allclose(ms.sizes, [0.08, 0.06, 0.08])
    np.testing.assert_allclose(ms.offsets[0], [0, 0, 0.15])
    np.testing.assert_allclose(
        ms.rotations[1], Rotation.from_euler("y", 45, degrees=True).as_matrix()
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[[marker]]\nid = 1\npoint = 'elbow'\n", "point"),
        ("[[marker]]\nid = 1\npoint = 'head'\n[[marker]]\nid = 1\npoint = 'waist'\n", "twice"),
        ("dictionary = 'DICT_9X9'\n[[marker]]\nid = 1\npoint = 'head'\n", "dictionary"),
        ("[[marker]]\nid = 60\npoint = 'head'\n", "0..49"),
        ("[[marker]]\nid = 1\npoint = 'head'\nsize = -0.1\n", "size"),
        ("[[marker]]\nid = 1\npoint = 'head'\noffset = [0, 1]\n", "offset"),
        ("[[marker]]\nid = 1\npoint = 'head'\ncolour = 'red'\n", "colour"),
        ("size = 0.1\n", "[[marker]]"),
        ("[[marker]\n", "TOML"),
    ],
)
def test_bad_marker_file_is_one_line_naming_the_field(tmp_path, text: str, needle: str) -> None:
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        MarkerSet.load(path)
    message = str(err.value)
    assert needle in message and "\n" not in message and str(path) in message


# OpenCV's own test (objdetect test_arucodetection.cpp, can_find_singlemarkersoriginal): the
# corners its default detector finds on this photo, rounded to whole pixels.
OPENCV_GOLD_CORNERS = {
    40: [359, 310, 404, 310, 410, 350, 362, 350],
    98: [427, 255, 469, 256, 477, 289, 434, 288],
    62: [233, 273, 190, 273, 196, 241, 237, 241],
    23: [298, 185, 334, 186, 335, 212, 297, 211],
    124: [425, 163, 430, 186, 394, 186, 390, 162],
    203: [195, 155, 230, 155, 227, 178, 190, 178],
}


def _mean_side(det: Detections) -> float:
    return float(np.linalg.norm(det.corners - np.roll(det.corners, -1, axis=1), axis=2).mean())


def test_real_photo_finds_exactly_opencvs_six_markers() -> None:
    image = cv2.imread(str(opencv_doc_file("opencv4/html/singlemarkersoriginal.jpg")))
    ids = np.arange(250)
    n = len(ids)
    eye = np.tile(np.eye(3), (n, 1, 1))
    every_id = MarkerSet("DICT_6X6_250", ids, ids % 6, np.full(n, 0.05), np.zeros((n, 3)), eye)
    found = MarkerDetector(every_id).detect(image)
    assert sorted(found.ids.tolist()) == [23, 40, 62, 98, 124, 203]
    for marker_id, corners in zip(found.ids, found.corners, strict=True):
        gold = np.reshape(OPENCV_GOLD_CORNERS[int(marker_id)], (4, 2))
        assert np.abs(corners - gold).max() < 1.5
    # The apparent size (what depth comes from) agrees with OpenCV's unbiased AprilTag-style
    # refinement, and is larger than its sub-pixel one's, which pulls corners inward.
    april = _mean_side(MarkerDetector(every_id, "apriltag").detect(image))
    subpix = _mean_side(MarkerDetector(every_id, "subpix").detect(image))
    ours = _mean_side(found)
    assert abs(ours / april - 1) < 0.003
    assert ours > subpix


def _corner_errors(refinement: str, distance: float, size: float, seed: int) -> np.ndarray:
    ms = MarkerSet.uniform("DICT_4X4_50", list(range(6)), size)
    rng = np.random.default_rng(seed)
    errors = []
    detector = MarkerDetector(ms, refinement)
    for _ in range(3):
        rots, centres = random_marker_poses(rng, CAMERA, distance, 6)
        image = render_markers(CAMERA, ms, np.arange(6), rots, centres, 1.0, 2.0, rng)
        truth = np.einsum("kij,mj->kmi", rots, _square(size)) + centres[:, None]
        px = truth @ CAMERA.matrix.T
        px = px[..., :2] / px[..., 2:]
        det = detector.detect(image)
        errors.append(np.linalg.norm(det.corners - px[det.rows], axis=2).ravel())
    return np.concatenate(errors)


@pytest.mark.slow
def test_edge_fit_corners_beat_opencv_subpix_and_match_apriltag() -> None:
    ours = np.median(_corner_errors("fanfive", 2.5, 0.10, 4))
    subpix = np.median(_corner_errors("subpix", 2.5, 0.10, 4))
    apriltag = np.median(_corner_errors("apriltag", 2.5, 0.10, 4))
    assert ours < 0.5 * subpix
    assert ours <= apriltag
    assert ours < 0.1  # pixels


@pytest.mark.slow
def test_fanfive_at_least_as_accurate_as_the_best_bare_opencv_refinement() -> None:
    rows = marker_accuracy(distances=(1.5, 3.0), sizes=(0.10,), frames=3)
    for d in (1.5, 3.0):
        cell = {r.method: r for r in rows if r.distance == d}
        best_bare = min(r.median_mm for m, r in cell.items() if m != "fanfive")
        assert cell["fanfive"].median_mm <= best_bare
        assert cell["fanfive"].detection_rate >= max(r.detection_rate for r in cell.values())


def test_multi_marker_fusion_beats_each_single_marker() -> None:
    rows = fusion_accuracy(distances=(2.5,), frames=6)
    by = {r.method: r for r in rows}
    assert by["fused"].detection_rate == 1.0
    for name in ("single left", "single front", "single right"):
        single = by[name]  # compared on the samples where this marker alone is detected
        assert single.fused_median_mm < single.median_mm
        assert single.fused_p95_mm < single.p95_mm


def test_points_are_world_positions_by_id_never_by_place_and_unseen_is_nan() -> None:
    # A pitched, yawed camera; left hand (id 1) placed at world -x, right hand (id 2) at +x,
    # as when the performer has turned round: the ids decide, not the image side.
    camera = CAMERA.with_pose(camera_pose((0.2, 1.4, -0.3), yaw=0.1, pitch=0.2))
    ms = MarkerSet.default()
    world = np.array([[-0.3, 1.0, 2.5], [0.3, 1.1, 2.4]])
    centres = camera.world_to_camera(world)
    facing = Rotation.from_euler("x", np.pi).as_matrix()
    r_cam = camera.world_from_camera[:3, :3].T @ camera_pose()[:3, :3] @ facing
    rots = np.stack([r_cam, r_cam])
    image = render_markers(camera, ms, np.array([LEFT_HAND, RIGHT_HAND]), rots, centres)
    points = MarkerTracker(ms).measure(image, camera, 0.0).points
    np.testing.assert_allclose(points.positions[[LEFT_HAND, RIGHT_HAND]], world, atol=0.02)
    unseen = [i for i in range(6) if i not in (LEFT_HAND, RIGHT_HAND)]
    assert np.all(np.isnan(points.positions[unseen])) and np.all(points.confidence[unseen] == 0)
    assert np.all(points.confidence[[LEFT_HAND, RIGHT_HAND]] > 0.5)
    # The markers face world -z; a point's world z axis points into the marker: world +z.
    z_world = Rotation.from_quat(points.rotations[LEFT_HAND]).apply([0.0, 0.0, 1.0])
    assert z_world[2] > 0.95


def _two_solutions(errors: tuple[float, float], swap: bool = False) -> MarkerPoses:
    """One marker's two IPPE solutions: identity and 40 degrees about y (swapped: reversed)."""
    det = Detections(np.array([4]), np.array([4]), np.zeros((1, 4, 2)))
    r = np.stack([np.eye(3), Rotation.from_euler("y", 40, degrees=True).as_matrix()])
    r = r[::-1] if swap else r
    t = np.tile([0.0, 0.0, 2.0], (1, 2, 1))
    return MarkerPoses(det, r[None], t, np.array([errors]), np.array([0.1]))


def test_ambiguity_keeps_the_solution_closest_to_the_last_one_until_reset() -> None:
    resolver = AmbiguityResolver()
    close = (0.1, 0.1 + 0.5 * AMBIGUITY_MARGIN_PX)
    clear = (0.1, 0.1 + 2 * AMBIGUITY_MARGIN_PX)
    assert resolver.choose(_two_solutions(close), 0.0)[0] == 0  # no history: the lower error
    # Now the lower-error solution is the 40 degree one, but the two are ambiguous: the one
    # nearer the last orientation (identity, listed second) wins.
    assert resolver.choose(_two_solutions(close, swap=True), 0.03)[0] == 1
    # A clear winner wins even against history.
    assert resolver.choose(_two_solutions(clear, swap=True), 0.06)[0] == 0
    resolver.reset()
    assert resolver.choose(_two_solutions(close, swap=True), 0.09)[0] == 0


@pytest.mark.slow
def test_track_on_a_synthetic_recording_writes_raw_and_filtered_points(tmp_path) -> None:
    spec = "synthetic:seconds=0.5,fps=12,blur=1,noise=2,distance=2.5,seed=3"
    truth = open_source(spec).truth()  # type: ignore[attr-defined]
    raw, filtered, video = tmp_path / "raw.csv", tmp_path / "f.csv", tmp_path / "a.mp4"
    assert main(["track", spec, "--out", str(raw), "--raw", "--annotated", str(video)]) == 0
    assert main(["track", spec, "--out", str(filtered)]) == 0
    for path in (raw, filtered):
        got = read_points_csv(path)
        assert len(got) == len(truth)
        seen = got.confidence > 0
        assert seen[:, :4].all()  # head, hands and waist are in view at 2.5 m
        err = np.linalg.norm(got.positions - truth.positions, axis=2)[seen]
        assert np.median(err) < 0.01
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(truth)
    capture.release()


def test_track_bad_options_exit_2_with_one_line(tmp_path, capsys) -> None:
    out = str(tmp_path / "p.csv")
    assert main(["track", "synthetic:seconds=0.1", "--out", out, "--refinement", "magic"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--refinement" in err and "\n" not in err
    assert (
        main(["track", "synthetic:seconds=0.1", "--out", out, "--markers", str(tmp_path / "x")])
        == 2
    )
    assert "marker set file not found" in capsys.readouterr().err


@pytest.mark.parametrize(
    "dictionary", ["DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_APRILTAG_36h11"]
)
def test_every_supported_dictionary_gives_accurate_points(dictionary: str) -> None:
    ms = MarkerSet.uniform(dictionary, [7, 11, 13, 17, 19, 23], 0.12)
    rng = np.random.default_rng(5)
    rots, centres = random_marker_poses(rng, CAMERA, 2.0, 6)
    image = render_markers(CAMERA, ms, np.arange(6), rots, centres, 1.0, 2.0, rng)
    points = MarkerTracker(ms).measure(image, CAMERA, 0.0).points
    assert np.all(points.confidence > 0)
    err = np.linalg.norm(points.positions - CAMERA.camera_to_world(centres), axis=1)
    assert np.median(err) < 0.005


@pytest.mark.slow
def test_turning_round_never_swaps_left_and_right_nor_reads_zero() -> None:
    with open_source("synthetic:script=turn,seconds=6,fps=3,blur=1,noise=2") as src:
        tracker = MarkerTracker()
        hands_seen = 0
        for frame in src:
            points = tracker(frame)
            truth = src.truth_at(frame.t).positions  # type: ignore[attr-defined]
            seen = points.confidence > 0
            assert not np.any(np.all(points.positions == 0.0, axis=1))
            assert np.all(np.isnan(points.positions[~seen]))
            for hand, other in ((LEFT_HAND, RIGHT_HAND), (RIGHT_HAND, LEFT_HAND)):
                if seen[hand]:
                    hands_seen += 1
                    own = np.linalg.norm(points.positions[hand] - truth[hand])
                    assert own < 0.05
                    assert own < np.linalg.norm(points.positions[hand] - truth[other])
    assert hands_seen >= 10
