"""Run MediaPipe's own Pose solution and save its landmarks: the reference for fanfive's port.

Run by :func:`.registry_data.mediapipe_pose_reference` in a subprocess whose ``PYTHONPATH`` holds
MediaPipe 0.10.21. With ``--stamps FILE`` (one time in microseconds per line, one per frame)
each frame is given to MediaPipe's graph at that time instead of the Python solution's own
33,333 µs steps (its ``SolutionBase`` adds 33,333 µs to ``_simulated_timestamp`` before each
frame: the time is set to the frame's own one step before). Saves ``found`` (N,) bool,
``image`` (N, 33, 3) x, y in pixels and z, ``visibility`` (N, 33), ``world`` (N, 33, 3)
metres; NaN where no pose was found.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import cv2
import numpy as np

_SOLUTION_STEP_US = 33333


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
    ap.add_argument("--stamps", help="file of frame times, microseconds, one per line")
    ap.add_argument("inputs", nargs="+")
    args = ap.parse_args()
    import mediapipe as mp

    pose = mp.solutions.pose.Pose(
        static_image_mode=not args.video,
        model_complexity=1,
        smooth_landmarks=False,
        enable_segmentation=False,
    )
    stamps = None
    if args.stamps is not None:
        with open(args.stamps) as f:
            stamps = [int(line) for line in f if line.strip()]
    found, image, vis, world = [], [], [], []
    for k, bgr in enumerate(_frames(args.inputs, args.video)):
        h, w = bgr.shape[:2]
        if stamps is not None:
            pose._simulated_timestamp = stamps[k] - _SOLUTION_STEP_US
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
