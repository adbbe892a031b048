"""Small skinned humanoids written as VRM 0.x and VRM 1.0 files by pygltflib (not by fanfive),
with their ground truth: a box per bone, each vertex weighted wholly to its bone's node.

The proportions are the test's own (longer arms and a shorter trunk than fanfive's skeleton), so
the avatar is not a copy of the performer. The VRM 0.x file faces -z and gives every node a
random rest rotation (as VRM 0.x exporters may); the VRM 1.0 file faces +z with identity node
rotations and has no UpperChest or Toes, as VRM 1.0 allows. Both carry non-humanoid nodes (an
armature root, hair, a finger) that must ride along with their humanoid parent.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.pose.body.skeleton import BONE, BONE_NAMES, PARENTS

_FRACTIONS = {  # the avatar's own T-pose, facing its forward, its left at -x, of height 1
    "Hips": (0, 0.53, 0), "Spine": (0, 0.58, 0.01), "Chest": (0, 0.64, 0.01),
    "UpperChest": (0, 0.71, 0), "Neck": (0, 0.81, 0), "Head": (0, 0.86, 0),
    "LeftShoulder": (-0.03, 0.79, 0), "LeftUpperArm": (-0.12, 0.80, 0),
    "LeftLowerArm": (-0.30, 0.80, 0), "LeftHand": (-0.46, 0.80, 0),
    "LeftUpperLeg": (-0.06, 0.50, 0), "LeftLowerLeg": (-0.06, 0.28, 0.01),
    "LeftFoot": (-0.06, 0.045, 0), "LeftToes": (-0.06, 0.01, 0.09),
}  # fmt: skip
_PARENT = {
    "Spine": "Hips", "Chest": "Spine", "UpperChest": "Chest", "Neck": "UpperChest",
    "Head": "Neck", "LeftShoulder": "UpperChest", "LeftUpperArm": "LeftShoulder",
    "LeftLowerArm": "LeftUpperArm", "LeftHand": "LeftLowerArm", "LeftUpperLeg": "Hips",
    "LeftLowerLeg": "LeftUpperLeg", "LeftFoot": "LeftLowerLeg", "LeftToes": "LeftFoot",
}  # fmt: skip
EXTRA = {"Hair": ("Head", (0, 0.10, 0)), "LeftIndexProximal": ("LeftHand", (-0.05, 0, 0))}
"""Non-humanoid (for fanfive) nodes: parent and offset, fractions of the height."""


def _joints(height: float) -> dict[str, np.ndarray]:
    joints = {}
    for name, xyz in _FRACTIONS.items():
        joints[name] = np.array(xyz, float) * height
        if name.startswith("Left"):
            joints[name.replace("Left", "Right")] = joints[name] * (-1, 1, 1)
    for name, (parent, offset) in EXTRA.items():
        joints[name] = joints[parent] + np.array(offset) * height
    for name in EXTRA:
        if name.startswith("Left"):
            joints[name.replace("Left", "Right")] = joints[name] * (-1, 1, 1)
    return joints


def _parent(name: str) -> str | None:
    if name in EXTRA:
        return EXTRA[name][0]
    if name.replace("Right", "Left") in EXTRA:
        return EXTRA[name.replace("Right", "Left")][0].replace("Left", "Right")
    left = _PARENT.get(name.replace("Right", "Left"))
    if left is None:
        return None
    return left.replace("Left", "Right") if name.startswith("Right") else left


@dataclass(frozen=True)
class HumanoidFile:
    """A written file and its truth, in the file's own (glTF) frame.

    Attributes:
        path: the file; version: "0" or "1".
        names: node names (node k is names[k]; node 0 is the armature root).
        humanoid: the fanfive bones the humanoid map names.
        positions: (nodes, 3) rest position of every node; rotations: (nodes,) world rest
            rotations.
        vertices: (V, 3) every box's vertices at rest; owner: (V,) the node each is weighted to.
        height: metres.
    """

    path: Path
    version: str
    names: tuple[str, ...]
    humanoid: tuple[str, ...]
    positions: np.ndarray
    rotations: Rotation
    vertices: np.ndarray
    owner: np.ndarray
    height: float


def _box(a: np.ndarray, b: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    d = b - a
    if np.linalg.norm(d) < 1e-6:
        d = np.array([0.0, r, 0.0])
        b = a + d
    d = d / np.linalg.norm(d)
    u = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    corners = [(p, su, sv) for p in (a, b) for su in (-1, 1) for sv in (-1, 1)]
    vertices = np.array([p + r * (su * u + sv * v) for p, su, sv in corners])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    return vertices, faces


def write_humanoid(path: Path, version: str, height: float = 1.5, seed: int = 3) -> HumanoidFile:
    """Write a VRM ``version`` ("0" or "1") humanoid of ``height`` metres to ``path``."""
    import pygltflib as g

    joints = _joints(height)
    if version == "1":
        for name in ("UpperChest", "LeftToes", "RightToes"):
            del joints[name]
    names = ["Armature", *joints]
    parent_of = {}
    for name in joints:
        p = _parent(name)
        while p is not None and p not in joints:
            p = _parent(p)
        parent_of[name] = p or "Armature"
    # the file's frame: VRM 0.x faces -z (its left at -x), VRM 1.0 faces +z (its left at +x)
    flip = np.array([1.0, 1.0, -1.0]) if version == "0" else np.array([-1.0, 1.0, 1.0])
    positions = np.array([np.zeros(3), *(joints[n] * flip for n in joints)])
    rng = np.random.default_rng(seed)
    if version == "0":
        world_rot = Rotation.from_rotvec(rng.normal(0, 0.6, (len(names), 3)))
    else:
        world_rot = Rotation.identity(len(names))
    index = {n: k for k, n in enumerate(names)}
    nodes = []
    for k, name in enumerate(names):
        children = [index[c] for c, p in parent_of.items() if p == name]
        if k == 0:
            local_r, local_t = world_rot[0], positions[0]
        else:
            pk = index[parent_of[name]]
            local_r = world_rot[pk].inv() * world_rot[k]
            local_t = world_rot[pk].inv().apply(positions[k] - positions[pk])
        t, q = local_t.tolist(), local_r.as_quat().tolist()
        nodes.append(g.Node(name=name, children=children, translation=t, rotation=q))
    # a box per node from its head to its first child (or up a little), weighted to it
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    owner: list[int] = []
    for k, name in enumerate(names[1:], start=1):
        kids = [index[c] for c, p in parent_of.items() if p == name and c not in EXTRA]
        tip = positions[kids[0]] if kids else positions[k] + [0, 0.04 * height, 0]
        v, f = _box(positions[k], positions[k] + 0.9 * (tip - positions[k]), 0.02 * height)
        faces.append(f + sum(len(x) for x in vertices))
        vertices.append(v)
        owner += [k] * len(v)
    v = np.concatenate(vertices).astype(np.float32)
    f = np.concatenate(faces).astype(np.uint32)
    skin_joints = list(range(len(names)))
    joints_0 = np.zeros((len(v), 4), np.uint16)
    joints_0[:, 0] = owner  # skin joint index == node index
    weights_0 = np.zeros((len(v), 4), np.float32)
    weights_0[:, 0] = 1.0
    world = np.repeat(np.eye(4)[None], len(names), axis=0)
    world[:, :3, :3] = world_rot.as_matrix()
    world[:, :3, 3] = positions
    ibm = np.linalg.inv(world).transpose(0, 2, 1).astype(np.float32)  # column-major
    blobs = [v.tobytes(), f.tobytes(), joints_0.tobytes(), weights_0.tobytes(), ibm.tobytes()]
    views, at = [], 0
    for blob in blobs:
        views.append(g.BufferView(buffer=0, byteOffset=at, byteLength=len(blob)))
        at += len(blob)
    accessors = [
        g.Accessor(bufferView=0, componentType=g.FLOAT, count=len(v), type=g.VEC3,
                   min=v.min(0).tolist(), max=v.max(0).tolist()),
        g.Accessor(bufferView=1, componentType=g.UNSIGNED_INT, count=f.size, type=g.SCALAR),
        g.Accessor(bufferView=2, componentType=g.UNSIGNED_SHORT, count=len(v), type=g.VEC4),
        g.Accessor(bufferView=3, componentType=g.FLOAT, count=len(v), type=g.VEC4),
        g.Accessor(bufferView=4, componentType=g.FLOAT, count=len(names), type=g.MAT4),
    ]  # fmt: skip
    attributes = g.Attributes(POSITION=0, JOINTS_0=2, WEIGHTS_0=3)
    mesh_node = g.Node(name="Body", mesh=0, skin=0)
    extra = ("Hair", "LeftIndexProximal", "RightIndexProximal")
    humanoid = [n for n in names[1:] if n not in extra]
    vrm_name = {n: n[0].lower() + n[1:] for n in names}
    if version == "0":
        bones = [{"bone": vrm_name[n], "node": index[n]} for n in humanoid]
        bones.append({"bone": "leftIndexProximal", "node": index["LeftIndexProximal"]})
        extensions = {"VRM": {"specVersion": "0.0", "humanoid": {"humanBones": bones}}}
    else:
        map_ = {vrm_name[n]: {"node": index[n]} for n in humanoid}
        map_["leftIndexProximal"] = {"node": index["LeftIndexProximal"]}
        extensions = {"VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": map_}}}
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="fanfive tests (pygltflib)"),
        scene=0,
        scenes=[g.Scene(nodes=[0, len(names)])],
        nodes=[*nodes, mesh_node],
        meshes=[g.Mesh(primitives=[g.Primitive(attributes=attributes, indices=1)])],
        skins=[g.Skin(joints=skin_joints, inverseBindMatrices=4)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=at)],
        extensions=extensions,
        extensionsUsed=list(extensions),
    )
    doc.set_binary_blob(b"".join(blobs))
    doc.save_binary(str(path))
    return HumanoidFile(
        path, version, tuple(names), tuple(humanoid), positions, world_rot, v.astype(float),
        np.array(owner), height,
    )  # fmt: skip


def facing_three(h: HumanoidFile) -> tuple[np.ndarray, Rotation]:
    """The file's frame to three.js's with the avatar facing -z (fanfive's forward there):
    VRM 0.x faces -z already, VRM 1.0 faces +z (a half turn about y)."""
    turn = np.diag([1.0, 1.0, 1.0] if h.version == "0" else [-1.0, 1.0, -1.0])
    return turn, Rotation.from_matrix(turn)


def humanoid_parent(name: str) -> str:
    """The humanoid bone a node rides with: itself, or an extra node's parent."""
    left = name.replace("Right", "Left")
    if left not in EXTRA:
        return name
    parent = EXTRA[left][0]
    return parent.replace("Left", "Right") if name.startswith("Right") else parent


HEIGHT_CHAIN = ("LeftFoot", "LeftLowerLeg", "LeftUpperLeg", "Hips", "Spine", "Chest",
                "UpperChest", "Neck", "Head")  # fmt: skip


def fitted_scale(h: HumanoidFile, targets: dict[str, np.ndarray]) -> float:
    """The size the avatar should be drawn at: the copy's floor-to-head chain (``targets``, its
    joints by bone name) over the avatar's, through the bones the avatar has."""
    chain = [n for n in HEIGHT_CHAIN if n in h.humanoid]
    rest = {n: h.positions[h.names.index(n)] for n in chain}

    def length(joints: dict[str, np.ndarray]) -> float:
        return float(sum(np.linalg.norm(joints[b] - joints[a]) for a, b in pairwise(chain)))

    return length(targets) / length(rest)


def skinned_boxes(
    h: HumanoidFile, names: list[str], positions: np.ndarray, wxyzs: np.ndarray, scale: float
) -> dict[str, np.ndarray]:
    """Every node's box skinned (linear blend skinning, each vertex wholly its node's) with
    the bone poses ``positions`` (B, 3) and ``wxyzs`` (B, 4) of the bones ``names``, three.js
    frame, the avatar scaled by ``scale``: node name -> (8, 3)."""
    turn, turn_r = facing_three(h)
    posed = {}
    for node, name in enumerate(h.names):
        bone = humanoid_parent(name)
        if bone not in names:
            continue
        b = names.index(bone)
        rest = turn_r * h.rotations[node]
        turned = Rotation.from_quat(np.roll(wxyzs[b], -1)) * rest.inv()
        head = h.positions[h.names.index(bone)] @ turn.T
        v = h.vertices[h.owner == node] @ turn.T
        posed[name] = positions[b] + turned.apply(scale * (v - head))
    return posed


def boxes_on_bones(
    h: HumanoidFile, posed: dict[str, np.ndarray], targets: dict[str, np.ndarray], scale: float
) -> tuple[int, float]:
    """Assert that each posed bone box lies along the copy's bone, from ``targets[bone]`` (the
    copy's joint, three.js frame) toward its next joint; the number of bones checked and the
    largest distance, metres, of a box corner from the copy's bone beyond the box's own half
    diagonal. The hips and chest are left out (they turn as frames, their boxes along the
    avatar's own spine)."""
    checked, worst = 0, -np.inf
    for name, box in posed.items():
        j = BONE.get(name)
        if j is None or name in ("Hips", "UpperChest", "Chest"):
            continue
        children = [c for c, p in enumerate(PARENTS) if p == j and BONE_NAMES[c] in targets]
        child = next((BONE_NAMES[c] for c in children if "Shoulder" not in BONE_NAMES[c]), None)
        if child is None:
            continue
        a, b = targets[name], targets[child]
        axis = (b - a) / np.linalg.norm(b - a)
        along = (box - a) @ axis
        off = np.linalg.norm(box - a - along[:, None] * axis, axis=1)
        radius = 0.02 * h.height * scale * np.sqrt(2)  # the box's half diagonal
        assert off.max() < radius + 0.005, (name, off.max(), radius)
        assert along.min() > -0.005 and along.max() > 0.5 * np.linalg.norm(b - a), name
        checked += 1
        worst = max(worst, float(off.max() - radius))
    return checked, worst
