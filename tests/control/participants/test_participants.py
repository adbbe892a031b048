"""Participant table and participants file."""

from __future__ import annotations

import numpy as np
import pytest

from fanfive.capture.errors import InputError
from fanfive.control.participants.file import (
    PARTICIPANT_COLUMNS,
    read_participants_csv,
    write_participants_csv,
)
from fanfive.control.participants.table import ParticipantsSample, ParticipantTable


def _sample(t: float, ids: tuple[str, ...], seed: int = 0) -> ParticipantsSample:
    rng = np.random.default_rng(seed)
    return ParticipantsSample(
        t, ids, rng.normal(size=(len(ids), 3)), rng.normal(size=(len(ids), 3))
    )


# ---- table -----------------------------------------------------------------------------------


def test_table_rows_close_up_on_leave_and_joiners_append() -> None:
    table = ParticipantTable()
    change = table.sync(("a", "b", "c"))
    assert change is not None and change.joined == ("a", "b", "c")
    change = table.sync(("c", "d", "a"))
    assert change is not None
    assert change.keep.tolist() == [True, False, True]
    assert change.joined == ("d",)
    assert table.ids == ("a", "c", "d")
    # order maps rows to sample positions: row 0 is "a" at sample index 2.
    assert change.order.tolist() == [2, 0, 1]
    data = np.array([[10.0], [20.0], [30.0]])  # in sample order c, d, a
    assert table.in_row_order(data).ravel().tolist() == [30.0, 10.0, 20.0]
    assert table.rows(["d", "a"]).tolist() == [2, 0]


def test_table_same_ids_is_the_fast_path() -> None:
    table = ParticipantTable()
    ids = ("x", "y")
    table.sync(ids)
    assert table.sync(ids) is None
    assert table.sync(("x", "y")) is None
    assert table.order is None


def test_table_bounds_and_duplicates_are_input_errors() -> None:
    table = ParticipantTable(capacity=2)
    with pytest.raises(InputError, match="capacity"):
        table.sync(("a", "b", "c"))
    with pytest.raises(InputError, match="twice"):
        table.sync(("a", "a"))
    with pytest.raises(InputError, match="not present"):
        table.rows(["zz"])


# ---- participants file -----------------------------------------------------------------------


def test_participants_file_round_trip_and_leaves(tmp_path) -> None:
    samples = [_sample(0.0, ("a", "b"), 1), _sample(0.5, ("b", "a"), 2), _sample(1.0, ("a",), 3)]
    path = tmp_path / "p.csv"
    write_participants_csv(path, samples)
    rec = read_participants_csv(path)
    assert rec.ids == ("a", "b")
    assert len(rec.samples) == 3
    for got, want in zip(rec.samples, samples, strict=True):
        assert got.ids == want.ids
        np.testing.assert_allclose(got.head, want.head, rtol=1e-8)
        np.testing.assert_allclose(got.right_hand, want.right_hand, rtol=1e-8)
    assert rec.sample(-0.1).ids == ()
    assert rec.sample(0.7).ids == ("b", "a")
    assert rec.sample(0.7).t == 0.7
    assert rec.sample(5.0).ids == ("a",)  # "b" has left


HEADER = ",".join(PARTICIPANT_COLUMNS)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("t,participant,head_x\n", "missing column 'head_y'"),
        (HEADER + "\n0,a,1,2,x,4,5,6\n", ":2: head_z is not a number"),
        (HEADER + "\n0,a,1,2,3,4,nan,6\n", ":2: right_hand_y must be finite"),
        (HEADER + "\n0, ,1,2,3,4,5,6\n", ":2: participant id is empty"),
        (HEADER + "\n0,a,1,2,3,4,5,6\n0,a,1,2,3,4,5,6\n", ":3: participant 'a' twice"),
        (HEADER + "\n0,a,1,2\n", ":2: 4 fields"),
        ("", "empty participants file"),
    ],
)
def test_participants_file_errors_are_one_line(tmp_path, body: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(InputError) as err:
        read_participants_csv(path)
    text = str(err.value)
    assert message in text and str(path) in text and "\n" not in text


def test_participants_file_missing(tmp_path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_participants_csv(tmp_path / "none.csv")


def test_participants_file_in_any_row_order_reads_as_sorted(tmp_path) -> None:
    """Grouped by participant (each one's rows together) is as valid as grouped by time."""
    rows = [f"{t},{pid},{k},1.6,{t},{k},1.2,{t}" for pid, k in (("a", 1), ("b", 2)) for t in (0, 1)]
    by_participant, by_time = tmp_path / "p.csv", tmp_path / "t.csv"
    by_participant.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    by_time.write_text(HEADER + "\n" + "\n".join(rows[i] for i in (0, 2, 1, 3)) + "\n")
    a, b = read_participants_csv(by_participant), read_participants_csv(by_time)
    assert [s.t for s in a.samples] == [0.0, 1.0]
    for sa, sb in zip(a.samples, b.samples, strict=True):
        assert sa.ids == sb.ids == ("a", "b")
        np.testing.assert_array_equal(sa.head, sb.head)
        np.testing.assert_array_equal(sa.right_hand, sb.right_hand)


def test_participants_file_interaction_column(tmp_path) -> None:
    """The optional ``interaction`` column: read per sample (empty: the default), written back;
    an unknown kind is one line naming the file and line."""
    from fanfive.control.participants.file import read_participants_csv, write_participants_csv
    from fanfive.control.participants.table import INTERACTION_KINDS

    path = tmp_path / "participants.csv"
    path.write_text(
        "t,participant,head_x,head_y,head_z,right_hand_x,right_hand_y,right_hand_z,interaction\n"
        "0.0,a,0,1.6,3,0.2,1.2,2.8,handshake\n"
        "0.0,b,1,1.6,3,1.2,1.2,2.8,\n"
        "0.5,a,0,1.6,3,0.2,1.2,2.8,head_pat\n"
    )
    rec = read_participants_csv(path)
    kinds = [list(s.interaction) for s in rec.samples]
    assert kinds == [
        [INTERACTION_KINDS.index("handshake"), -1],
        [INTERACTION_KINDS.index("head_pat")],
    ]
    assert list(rec.sample(0.7).interaction) == [INTERACTION_KINDS.index("head_pat")]
    again = tmp_path / "again.csv"
    write_participants_csv(again, rec.samples)
    assert [list(s.interaction) for s in read_participants_csv(again).samples] == kinds
    plain = tmp_path / "plain.csv"
    write_participants_csv(plain, [ParticipantsSample(0.0, ("a",), [[0, 1.6, 3]], [[0, 1.2, 2.8]])])
    assert "interaction" not in plain.read_text().splitlines()[0]
    assert read_participants_csv(plain).samples[0].interaction is None
    path.write_text(path.read_text().replace("head_pat", "hug"))
    with pytest.raises(InputError, match=r"participants.csv:4: interaction 'hug': expected one of"):
        read_participants_csv(path)
