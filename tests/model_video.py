"""The BlazePose model and a real video tracked by it once per test session (shared by the pose
model's tests): pose2sim's cam01, a real man, 100 frames."""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

from fanfive.pose.model.blazepose import BlazePoseModel, BlazePoseTracker, PoseLandmarks

from data_cache import pose2sim_cam01_mp4

SIMULATED_DT = 0.033333  # MediaPipe's Python solution stamps frames 33333 µs apart


@cache
def model() -> BlazePoseModel:
    return BlazePoseModel("full")


@cache
def video_frames() -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(pose2sim_cam01_mp4()))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    return frames


@cache
def tracked_video() -> list[PoseLandmarks | None]:
    tracker = BlazePoseTracker(model())
    return [tracker(img, (i + 1) * SIMULATED_DT) for i, img in enumerate(video_frames())]
