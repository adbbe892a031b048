"""How right the pose model is on a real video (``fanfive model-accuracy``), against MediaPipe's
own Pose solution, through the user's path.

The video (default pose2sim's ``cam01``: a real man, 100 frames, 60 fps, 1088×1920, fetched into
the cache) is read as ``fanfive track VIDEO --method model`` reads it — its own timestamps, the
uncalibrated camera a user without a camera file gets — and tracked by fanfive's BlazePose port
(landmark model ``full``). MediaPipe 0.10.21's Pose (model complexity 1 = full, no smoothing,
tracking mode) runs on the same frames in a subprocess (:mod:`.registry_data`). Reported:

* agreement: per six point, the median pixel distance between fanfive's 2D point and
  MediaPipe's (each the midpoint of the same landmark pair), over frames where both found the
  person; how often all six are seen;
* placement: the six 3D points projected back through the camera model onto their own 2D
  points (the largest miss, pixels), at the PnP fit's depth (the largest change of camera z,
  metres); the PnP fit's own placement missed its 2D points by (median per point);
* sides: the joint hints' left and right are the performer's own in frames where every hint
  and point is seen — the man faces the camera, so his left shoulder, elbow and hip lie at
  larger world x than his right ones, each elbow nearer its own hand, each knee on its own
  hip-to-foot path (:func:`sides_agree`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fanfive.capture.points import LEFT_FOOT, LEFT_HAND, POINT_NAMES, RIGHT_FOOT, RIGHT_HAND
from fanfive.capture.sources.video import VideoFileSource
from fanfive.pose.body.joint_hints import HINT_BONES
from fanfive.pose.model.blazepose import BlazePoseModel, BlazePoseTracker, PoseLandmarks
from fanfive.pose.model.six_points import (
    SIX_LANDMARKS,
    model_observations,
    place_world_landmarks,
    six_points_2d,
)

from .registry_data import mediapipe_pose_reference, pose2sim_cam01_mp4

SIDE_CHECKS = ("shoulders", "elbows", "hips", "elbow-hand", "knee-leg")


def six_xy(image: np.ndarray) -> np.ndarray:
    """(..., 6, 2) six-point pixels from (..., 33, >=2) landmark pixels, each the midpoint of
    its landmark pair as :func:`~fanfive.pose.model.six_points.six_points_2d` pairs them."""
    idx = np.array(SIX_LANDMARKS)
    return (image[..., idx[:, 0], :2] + image[..., idx[:, 1], :2]) / 2.0


def sides_agree(hints: np.ndarray, points: np.ndarray) -> list[bool]:
    """For one frame's joint hints (8, 3) and six points (6, 3), world frame, of a person
    facing the camera: each of :data:`SIDE_CHECKS` (see the module docstring)."""
    b = HINT_BONES.index

    def d(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.linalg.norm(u - v))

    p, q = hints, points
    out = [p[b(f"Left{x}"), 0] > p[b(f"Right{x}"), 0] for x in ("UpperArm", "LowerArm", "UpperLeg")]
    le, re_ = p[b("LeftLowerArm")], p[b("RightLowerArm")]
    out.append(
        d(le, q[LEFT_HAND]) < d(le, q[RIGHT_HAND]) and d(re_, q[RIGHT_HAND]) < d(re_, q[LEFT_HAND])
    )
    lh, rh, lk, rk = (
        p[b(x)] for x in ("LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg")
    )
    ll, rl = q[LEFT_FOOT], q[RIGHT_FOOT]
    out.append(
        d(lh, lk) + d(lk, ll) < d(lh, rk) + d(rk, ll)
        and d(rh, rk) + d(rk, rl) < d(rh, lk) + d(lk, rl)
    )
    return out


MEDIAPIPE_FRAME_STEP_S = 0.033333
"""MediaPipe's Python solution stamps the frames it is given 33,333 µs apart, whatever the
video's rate. Both trackers' ROI smoothing depends on the step, so agreement is reported with
both given the video's own times (MediaPipe's graph fed them), both at that step, and the two
mismatched (what comparing against the plain Python solution would give)."""


def _tracked(
    images: list[np.ndarray], t: list[float], landmarks: str
) -> list[PoseLandmarks | None]:
    tracker = BlazePoseTracker(BlazePoseModel(landmarks))
    return [tracker(image, ti) for image, ti in zip(images, t, strict=True)]


def _agreement(tracked: list[PoseLandmarks | None], ref: np.lib.npyio.NpzFile) -> np.ndarray:
    """(frames, 6) pixel distances to MediaPipe's six points where both found the person."""
    rows = [
        np.linalg.norm(six_xy(lm.image) - six_xy(ref["image"][k]), axis=1)
        for k, lm in enumerate(tracked)
        if lm is not None and k < len(ref["found"]) and ref["found"][k]
    ]
    return np.array(rows).reshape(-1, len(SIX_LANDMARKS))


def model_accuracy(video: str | Path | None = None, landmarks: str = "full") -> str:
    """The report (see the module docstring) for ``video`` (default pose2sim's cam01)."""
    start = time.perf_counter()
    path = Path(video) if video is not None else pose2sim_cam01_mp4()
    source = VideoFileSource(path)
    cam = source.camera
    try:
        frames = [(f.t, f.image) for f in source]
    finally:
        source.close()
    images = [image for _, image in frames]
    own_t = [t for t, _ in frames]
    ref = np.load(mediapipe_pose_reference(path.stem, [path], video=True))
    ref_own_t = np.load(mediapipe_pose_reference(path.stem, [path], video=True, stamps_s=own_t))
    tracked = _tracked(images, own_t, landmarks)
    at_mediapipe_step = _tracked(
        images, [(k + 1) * MEDIAPIPE_FRAME_STEP_S for k in range(len(images))], landmarks
    )
    idx = np.array(SIX_LANDMARKS)
    all_seen, on_ray, depth_moved, fit_miss, sides = [], [], [], [], []
    for t, lm in zip(own_t, tracked, strict=True):
        if lm is None:
            all_seen.append(False)
            continue
        points, hints = model_observations(lm, cam, t)
        seen = points.confidence > 0
        all_seen.append(bool(seen.all()))
        xy, _ = six_points_2d(lm)
        on_ray.append(np.linalg.norm(cam.project(points.positions) - xy, axis=1)[seen])
        placed = place_world_landmarks(lm, cam)
        if placed is not None:
            fit_z = (placed[idx[:, 0], 2] + placed[idx[:, 1], 2]) / 2
            z = cam.world_to_camera(points.positions)[:, 2]
            depth_moved.append(np.abs(z - fit_z)[seen])
            fit_px = six_xy(cam.project(cam.camera_to_world(placed)))
            fit_miss.append(np.where(seen, np.linalg.norm(fit_px - xy, axis=1), np.nan))
        if np.all(hints.confidence > 0) and seen.all():
            sides.append(sides_agree(hints.positions, points.positions))
    lines = [f"{path.name}: {len(images)} frames (MediaPipe's reference: {len(ref['found'])}), "
             f"landmarks {landmarks}"]  # fmt: skip
    for label, run, reference in (
        ("the video's own timestamps (the user's path)", tracked, ref_own_t),
        (
            f"the Python solution's own frame step ({MEDIAPIPE_FRAME_STEP_S * 1000:.3f} ms)",
            at_mediapipe_step,
            ref,
        ),
        ("the video's own timestamps, MediaPipe at its own step (a mismatch)", tracked, ref),
    ):
        lines.append(_agreement_line(label, _agreement(run, reference)))
    lines += _placement_lines(all_seen, on_ray, depth_moved, fit_miss, sides)
    lines.append(f"({time.perf_counter() - start:.0f} s)")
    return "\n".join(lines)


def _agreement_line(label: str, agree: np.ndarray) -> str:
    if len(agree) == 0:
        return f"vs MediaPipe's own Pose at {label}: no frame where both found the person"
    per_point = np.median(agree, axis=0)
    each = ", ".join(f"{n} {v:.2f}" for n, v in zip(POINT_NAMES, per_point, strict=True))
    return (
        f"vs MediaPipe's own Pose at {label}, median px per point over {len(agree)} frames both "
        f"found: {each}"
    )


def _placement_lines(
    all_seen: list[bool],
    on_ray: list[np.ndarray],
    depth_moved: list[np.ndarray],
    fit_miss: list[np.ndarray],
    sides: list[list[bool]],
) -> list[str]:
    lines = [f"all six seen in {100 * np.mean(all_seen):.0f} % of frames"]
    if on_ray:
        rays = np.concatenate(on_ray)
        lines.append(
            f"3D points projected onto their own 2D points: largest miss {rays.max():.1e} px "
            f"over {rays.size} points; camera z moved from the PnP fit's by at most "
            f"{np.concatenate(depth_moved).max():.1e} m"
        )
    if fit_miss:
        per_point = np.nanmedian(np.array(fit_miss), axis=0)
        lines.append(
            "the PnP fit's own placement missed its 2D points by (median px) "
            + ", ".join(f"{n} {v:.1f}" for n, v in zip(POINT_NAMES, per_point, strict=True))
            + f"; {np.nanmedian(np.array(fit_miss)):.1f} overall"
        )
    if sides:
        rates = np.mean(sides, axis=0) * 100
        lines.append(
            f"joint hints on the performer's own side in {len(sides)} fully seen frames: "
            + ", ".join(f"{n} {r:.0f} %" for n, r in zip(SIDE_CHECKS, rates, strict=True))
        )
    return lines
