"""Per-participant avatar copies: addresses carry the participant id, values decode to what was
sent, a leaving participant gets one Leave, every datagram is a bundle under the size limit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.capture.points import POINT_NAMES
from fanfive.control.outputs.avatar_copies import AvatarCopies, AvatarCopiesSender, avatar_address

from osc_loopback import RecordingServer, bundle_messages


def _copies(rng: np.random.Generator, ids: tuple[str, ...], bones: tuple[str, ...]) -> AvatarCopies:
    n, b, p = len(ids), len(bones), len(POINT_NAMES)
    return AvatarCopies(
        ids,
        rng.uniform(-3, 3, (n, 3)),
        Rotation.random(n, random_state=rng).as_quat(),
        bones,
        rng.uniform(-0.5, 0.5, (n, b, 3)),
        Rotation.random(n * b, random_state=rng).as_quat().reshape(n, b, 4),
        POINT_NAMES,
        rng.uniform(-3, 3, (n, p, 3)),
        Rotation.random(n * p, random_state=rng).as_quat().reshape(n, p, 4),
    )


def test_every_copy_decodes_under_its_participants_address_and_leavers_get_one_leave() -> None:
    rng = np.random.default_rng(10)
    bones = ("Hips", "Spine", "RightUpperArm", "RightLowerArm", "RightHand")
    first = _copies(rng, ("amy", "bob", "p-3"), bones)
    second = _copies(rng, ("amy", "p-3"), bones)
    with RecordingServer() as server:
        sender = AvatarCopiesSender("127.0.0.1", server.port, rate_hz=None)
        sender.send(5.0, first)
        sender.send(5.5, second)
        sender.close()
        datagrams = server.wait_for_datagrams(sender.stats.datagrams_sent)
    assert all(len(d) <= 1400 for d in datagrams)
    msgs = [m for d in datagrams for m in bundle_messages(d)]
    ends = [i for i, (a, _) in enumerate(msgs) if a == "/fanfive/avatar/T"]
    assert len(ends) == 2 and ends[-1] == len(msgs) - 1
    frame1, frame2 = msgs[: ends[0] + 1], msgs[ends[0] + 1 :]
    assert frame1[-1][1] == [pytest.approx(0.0), 3] and frame2[-1][1] == [pytest.approx(0.5), 2]
    for copies, frame in ((first, frame1), (second, frame2)):
        by_key = {(a, args[0]): np.array(args[1:]) for a, args in frame if a.endswith("/Pos")}
        assert len(by_key) == len(copies.ids) * (1 + len(bones) + len(POINT_NAMES))
        for k, pid in enumerate(copies.ids):
            base = avatar_address(pid)
            cases = [("Root/Pos", "root", copies.root_positions[k], copies.root_rotations[k])]
            cases += [
                ("Bone/Pos", b, copies.bone_positions[k, j], copies.bone_rotations[k, j])
                for j, b in enumerate(bones)
            ]
            cases += [
                ("Point/Pos", pt, copies.point_positions[k, j], copies.point_rotations[k, j])
                for j, pt in enumerate(POINT_NAMES)
            ]
            for kind, label, p, q in cases:
                got = by_key[(f"{base}/{kind}", label)]
                assert np.max(np.abs(got[:3] - p)) < 1e-6
                assert (
                    Rotation.from_quat(got[3:]).inv() * Rotation.from_quat(q)
                ).magnitude() < 1e-4
    assert [a for a, _ in frame2 if a.endswith("/Leave")] == ["/fanfive/avatar/bob/Leave"]
    assert not [a for a, _ in frame1 if a.endswith("/Leave")]


def test_ids_that_are_not_address_safe_are_percent_encoded() -> None:
    assert avatar_address("amy_1.x-y") == "/fanfive/avatar/amy_1.x-y"
    assert avatar_address("a b/c*") == "/fanfive/avatar/a%20b%2Fc%2A"


def test_shapes_and_bone_names_are_checked() -> None:
    with pytest.raises(InputError, match="root_rotations"):
        AvatarCopies(("a",), np.zeros((1, 3)), np.zeros((2, 4)))
    with pytest.raises(InputError, match="HumanBodyBones"):
        AvatarCopies(("a",), np.zeros((1, 3)), np.zeros((1, 4)), ("Tail",))
