"""A humanoid avatar from a VRM or glTF file: its mesh at rest, skinned to fanfive's bones.

1. The humanoid bone map: VRM 0.x ``extensions.VRM.humanoid.humanBones`` (a list of
   ``{bone, node}``), VRM 1.0 ``extensions.VRMC_vrm.humanoid.humanBones`` (``name: {node}``), or,
   in a plain glTF/GLB, nodes named exactly as Unity's ``HumanBodyBones`` (``Hips``,
   ``LeftUpperArm`` ...). VRM's names are the same in lower camel case (``leftUpperArm``).
2. The rest pose: every node's rest transform; the avatar turned to face fanfive's forward in
   three.js's frame (-z): VRM 0.x models face -z already, VRM 1.0 and plain glTF face +z (glTF's
   front) and are turned half about y. Both are right-handed like three.js, so nothing mirrors.
3. The mesh: every triangle primitive of every mesh node, skinned ones put in their rest pose
   through their joints' inverse bind matrices; each vertex's weights moved from its skin joints
   (hair, fingers, twist bones ...) onto their nearest ancestor among fanfive's bones, so those
   parts ride along with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.pose.body.skeleton import BONE_NAMES

from .gltf import Gltf, read_gltf

_LIMBS = ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")
REQUIRED_BONES: tuple[str, ...] = (
    "Hips", "Spine", "Head", *(f"{side}{part}" for side in ("Left", "Right") for part in _LIMBS)
)  # fmt: skip
"""VRM 1.0's required humanoid bones among fanfive's (VRM 0.x also requires Chest and Neck)."""
_HALF_TURN = np.diag([-1.0, 1.0, -1.0])
"""Half a turn about y: glTF's front (+z) onto three.js's -z."""
_TRIANGLES = 4


@dataclass(frozen=True)
class AvatarModel:
    """A humanoid avatar at rest, in three.js's frame facing fanfive's forward (-z there), at
    the file's own size (metres).

    Attributes:
        path: the file; kind: ``"VRM 0.x"``, ``"VRM 1.0"`` or ``"glTF"``.
        bones: (B,) indices into ``BONE_NAMES`` of the bones it has, parents first.
        rest_positions: (B, 3) each bone's head at rest; rest_wxyzs: (B, 4) its rest rotation
            (w, x, y, z), both world.
        vertices: (V, 3) float32 at rest, world; faces: (F, 3) uint32.
        skin_weights: (V, B) float32, rows summing to 1.
    """

    path: Path
    kind: str
    bones: np.ndarray
    rest_positions: np.ndarray
    rest_wxyzs: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    skin_weights: np.ndarray


def humanoid_nodes(gltf: Gltf) -> tuple[str, dict[str, int]]:
    """The file's kind and its humanoid bone map (Unity ``HumanBodyBones`` name -> node) for
    fanfive's bones; an error naming the file when there is none or a required bone is
    missing."""
    extensions = gltf.doc.get("extensions") or {}
    pairs: list[tuple[Any, Any]]
    if isinstance(extensions.get("VRMC_vrm"), dict):
        kind = "VRM 1.0"
        bones = (extensions["VRMC_vrm"].get("humanoid") or {}).get("humanBones") or {}
        if not isinstance(bones, dict):
            raise gltf.fail("VRMC_vrm.humanoid.humanBones is not an object")
        pairs = [
            (name, b.get("node") if isinstance(b, dict) else None) for name, b in bones.items()
        ]
    elif isinstance(extensions.get("VRM"), dict):
        kind = "VRM 0.x"
        bones = (extensions["VRM"].get("humanoid") or {}).get("humanBones") or []
        if not isinstance(bones, list):
            raise gltf.fail("VRM.humanoid.humanBones is not a list")
        pairs = [(b.get("bone"), b.get("node")) for b in bones if isinstance(b, dict)]
    else:
        kind = "glTF"
        nodes = enumerate(gltf.list("nodes"))
        pairs = [(n.get("name"), k) for k, n in nodes if isinstance(n, dict)]
    wanted = set(BONE_NAMES)
    found: dict[str, int] = {}
    n_nodes = len(gltf.list("nodes"))
    for name, node in pairs:
        if not isinstance(name, str) or not name:
            continue
        unity = name if kind == "glTF" else name[0].upper() + name[1:]
        if unity not in wanted:
            continue
        if not isinstance(node, int) or not 0 <= node < n_nodes:
            raise gltf.fail(f"humanoid bone {name}: node {node!r} does not exist")
        found[unity] = node
    if not found:
        raise gltf.fail(
            "no humanoid bone map (a VRM humanoid extension, or nodes named after Unity's "
            "HumanBodyBones such as Hips, Spine, Head, LeftUpperArm)"
        )
    missing = [b for b in REQUIRED_BONES if b not in found]
    if missing:
        raise gltf.fail(f"the humanoid bone map has no {', '.join(missing)}")
    return kind, found


def load_avatar(path: str | Path) -> AvatarModel:
    """The avatar in ``path`` (see the module docstring); a file that is not a glTF, has no
    humanoid bone map or no triangles raises an InputError naming it."""
    gltf = read_gltf(path)
    kind, by_name = humanoid_nodes(gltf)
    bones = np.array([k for k, name in enumerate(BONE_NAMES) if name in by_name])
    bone_nodes = [by_name[BONE_NAMES[k]] for k in bones]
    world = gltf.node_matrices()
    if kind != "VRM 0.x":
        world = _turn(world)
    owner = _nearest_bone(gltf.parents(), bone_nodes)
    vertices, faces, weights = _mesh(gltf, world, owner, len(bones))
    frames = world[bone_nodes, :3, :3]
    frames = frames / np.linalg.norm(frames, axis=1, keepdims=True)  # drop node scale
    xyzw = Rotation.from_matrix(frames).as_quat()
    return AvatarModel(
        Path(path),
        kind,
        bones,
        world[bone_nodes, :3, 3].copy(),
        np.roll(xyzw, 1, axis=1),
        vertices.astype(np.float32),
        faces.astype(np.uint32),
        weights.astype(np.float32),
    )


def _turn(world: np.ndarray) -> np.ndarray:
    turned = world.copy()
    turned[:, :3, :] = _HALF_TURN @ world[:, :3, :]
    return turned


def _nearest_bone(parent: np.ndarray, bone_nodes: list[int]) -> np.ndarray:
    """(nodes,) for every node the index (into the avatar's bones) of itself or its nearest
    ancestor among them; nodes above the hips (an armature's root) go with the hips (0)."""
    index = {node: b for b, node in enumerate(bone_nodes)}
    owner = np.zeros(len(parent), dtype=int)
    for k in range(len(parent)):
        j = k
        while j >= 0 and j not in index:
            j = int(parent[j])
        owner[k] = index.get(j, 0)
    return owner


def _mesh(
    gltf: Gltf, world: np.ndarray, owner: np.ndarray, n_bones: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every triangle of the file at rest: vertices (V, 3) world, faces (F, 3), weights (V, B)."""
    parts_v, parts_f, parts_w = [], [], []
    count = 0
    for k, node in enumerate(gltf.list("nodes")):
        if "mesh" not in node:
            continue
        skin = gltf.item("skins", node["skin"]) if "skin" in node else None
        for p, prim in enumerate(gltf.item("meshes", node["mesh"]).get("primitives", [])):
            if prim.get("mode", _TRIANGLES) != _TRIANGLES:
                continue
            attributes = prim.get("attributes", {})
            if "POSITION" not in attributes:
                raise gltf.fail(f"meshes[{node['mesh']}].primitives[{p}] has no POSITION")
            v = gltf.accessor(attributes["POSITION"]).astype(float)
            if v.shape[1] != 3:
                raise gltf.fail(f"meshes[{node['mesh']}].primitives[{p}]: POSITION is not VEC3")
            flat = (
                gltf.accessor(prim["indices"]).astype(np.int64).reshape(-1)
                if "indices" in prim
                else np.arange(len(v))
            )
            f = flat[: len(flat) // 3 * 3].reshape(-1, 3)
            if len(f) and (f.min() < 0 or f.max() >= len(v)):
                raise gltf.fail(f"meshes[{node['mesh']}].primitives[{p}]: index out of range")
            w = np.zeros((len(v), n_bones))
            homogeneous = np.concatenate([v, np.ones((len(v), 1))], axis=1)
            if skin is not None and "JOINTS_0" in attributes and "WEIGHTS_0" in attributes:
                rest, w = _skinned(gltf, skin, attributes, world, owner, homogeneous, n_bones)
            else:
                rest = homogeneous @ world[k].T
                w[:, owner[k]] = 1.0
            parts_v.append(rest[:, :3])
            parts_f.append(f + count)
            parts_w.append(w)
            count += len(v)
    if not parts_f or not sum(len(f) for f in parts_f):
        raise gltf.fail("no triangles to draw")
    return np.concatenate(parts_v), np.concatenate(parts_f), np.concatenate(parts_w)


def _skinned(
    gltf: Gltf,
    skin: dict[str, Any],
    attributes: dict[str, Any],
    world: np.ndarray,
    owner: np.ndarray,
    homogeneous: np.ndarray,
    n_bones: int,
) -> tuple[np.ndarray, np.ndarray]:
    """A skinned primitive's rest vertices (V, 4) and its weights on fanfive's bones (V, B)."""
    joint_nodes = np.asarray(skin.get("joints", []), dtype=int)
    if not len(joint_nodes) or joint_nodes.min() < 0 or joint_nodes.max() >= len(world):
        raise gltf.fail("a skin's joints are not nodes")
    if "inverseBindMatrices" in skin:
        ibm = gltf.accessor(skin["inverseBindMatrices"]).astype(float)
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
        if len(ibm) != len(joint_nodes):
            raise gltf.fail("a skin's inverseBindMatrices do not match its joints")
    else:
        ibm = np.broadcast_to(np.eye(4), (len(joint_nodes), 4, 4))
    joints = gltf.accessor(attributes["JOINTS_0"]).astype(int)
    weights = gltf.accessor(attributes["WEIGHTS_0"]).astype(float)
    if joints.shape != (len(homogeneous), 4) or weights.shape != joints.shape:
        raise gltf.fail("a primitive's JOINTS_0/WEIGHTS_0 do not match its POSITION")
    if joints.min() < 0 or joints.max() >= len(joint_nodes):
        raise gltf.fail("a primitive's JOINTS_0 names a joint its skin does not have")
    skinning = world[joint_nodes] @ ibm  # (J, 4, 4): bind space to the rest pose
    total = np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    weights = weights / total
    rest = np.einsum("vk,vkij,vj->vi", weights, skinning[joints], homogeneous)
    w = np.zeros((len(homogeneous), n_bones))
    rows = np.repeat(np.arange(len(homogeneous)), 4)
    np.add.at(w, (rows, owner[joint_nodes[joints]].reshape(-1)), weights.reshape(-1))
    return rest, w
