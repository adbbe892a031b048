"""The points file and the six-point data types."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np
import pytest

from fanfive.capture.errors import InputError
from fanfive.capture.points import (
    POINT_NAMES,
    POINTS_COLUMNS,
    PointsTrack,
    SixPoints,
    read_points_csv,
    write_points_csv,
)


def _track(n: int = 5) -> PointsTrack:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(n, 6, 3))
    q = rng.normal(size=(n, 6, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    c = rng.uniform(0.2, 1.0, size=(n, 6))
    p[2, 4] = np.nan
    q[2, 4] = np.nan
    c[2, 4] = 0.0
    return PointsTrack(np.linspace(0, 0.4, n), p, q, c)


def test_columns_follow_the_six_point_order():
    assert POINTS_COLUMNS[0] == "t"
    assert POINTS_COLUMNS[1:9] == tuple(
        f"head_{f}" for f in ("x", "y", "z", "qx", "qy", "qz", "qw", "conf")
    )
    assert POINT_NAMES == ("head", "left_hand", "right_hand", "waist", "left_foot", "right_foot")


def test_round_trip_keeps_values_and_nan(tmp_path):
    track = _track()
    write_points_csv(tmp_path / "p.csv", track)
    back = read_points_csv(tmp_path / "p.csv")
    np.testing.assert_allclose(back.t, track.t)
    np.testing.assert_allclose(back.positions, track.positions, rtol=1e-8, equal_nan=True)
    np.testing.assert_allclose(back.rotations, track.rotations, rtol=1e-8, equal_nan=True)
    assert np.isnan(back.positions[2, 4]).all() and back.confidence[2, 4] == 0
    assert "nan" in (tmp_path / "p.csv").read_text()


def test_missing_column_is_named(tmp_path):
    write_points_csv(tmp_path / "p.csv", _track())
    lines = (tmp_path / "p.csv").read_text().splitlines()
    cols = lines[0].split(",")
    drop = cols.index("right_hand_qw")
    rows = [",".join(v for i, v in enumerate(line.split(",")) if i != drop) for line in lines]
    (tmp_path / "bad.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match="missing column 'right_hand_qw'") as err:
        read_points_csv(tmp_path / "bad.csv")
    assert "\n" not in str(err.value)


def test_malformed_value_names_line(tmp_path):
    write_points_csv(tmp_path / "p.csv", _track())
    text = (tmp_path / "p.csv").read_text().splitlines()
    text[3] = text[3].replace(text[3].split(",")[2], "abc", 1)
    (tmp_path / "bad.csv").write_text("\n".join(text))
    with pytest.raises(InputError, match=r"bad.csv:4: head_y is not a number: 'abc'"):
        read_points_csv(tmp_path / "bad.csv")


def test_unseen_point_must_have_zero_confidence():
    p = np.zeros((6, 3))
    p[1] = np.nan
    with pytest.raises(InputError, match="confidence 0"):
        SixPoints(0.0, p, np.full((6, 4), np.nan), np.ones(6))
    s = SixPoints.unseen(1.5)
    assert np.isnan(s.positions).all() and (s.confidence == 0).all()


def test_shapes_are_checked():
    with pytest.raises(InputError, match="positions"):
        SixPoints(0.0, np.zeros((5, 3)), np.zeros((6, 4)), np.zeros(6))
    with pytest.raises(InputError, match="decrease"):
        PointsTrack(
            np.array([1.0, 0.0]), np.zeros((2, 6, 3)), np.zeros((2, 6, 4)), np.zeros((2, 6))
        )


def _error(make: Callable[[], object]) -> str:
    try:
        make()
    except InputError as exc:
        return str(exc).split(":", 1)[1]
    return ""


def test_a_sample_is_checked_as_a_track_of_it_is() -> None:
    # SixPoints checks its six points in plain floats, PointsTrack in numpy: the same rule.
    rng = np.random.default_rng(3)
    q = np.full((6, 4), np.nan)
    refused = 0
    for _ in range(300):
        p = rng.normal(size=(6, 3))
        p[rng.random((6, 3)) < 0.1] = rng.choice([np.nan, np.inf, -np.inf])
        c = rng.choice(
            [0.0, 0.4, 1.0, 1.5, -0.1, np.nan, np.inf], 6, p=[0.3, 0.2, 0.2] + [0.075] * 4
        )
        one = _error(partial(SixPoints, 0.0, p, q, c))
        assert one == _error(partial(PointsTrack, [0.0], p[None], q[None], c[None]))
        refused += one != ""
    assert 0 < refused < 300


def test_file_errors_name_the_line_and_column_not_internal_classes(tmp_path):
    write_points_csv(tmp_path / "p.csv", _track())
    lines = (tmp_path / "p.csv").read_text().splitlines()
    backwards = [lines[0], lines[1], lines[3], lines[2], *lines[4:]]
    (tmp_path / "back.csv").write_text("\n".join(backwards) + "\n")
    with pytest.raises(InputError, match=r"back.csv:4: t goes backwards") as err:
        read_points_csv(tmp_path / "back.csv")
    assert "PointsTrack" not in str(err.value)
    cols = lines[0].split(",")
    row = lines[2].split(",")
    row[cols.index("left_foot_x")] = "nan"
    row[cols.index("left_foot_conf")] = "0.5"
    (tmp_path / "nan.csv").write_text("\n".join([lines[0], lines[1], ",".join(row)]) + "\n")
    with pytest.raises(
        InputError, match=r"nan.csv:3: left_foot has no position but left_foot_conf"
    ):
        read_points_csv(tmp_path / "nan.csv")
