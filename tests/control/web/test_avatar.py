"""``--avatar``: VRM 0.x and VRM 1.0 files written by pygltflib load in fanfive's frame, and a
copy's pose moves their skinned boxes onto the copy's bones (checked by skinning the file's own
vertices with the bone poses, linear blend skinning written here), left staying left."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from humanoid_files import (
    HumanoidFile,
    boxes_on_bones,
    facing_three,
    fitted_scale,
    skinned_boxes,
    write_humanoid,
)
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.control.web.avatar.model import load_avatar
from fanfive.control.web.avatar.retarget import AvatarRig
from fanfive.pose.body.skeleton import BONE, BONE_NAMES, PARENTS, Skeleton

pytest.importorskip("pygltflib", reason="pygltflib writes the test's VRM files")

MIRROR_Z = np.array([1.0, 1.0, -1.0])
"""fanfive's world to three.js's (the viser page's) frame, written out here."""


@pytest.fixture(scope="module", params=["0", "1"], ids=["vrm0", "vrm1"])
def humanoid(request, tmp_path_factory) -> HumanoidFile:
    path = tmp_path_factory.mktemp("avatar") / f"humanoid{request.param}.vrm"
    return write_humanoid(path, request.param)


def test_a_vrm_loads_facing_fanfives_forward_with_its_left_on_the_left(humanoid):
    model = load_avatar(humanoid.path)
    assert model.kind == {"0": "VRM 0.x", "1": "VRM 1.0"}[humanoid.version]
    names = [BONE_NAMES[b] for b in model.bones]
    assert names == [n for n in BONE_NAMES if n in humanoid.humanoid]
    turn, turn_r = facing_three(humanoid)
    nodes = [humanoid.names.index(n) for n in names]
    np.testing.assert_allclose(model.rest_positions, humanoid.positions[nodes] @ turn.T, atol=1e-6)
    rest = Rotation.from_quat(np.roll(model.rest_wxyzs, -1, axis=1))
    truth = turn_r * humanoid.rotations[nodes]
    assert np.degrees((rest.inv() * truth).magnitude()).max() < 0.01
    np.testing.assert_allclose(model.vertices, humanoid.vertices @ turn.T, atol=1e-5)
    # three.js -z is fanfive's forward and x its right: the avatar's left hand at -x, nose at -z
    left, right = (model.rest_positions[names.index(f"{s}Hand")] for s in ("Left", "Right"))
    assert left[0] < -0.5 and right[0] > 0.5
    toes = [names.index(n) for n in ("LeftToes", "LeftFoot") if n in names]
    if len(toes) == 2:
        assert model.rest_positions[toes[0], 2] < model.rest_positions[toes[1], 2]


def _posed_copy() -> np.ndarray:
    """A 1.8 m performer turned 90 degrees (facing world +x), right arm raised forward, left
    elbow bent, head bowed, standing at (3, 0, 1): joints (J, 3), fanfive's world frame."""
    skeleton = Skeleton.from_height(1.8)
    body = Rotation.from_euler("y", 90, degrees=True)
    local = [Rotation.identity()] * len(BONE_NAMES)
    local[0] = body
    local[BONE["RightUpperArm"]] = Rotation.from_euler("yz", [-80, 40], degrees=True)
    local[BONE["LeftLowerArm"]] = Rotation.from_euler("y", 70, degrees=True)
    local[BONE["Neck"]] = Rotation.from_euler("x", 30, degrees=True)
    local[BONE["LeftUpperLeg"]] = Rotation.from_euler("x", -30, degrees=True)
    world: list[Rotation] = []
    for j, p in enumerate(PARENTS):
        world.append(local[j] if p < 0 else world[p] * local[j])
    quats = np.array([r.as_quat() for r in world])
    root = skeleton.rest_positions()[0] + np.array([3.0, 0.0, 1.0])
    return skeleton.forward_kinematics(root, quats)


def test_a_copys_pose_puts_every_box_of_the_avatar_on_the_copys_bone(humanoid):
    model = load_avatar(humanoid.path)
    copy = _posed_copy()
    rig = AvatarRig(model, copy)
    positions, wxyzs = (a[0] for a in rig.pose(copy[None]))
    names = [BONE_NAMES[b] for b in model.bones]
    three = copy * MIRROR_Z
    np.testing.assert_allclose(positions, three[model.bones], atol=1e-9)
    targets = {n: three[BONE[n]] for n in names}
    scale = fitted_scale(humanoid, targets)
    assert rig.scale == pytest.approx(scale, rel=1e-9)
    posed = skinned_boxes(humanoid, names, positions, wxyzs, scale)
    assert boxes_on_bones(humanoid, posed, targets, scale)[0] >= 12
    # riders follow their humanoid parent; left stays left
    hand = three[BONE["LeftHand"]]
    assert np.linalg.norm(posed["LeftIndexProximal"].mean(0) - hand) < 0.15
    assert np.linalg.norm(posed["LeftHand"].mean(0) - hand) < np.linalg.norm(
        posed["LeftHand"].mean(0) - three[BONE["RightHand"]]
    )
    assert np.linalg.norm(posed["Hair"].mean(0) - three[BONE["Head"]]) < 0.25


def test_the_hips_and_chest_turn_with_the_copys_body(humanoid):
    """The copy faces world +x (three.js +x too): the avatar's rest forward (-z in three.js)
    must turn onto +x for the hips and the chest."""
    model = load_avatar(humanoid.path)
    copy = _posed_copy()
    _, wxyzs = (a[0] for a in AvatarRig(model, copy).pose(copy[None]))
    names = [BONE_NAMES[b] for b in model.bones]
    for name in ("Hips", "UpperChest" if "UpperChest" in names else "Chest"):
        b = names.index(name)
        rest = Rotation.from_quat(np.roll(model.rest_wxyzs[b], -1))
        turn = Rotation.from_quat(np.roll(wxyzs[b], -1)) * rest.inv()
        forward = turn.apply([0.0, 0.0, -1.0])
        assert forward[0] > 0.98, (name, forward)


@pytest.mark.parametrize(
    "damage, why",
    [
        ("text", "not a glTF file"),
        ("no_map", "no humanoid bone map"),
        ("no_left_hand", "the humanoid bone map has no LeftHand"),
    ],
)
def test_a_bad_avatar_file_is_one_line_naming_it(tmp_path, damage, why):
    import pygltflib

    path = tmp_path / "bad.vrm"
    if damage == "text":
        path.write_text("hello")
    else:
        write_humanoid(path, "1")
        doc = pygltflib.GLTF2().load_binary(str(path))
        if damage == "no_map":
            doc.extensions = {}
            for node in doc.nodes:
                node.name = f"bone{id(node)}"
        else:
            del doc.extensions["VRMC_vrm"]["humanoid"]["humanBones"]["leftHand"]
        doc.save_binary(str(path))
    with pytest.raises(InputError, match=why) as error:
        load_avatar(path)
    assert str(error.value).startswith(f"{path}: ") and "\n" not in str(error.value)


@pytest.mark.slow
def test_fanfive_live_with_a_bad_avatar_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "me.vrm"
    bad.write_bytes(b"glTF\x02\x00\x00\x00")
    done = subprocess.run(
        [sys.executable, "-m", "fanfive.control", "live", "synthetic:seconds=2",
         "--web", "127.0.0.1:18097", "--avatar", str(bad)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if not line.startswith("INFO")]
    assert errors == [f"fanfive live: error: {bad}: GLB file cut short"], errors


def test_a_humanoid_gltf_names_its_bones_after_unity(tmp_path):
    """A plain GLB: no VRM extension, nodes named after HumanBodyBones; faces +z like VRM 1.0."""
    import pygltflib

    path = tmp_path / "plain.glb"
    truth = write_humanoid(path, "1")
    doc = pygltflib.GLTF2().load_binary(str(path))
    doc.extensions, doc.extensionsUsed = {}, []
    doc.save_binary(str(path))
    model = load_avatar(Path(path))
    assert model.kind == "glTF"
    assert [BONE_NAMES[b] for b in model.bones] == [n for n in BONE_NAMES if n in truth.humanoid]
    hand = model.rest_positions[[BONE_NAMES[b] for b in model.bones].index("LeftHand")]
    assert hand[0] < 0  # turned like VRM 1.0: its left on fanfive's left


class _Bone:
    def __init__(self, log: list[int], k: int) -> None:
        self._log, self._k = log, k

    def __setattr__(self, name, value):
        if name in ("position", "wxyz"):
            self._log.append(self._k)
        object.__setattr__(self, name, value)


class _Scene:
    """Stands in for a viser scene: records which bones were sent."""

    def __init__(self) -> None:
        self.sent: list[int] = []

    def add_mesh_skinned(self, name, vertices, faces, *, bone_wxyzs, **_):
        mesh = type("Mesh", (), {})()
        mesh.bones = [_Bone(self.sent, k) for k in range(len(bone_wxyzs))]
        return mesh


def test_bones_that_hold_still_are_not_sent_again(humanoid):
    from fanfive.control.web.avatar.skinned import AvatarCopies

    avatar = AvatarCopies(load_avatar(humanoid.path))
    scene = _Scene()
    copy = avatar.draw(scene, "/avatar")
    joints = _posed_copy()[None]
    positions, wxyzs = (a[0] for a in avatar.pose(joints))
    copy.show(positions, wxyzs, (1, 2, 3))
    assert sorted(set(scene.sent)) == list(range(len(positions)))  # all, the first time
    scene.sent.clear()
    drift = positions + 0.0004  # 0.4 mm, then 0.8 mm on every axis from what was sent
    copy.show(drift, wxyzs, (1, 2, 3))
    copy.show(drift + 0.0004, wxyzs, (1, 2, 3))
    assert scene.sent == []
    moved = drift + 0.0008
    copy.show(moved, wxyzs, (1, 2, 3))
    assert sorted(set(scene.sent)) == list(range(len(positions)))  # 1.2 mm: every bone again
    scene.sent.clear()
    copy.show(moved, -wxyzs, (1, 2, 3))  # the same rotations (q and -q)
    assert scene.sent == []
    again = wxyzs.copy()
    turn = Rotation.from_rotvec([0.02, 0.0, 0.0]) * Rotation.from_quat(np.roll(wxyzs[3], -1))
    again[3] = np.roll(turn.as_quat(), 1)
    copy.show(moved, again, (1, 2, 3))  # bone 3 turned 1.1 degrees: it alone
    assert sorted(set(scene.sent)) == [3]


def test_a_bone_placed_on_its_child_turns_with_its_parent(humanoid):
    """Some exporters put a bone on its child (here the neck on the head): no direction to
    follow, so no NaN either; it turns with its parent."""
    import dataclasses

    model = load_avatar(humanoid.path)
    names = [BONE_NAMES[b] for b in model.bones]
    rest = model.rest_positions.copy()
    rest[names.index("Neck")] = rest[names.index("Head")]
    squashed = dataclasses.replace(model, rest_positions=rest)
    copy = _posed_copy()
    _, wxyzs = (a[0] for a in AvatarRig(squashed, copy).pose(copy[None]))
    assert np.all(np.isfinite(wxyzs))
    rest_q = Rotation.from_quat(np.roll(model.rest_wxyzs, -1, axis=1))
    turn = Rotation.from_quat(np.roll(wxyzs, -1, axis=1)) * rest_q.inv()
    neck, parent = (
        names.index("Neck"),
        names.index("UpperChest" if "UpperChest" in names else "Chest"),
    )
    assert (turn[neck] * turn[parent].inv()).magnitude() < 1e-9
