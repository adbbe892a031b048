"""The package layout: one subpackage per stage, imports pointing downward, no cycles, and the
controller's maths free of wire formats, cameras and models."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"capture": "fanfive.capture", "pose": "fanfive.pose", "control": "fanfive.control"}
LAYER = {"fanfive.capture": 0, "fanfive.pose": 1, "fanfive.control": 2}
OPTIONAL_BACKENDS = {("fanfive.capture.sources", "fanfive.capture.synthetic")}
"""The one cycle allowed: the source registry opens the synthetic renderer's source lazily."""


def _modules() -> dict[str, Path]:
    """Every module of the three packages, by dotted name."""
    out = {}
    for folder, package in PACKAGES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join((package, *parts))] = path
    return out


def _imports(name: str, path: Path) -> set[str]:
    """The fanfive modules ``name`` imports anywhere in it (module level or in a function)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            found.add(target)
            found |= {f"{target}.{a.name}" for a in node.names}
    return {m for m in found if m.startswith("fanfive.")}


def _stage(module: str, modules: dict[str, Path]) -> str:
    """The stage a module belongs to: its package's subpackage, or the package's top level."""
    parts = module.split(".")
    if (
        len(parts) >= 3
        and ".".join(parts[:3]) in modules
        and modules[".".join(parts[:3])].name == ("__init__.py")
    ):
        return ".".join(parts[:3])
    return ".".join(parts[:2])


def _stage_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        here = _stage(name, modules)
        for target in _imports(name, path):
            if target not in modules or target.startswith("fanfive.fixtures"):
                continue
            there = _stage(target, modules)
            if there != here and (here, there) not in OPTIONAL_BACKENDS:
                graph.setdefault(here, set()).add(there)
    return graph


@pytest.mark.slow
def test_imports_point_downward_control_pose_capture() -> None:
    upward = [
        (a, b)
        for a, targets in _stage_graph().items()
        for b in targets
        if LAYER[".".join(b.split(".")[:2])] > LAYER[".".join(a.split(".")[:2])]
    ]
    assert not upward


def test_no_import_cycle_between_subpackages() -> None:
    graph = _stage_graph()
    done: set[str] = set()
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        if node in path:
            cycles.append([*path[path.index(node) :], node])
            return
        if node in done:
            return
        for nxt in sorted(graph.get(node, ())):
            visit(nxt, [*path, node])
        done.add(node)

    for node in sorted(graph):
        visit(node, [])
    assert not cycles


def test_the_cycle_check_sees_a_cycle() -> None:
    """The graph is read from real imports: the registry's optional backend edge is there."""
    modules = _modules()
    registry = _imports("fanfive.capture.sources.base", modules["fanfive.capture.sources.base"])
    assert any(m.startswith("fanfive.capture.synthetic") for m in registry)
    assert "fanfive.capture.sources" in _stage_graph()["fanfive.capture.synthetic"]


@pytest.mark.parametrize("folder", ["pose", "control"])
def test_no_module_at_the_top_of_pose_or_control(folder: str) -> None:
    top = sorted(p.name for p in (ROOT / folder).glob("*.py"))
    assert top == (["__init__.py", "__main__.py"] if folder == "control" else ["__init__.py"])


def test_every_subpackage_says_what_it_takes_and_gives() -> None:
    for name, path in _modules().items():
        if path.name == "__init__.py":
            doc = ast.get_docstring(ast.parse(path.read_text()))
            assert doc and doc.startswith(name), name


def _loaded_after(statement: str, names: tuple[str, ...]) -> list[str]:
    code = f"import sys\n{statement}\nprint(' '.join(n for n in {names!r} if n in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


@pytest.mark.slow
def test_the_controller_loads_no_wire_format_camera_or_model_library() -> None:
    controller = sorted(
        n
        for n in _modules()
        if n.startswith("fanfive.control.controller.") or n.endswith("controller")
    )
    statement = "\n".join(f"import {n}" for n in controller)
    assert _loaded_after(statement, ("pythonosc", "cv2", "onnxruntime", "depthai")) == []
    # The check itself: the outputs do load python-osc.
    assert _loaded_after("import fanfive.control.outputs.vmc", ("pythonosc",)) == ["pythonosc"]


@pytest.mark.slow
def test_capture_errors_load_no_opencv() -> None:
    assert _loaded_after("import fanfive.capture.errors", ("cv2",)) == []
    assert _loaded_after("import fanfive.capture.camera_model", ("cv2",)) == ["cv2"]
