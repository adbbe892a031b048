"""``fanfive live --web --avatar``: a VRM 0.x and a VRM 1.0 file written by pygltflib load, and
in a real browser tab the skinned avatar follows the tab's copy.

What the tab was sent is read from its websocket frames: the skinned mesh (the file's own
vertices, at a uniform scale) and the bone poses. Checked against what the show recorded
(``avatars.csv``: the copy's root and right hand) and against the file's own geometry skinned
here (each bone's box lies along the copy's bone); the screenshot has the avatar's pixels
where the copy stands."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from browser import (
    dismiss_notices,
    launch,
    live_show,
    page_url,
    recorded_frames,
    require_browser,
    screenshot_dir,
    until,
)
from humanoid_files import boxes_on_bones, facing_three, fitted_scale, skinned_boxes, write_humanoid

from fanfive.control.web.wire import decode
from fanfive.pose.body.skeleton import BONE_NAMES

pytestmark = pytest.mark.slow
pytest.importorskip("pygltflib", reason="pygltflib writes the test's VRM files")

SOURCE = "synthetic:seconds=400,fps=20,size=640x360,script=session,mjpeg=85"
MIRROR_Z = np.array([1.0, 1.0, -1.0])
"""fanfive's world to three.js's (the page's) frame, written out here."""


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("participant") == "web-0"]


def _avatar_on_the_wire(frames: list[bytes]) -> tuple[dict[str, np.ndarray], dict[int, list]]:
    """The skinned mesh's arrays (vertices, bone_positions, bone_wxyzs) and the latest pose of
    every bone: bone index -> [position, wxyz]."""
    mesh: dict[str, np.ndarray] = {}
    bones: dict[int, list] = {}
    for raw in frames:
        window = decode(raw)
        for m in window.messages:
            kind = m.get("type")
            if kind == "SkinnedMeshMessage" and m.get("name") == "/avatar":
                for key, dtype, width in (("vertices", "<f4", 3), ("bone_positions", "<f4", 3),
                                          ("bone_wxyzs", "<f4", 4)):  # fmt: skip
                    buffer = window.buffers[m["props"][key]["__binary_index"]]
                    mesh[key] = np.frombuffer(buffer, dtype).reshape(-1, width).astype(float)
            elif kind == "SetBonePositionMessage" and m.get("name") == "/avatar":
                bones.setdefault(m["bone_index"], [None, None])[0] = np.array(m["position"])
            elif kind == "SetBoneOrientationMessage" and m.get("name") == "/avatar":
                bones.setdefault(m["bone_index"], [None, None])[1] = np.array(m["wxyz"])
    return mesh, bones


@pytest.mark.parametrize("version", ["0", "1"], ids=["vrm0", "vrm1"])
def test_the_avatar_loads_and_follows_the_tabs_copy(version, tmp_path):
    require_browser()
    from playwright.sync_api import sync_playwright

    avatar = write_humanoid(tmp_path / f"me{version}.vrm", version)
    rec = tmp_path / "rec"
    names = [n for n in BONE_NAMES if n in avatar.humanoid]
    with live_show(SOURCE, rec, "--seconds", "300", "--avatar", str(avatar.path)) as (_, lines):
        with sync_playwright() as playwright:
            browser = launch(playwright)
            page = browser.new_page(viewport={"width": 640, "height": 720})
            frames = recorded_frames(page)
            page.goto(page_url(lines))
            dismiss_notices(page)
            until(page, lambda: _rows(rec / "avatars.csv"), "the tab's copy in avatars.csv")

            def posed() -> bool:
                mesh, bones = _avatar_on_the_wire(frames)
                return bool(mesh) and len(bones) == len(names)

            until(page, posed, "the avatar and every bone's pose on the wire")
            page.wait_for_timeout(3000)  # drawn
            shot = screenshot_dir(tmp_path) / f"participant_avatar_vrm{version}.png"
            page.screenshot(path=str(shot), timeout=120_000)
            mesh, bones = _avatar_on_the_wire(frames)
            browser.close()
    copy = _rows(rec / "avatars.csv")
    positions = np.array([bones[b][0] for b in range(len(names))])
    wxyzs = np.array([bones[b][1] for b in range(len(names))])
    # the bones stand on the copy: the hips over its root, the right hand at its right hand
    recent = copy[-60:]  # the last 3 s at 20 fps: the pose sent last is one of these frames
    roots = np.array([[float(r[k]) for k in ("root_x", "root_y", "root_z")] for r in recent])
    hands = np.array([[float(r[f"right_hand_{a}"]) for a in "xyz"] for r in recent])
    hips = positions[names.index("Hips")]
    hips_off = np.min(np.hypot(*(roots * MIRROR_Z - hips)[:, [0, 2]].T))
    assert hips_off < 0.05
    hand = positions[names.index("RightHand")]
    hand_off = np.min(np.linalg.norm(hands * MIRROR_Z - hand, axis=1))
    assert hand_off < 0.02
    # the mesh is the file's own, turned to face fanfive's forward, scaled to the copy's size
    targets = dict(zip(names, positions, strict=True))
    scale = fitted_scale(avatar, targets)
    turn, _ = facing_three(avatar)
    # (bones that moved under 1 mm are not sent again, so this scale is good to about a mm)
    np.testing.assert_allclose(mesh["vertices"], scale * avatar.vertices @ turn.T, atol=2e-3)
    # every bone points where the copy's bone points (the file's boxes skinned here)
    boxes = skinned_boxes(avatar, names, positions, wxyzs, scale)
    checked, worst = boxes_on_bones(avatar, boxes, targets, scale)
    assert checked >= 12
    # the screenshot: the avatar's lit orange in the middle of the view
    import cv2

    image = cv2.imread(str(shot))[:, :, ::-1].astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    orange = (r > g + 20) & (g > b + 10)
    assert orange.sum() > 2000, orange.sum()
    assert 160 < np.nonzero(orange)[1].mean() < 480
    print(
        f"figures measured (VRM {version}): hips bone {100 * hips_off:.2f} cm (horizontal) from "
        f"the copy's root, right-hand bone {1000 * hand_off:.2f} mm from the copy's right hand "
        f"(nearest of the last 3 s of avatars.csv); {checked} bones' boxes along the copy's bones, "
        f"worst corner {1000 * worst:+.3f} mm past the box; scale {scale:.3f}; "
        f"{int(orange.sum())} avatar pixels"
    )
