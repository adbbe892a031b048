"""Run MediaPipe's own Pose solution and save its landmarks: the reference for fanfive's port.

Run by :func:`.registry_data.mediapipe_pose_reference` in a subprocess whose ``PYTHONPATH`` holds
MediaPipe 0.10.21. Saves ``found`` (N,) bool, ``image`` (N, 33, 3) x, y in pixels and z,
``visibility`` (N, 33), ``world`` (N, 33, 3) metres; NaN where no pose was found.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import cv2
import numpy as np


def _frames(paths: list[str], video: bool) -> Iterator[np.ndarray]:
    if not video:
        for p in paths:
            img = cv2.imread(p, cv2.IMREAD_COLOR)
            if img is None:
                raise SystemExit(f"{p}: not an image")
            yield img
        return
    cap = cv2.VideoCapture(paths[0])
    while True:
        ok, img = cap.read()
        if not ok:
            break
        yield img
    cap.release()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--video", action="store_true")
    ap.add_argument("inputs", nargs="+")
    args = ap.parse_args()
    import mediapipe as mp

    pose = mp.solutions.pose.Pose(
        static_image_mode=not args.video,
        model_complexity=1,
        smooth_landmarks=False,
        enable_segmentation=False,
    )
    found, image, vis, world = [], [], [], []
    for bgr in _frames(args.inputs, args.video):
        h, w = bgr.shape[:2]
        res = pose.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        if res.pose_landmarks is None:
            found.append(False)
            image.append(np.full((33, 3), np.nan))
            vis.append(np.full(33, np.nan))
            world.append(np.full((33, 3), np.nan))
            continue
        lm = res.pose_landmarks.landmark
        found.append(True)
        image.append(np.array([[p.x * w, p.y * h, p.z * w] for p in lm]))
        vis.append(np.array([p.visibility for p in lm]))
        world.append(np.array([[p.x, p.y, p.z] for p in res.pose_world_landmarks.landmark]))
    np.savez(
        args.out,
        found=np.array(found),
        image=np.array(image, dtype=float),
        visibility=np.array(vis, dtype=float),
        world=np.array(world, dtype=float),
    )


if __name__ == "__main__":
    main()
