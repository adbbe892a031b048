"""Reading a glTF 2.0 file (``.glb``/``.vrm`` binary or ``.gltf`` JSON): its JSON, its buffers'
bytes, typed accessor arrays and every node's rest transform in the file's own frame.

Only what an avatar needs is read: accessors (dense or without a buffer view), embedded or
side-by-side buffers (``data:`` URIs or files beside a ``.gltf``) and node transforms
(``matrix`` or translation/rotation/scale). Anything malformed raises
:class:`~fanfive.capture.errors.InputError` naming the file.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError

_GLB_MAGIC = b"glTF"
_JSON_CHUNK, _BIN_CHUNK = 0x4E4F534A, 0x004E4942
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}  # fmt: skip
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


@dataclass(frozen=True)
class Gltf:
    """A glTF file read into memory.

    Attributes:
        path: where it was read from (named in every error).
        doc: the JSON document.
        buffers: each buffer's bytes.
    """

    path: Path
    doc: dict[str, Any]
    buffers: tuple[bytes, ...]

    def fail(self, why: str) -> InputError:
        return InputError(f"{self.path}: {why}")

    def list(self, key: str) -> list[Any]:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise self.fail(f"'{key}' is not a list")
        return value

    def item(self, key: str, index: Any) -> dict[str, Any]:
        items = self.list(key)
        if not isinstance(index, int) or not 0 <= index < len(items):
            raise self.fail(f"{key}[{index}] does not exist")
        item = items[index]
        if not isinstance(item, dict):
            raise self.fail(f"{key}[{index}] is not an object")
        return item

    def accessor(self, index: Any) -> np.ndarray:
        """Accessor ``index`` as an (count, width) array of its component type; normalised
        integers as floats in [0, 1] (or [-1, 1])."""
        a = self.item("accessors", index)
        try:
            dtype = np.dtype(_COMPONENTS[a["componentType"]]).newbyteorder("<")
            width, count = _WIDTH[a["type"]], int(a["count"])
        except (KeyError, TypeError, ValueError) as exc:
            raise self.fail(f"accessors[{index}]: bad componentType, type or count") from exc
        if "sparse" in a:
            raise self.fail(f"accessors[{index}]: sparse accessors are not supported")
        if "bufferView" not in a:
            return np.zeros((count, width), dtype)
        view = self.item("bufferViews", a["bufferView"])
        buffer_index = view.get("buffer")
        if not isinstance(buffer_index, int) or not 0 <= buffer_index < len(self.buffers):
            raise self.fail(f"bufferViews[{a['bufferView']}]: no such buffer")
        data = self.buffers[buffer_index]
        start = int(view.get("byteOffset", 0)) + int(a.get("byteOffset", 0))
        element = dtype.itemsize * width
        stride = int(view.get("byteStride", 0)) or element
        end = start + stride * (count - 1) + element if count else start
        if start < 0 or end > int(view.get("byteOffset", 0)) + int(view.get("byteLength", 0)):
            raise self.fail(f"accessors[{index}] runs past its buffer view")
        if end > len(data):
            raise self.fail(f"accessors[{index}] runs past its buffer")
        raw = np.frombuffer(data, np.uint8, end - start, start)
        if stride == element:
            out = raw.view(dtype).reshape(count, width)
        else:
            rows = np.lib.stride_tricks.as_strided(raw, (count, element), (stride, 1))
            out = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
        if a.get("normalized") and dtype.kind in "iu":
            return out.astype(np.float32) / float(np.iinfo(dtype.type).max)
        return out

    def parents(self) -> np.ndarray:
        """(nodes,) each node's parent index, -1 for a root."""
        nodes = self.list("nodes")
        parent = np.full(len(nodes), -1)
        for k, node in enumerate(nodes):
            for child in node.get("children", []) if isinstance(node, dict) else ():
                if not isinstance(child, int) or not 0 <= child < len(nodes) or parent[child] >= 0:
                    raise self.fail(f"nodes[{k}]: bad child {child!r}")
                parent[child] = k
        return parent

    def node_matrices(self) -> np.ndarray:
        """(nodes, 4, 4) every node's rest transform, world (the file's frame, metres)."""
        nodes = self.list("nodes")
        local = [_local_matrix(self, k, node) for k, node in enumerate(nodes)]
        parent = self.parents()
        world = np.zeros((len(nodes), 4, 4))
        order = [k for k in range(len(nodes)) if parent[k] < 0]
        for k in order:  # parents before children; the list grows as it goes
            world[k] = local[k] if parent[k] < 0 else world[parent[k]] @ local[k]
            order.extend(nodes[k].get("children", []))
        if len(order) != len(nodes):
            raise self.fail("the node hierarchy has a cycle")
        return world


def _local_matrix(gltf: Gltf, k: int, node: Any) -> np.ndarray:
    if not isinstance(node, dict):
        raise gltf.fail(f"nodes[{k}] is not an object")
    try:
        if "matrix" in node:
            m = np.array(node["matrix"], dtype=float).reshape(4, 4).T  # column-major
        else:
            m = np.eye(4)
            t = np.array(node.get("translation", (0, 0, 0)), dtype=float).reshape(3)
            q = np.array(node.get("rotation", (0, 0, 0, 1)), dtype=float).reshape(4)
            s = np.array(node.get("scale", (1, 1, 1)), dtype=float).reshape(3)
            m[:3, :3] = Rotation.from_quat(q).as_matrix() * s
            m[:3, 3] = t
    except (TypeError, ValueError) as exc:
        raise gltf.fail(f"nodes[{k}]: bad transform") from exc
    if not np.all(np.isfinite(m)):
        raise gltf.fail(f"nodes[{k}]: transform not finite")
    return m


def read_gltf(path: str | Path) -> Gltf:
    """Read ``path``: a binary glTF (GLB, as ``.glb`` and ``.vrm`` files are) or a JSON
    ``.gltf`` with its buffers."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    chunk = b""
    if data[:4] == _GLB_MAGIC:
        text, chunk = _glb_chunks(path, data)
    else:
        text = data
    try:
        doc = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a glTF file (neither GLB nor glTF JSON)") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise InputError(f"{path}: not a glTF file (no 'asset')")
    if not str(doc["asset"].get("version", "")).startswith("2"):
        raise InputError(f"{path}: glTF version {doc['asset'].get('version')!r}, not 2.0")
    buffers = []
    for k, buffer in enumerate(doc.get("buffers", [])):
        uri = buffer.get("uri") if isinstance(buffer, dict) else None
        if uri is None:
            if k != 0 or not chunk:
                raise InputError(f"{path}: buffers[{k}] has no data")
            buffers.append(chunk)
        elif uri.startswith("data:"):
            try:
                buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            except (IndexError, ValueError) as exc:
                raise InputError(f"{path}: buffers[{k}]: bad data URI") from exc
        else:
            try:
                buffers.append((path.parent / uri).read_bytes())
            except OSError as exc:
                raise InputError(f"{path}: buffers[{k}]: cannot read {uri}") from exc
    return Gltf(path, doc, tuple(buffers))


def _glb_chunks(path: Path, data: bytes) -> tuple[bytes, bytes]:
    """The JSON and (possibly empty) BIN chunks of GLB bytes."""
    if len(data) < 20:
        raise InputError(f"{path}: GLB file cut short")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != 2:
        raise InputError(f"{path}: GLB version {version}, not 2")
    text, binary, at = b"", b"", 12
    while at + 8 <= min(length, len(data)):
        size, kind = struct.unpack_from("<II", data, at)
        body = data[at + 8 : at + 8 + size]
        if len(body) != size:
            raise InputError(f"{path}: GLB chunk cut short")
        if kind == _JSON_CHUNK and not text:
            text = body
        elif kind == _BIN_CHUNK and not binary:
            binary = body
        at += 8 + size
    if not text:
        raise InputError(f"{path}: GLB file without a JSON chunk")
    return text, binary
