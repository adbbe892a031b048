"""BlazePose landmarks to fanfive's six points and joint hints, in the room.

2D: head = midpoint of the ears (7, 8; the head's centre, which the nose is ~10 cm in front of),
left_hand = left wrist (15), right_hand = right wrist (16), waist = midpoint of the hips
(23, 24), left_foot = left ankle (27), right_foot = right ankle (28). BlazePose's left and right
are the subject's own, as fanfive's are. Confidence is the landmark's visibility (the smaller of
a pair's); below :data:`MIN_VISIBILITY` a point is not seen (NaN, confidence 0). The joint
hints (shoulders, elbows, hips, knees: :mod:`~fanfive.pose.model.joint_hints`) are single
landmarks placed the same way.

3D: each point (and hint) lies on its own image ray, the ray through its 2D pixel, at a depth
(the OpenCV camera frame's z, metres) from one of two sources:

1. without a depth frame, the metric fit: the model's world landmarks (metres, hip-centred,
   camera-aligned axes) placed in the camera frame by PnP against the image landmarks with the
   camera's intrinsics; a point's depth is its placed landmark's z (a pair's: the mean);
2. with a depth frame, the measured depth at the point's pixel (robust to holes and to the
   background behind an edge); where depth has nothing, the fit's depth is kept.

The fit alone puts a point where the rigid world-landmark shape lands, off its own ray (on
pose2sim's real cam01 video with the uncalibrated camera guess: 13–41 px median per point,
17 px overall), because the shape never matches the person exactly; the 2D landmarks are the
model's accurate output (about 1 px from MediaPipe's own), so only the depth is taken from the
fit and the point moves across its ray: its z is the fit's, its reprojection is its 2D landmark
(within the lens model's inversion, a few thousandths of a pixel). The camera frame goes to the
world only through :meth:`CameraModel.camera_to_world`. Rotations are unknown (NaN).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.frame import Frame
from fanfive.capture.points import N_POINTS, SixPoints

from .blazepose import BlazePoseModel, BlazePoseTracker, PoseLandmarks
from .joint_hints import HINT_LANDMARKS, JointHints

SIX_LANDMARKS: tuple[tuple[int, int], ...] = (
    (7, 8),
    (15, 15),
    (16, 16),
    (23, 24),
    (27, 27),
    (28, 28),
)
"""BlazePose landmark pair averaged for each of the six points (a repeated index is one point)."""
HINT_PAIRS: tuple[tuple[int, int], ...] = tuple((i, i) for i in HINT_LANDMARKS)
_BOTH = SIX_LANDMARKS + HINT_PAIRS  # one placement per frame gives the six points and the hints
MIN_VISIBILITY = 0.5
"""Visibility below which a point is not seen (MediaPipe's drawing utilities use 0.5 too)."""
MIN_PNP_POINTS = 6
DEPTH_WINDOW_PX = 5
"""Half-side of the square window of depth pixels read around a point's pixel."""
FOREGROUND_BAND_M = 0.10
"""Depths this far behind the window's near surface count as background (an edge)."""
_NEAR_PERCENTILE = 10.0  # the near surface, robust to a few flying pixels in front


def _sides(pairs: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray]:
    first, second = zip(*pairs, strict=True)
    return np.array(first), np.array(second)


def landmark_pixels(
    lm: PoseLandmarks, pairs: tuple[tuple[int, int], ...]
) -> tuple[np.ndarray, np.ndarray]:
    """(K, 2) pixel positions and (K,) confidences of ``pairs`` of landmark indices (a pair's
    midpoint and smaller visibility; a repeated index is one landmark); NaN and 0 where not
    seen."""
    first, second = _sides(pairs)
    xy = (lm.image[first, :2] + lm.image[second, :2]) / 2.0
    conf = np.minimum(lm.visibility[first], lm.visibility[second])
    seen = conf >= MIN_VISIBILITY
    xy[~seen] = np.nan
    return xy, np.where(seen, conf, 0.0)


def six_points_2d(lm: PoseLandmarks) -> tuple[np.ndarray, np.ndarray]:
    """(6, 2) pixel positions and (6,) confidences; NaN and 0 where not seen."""
    return landmark_pixels(lm, SIX_LANDMARKS)


def place_world_landmarks(lm: PoseLandmarks, camera: CameraModel) -> np.ndarray | None:
    """(33, 3) landmarks in the OpenCV camera frame, metres: the world landmarks moved by the
    rigid transform that best fits the visible image landmarks (PnP, OpenCV's SQPnP: a global
    optimum without an initial guess, in about 20 µs). None when fewer than
    :data:`MIN_PNP_POINTS` landmarks are visible or PnP fails."""
    use = lm.visibility >= MIN_VISIBILITY
    if int(use.sum()) < MIN_PNP_POINTS:
        return None
    ok, rvec, tvec = cv2.solvePnP(
        lm.world[use], lm.image[use, :2], camera.matrix, camera.distortion, flags=cv2.SOLVEPNP_SQPNP
    )
    shift = tvec.reshape(3)
    if not ok or not math.isfinite(shift.sum()) or shift[2] <= 0:
        return None
    return lm.world @ cv2.Rodrigues(rvec)[0].T + shift


def fitted_depth(placed: np.ndarray, landmarks: tuple[tuple[int, int], ...]) -> np.ndarray:
    """(K,) camera-frame depth z in metres of each of ``landmarks`` (pairs of landmark indices,
    averaged; a repeated index is one landmark) in the fit's (33, 3) ``placed`` landmarks."""
    first, second = _sides(landmarks)
    return (placed[first, 2] + placed[second, 2]) / 2.0


def depth_at(depth: np.ndarray, pixels: np.ndarray, half: int = DEPTH_WINDOW_PX) -> np.ndarray:
    """(N,) depth in metres at (N, 2) ``pixels`` of an (H, W) depth image (NaN = unknown).

    Reads the (2·half+1)² window around each pixel, ignores holes (NaN, ≤ 0), keeps the near
    surface (depths within :data:`FOREGROUND_BAND_M` of the window's 10th percentile, so the
    background behind a hand's edge is dropped) and returns its median; NaN where the window
    has no depth or the pixel is NaN.
    """
    h, w = depth.shape
    px = np.asarray(pixels, dtype=float)
    out = np.full(len(px), np.nan)
    ok = np.all(np.isfinite(px), axis=1)
    if not ok.any():
        return out
    steps = np.arange(-half, half + 1)
    cols = np.rint(px[ok, 0]).astype(int)[:, None] + steps
    rows = np.rint(px[ok, 1]).astype(int)[:, None] + steps
    inside = ((rows >= 0) & (rows < h))[:, :, None] & ((cols >= 0) & (cols < w))[:, None, :]
    vals = depth[np.clip(rows, 0, h - 1)[:, :, None], np.clip(cols, 0, w - 1)[:, None, :]]
    vals = np.where(inside & np.isfinite(vals) & (vals > 0), vals, np.nan).reshape(len(cols), -1)
    have = np.any(np.isfinite(vals), axis=1)
    if not have.any():
        return out
    v = vals[have]
    near = np.nanpercentile(v, _NEAR_PERCENTILE, axis=1)
    fore = np.where(v <= near[:, None] + FOREGROUND_BAND_M, v, np.nan)
    res = np.full(len(cols), np.nan)
    res[have] = np.nanmedian(fore, axis=1)
    out[np.flatnonzero(ok)] = res
    return out


_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
"""Iterate the lens model's inversion to convergence (OpenCV's default, a fixed 5 iterations,
leaves pixels of error towards the corners of a strongly distorted image)."""


def back_project(camera: CameraModel, pixels: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N, 3) OpenCV camera-frame points at depth ``z`` (N,) metres along the rays of
    ``pixels`` (N, 2), undoing lens distortion; NaN where a pixel or a depth is NaN."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    if px.size == 0:
        return np.empty((0, 3))
    n = cv2.undistortPoints(
        px, camera.matrix, camera.distortion, criteria=_UNDISTORT_CRITERIA
    ).reshape(-1, 2)
    z = np.asarray(z, dtype=float)
    return np.stack([n[:, 0] * z, n[:, 1] * z, z], axis=1)


def place_on_rays(
    lm: PoseLandmarks,
    camera: CameraModel,
    pairs: tuple[tuple[int, int], ...],
    depth: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) world positions in metres and (K,) confidences of ``pairs`` of landmarks (see
    :func:`landmark_pixels`), each on the ray of its pixel at the fit's depth or, where
    ``depth`` (an (H, W) depth frame) has one, the measured depth; NaN and 0 where not seen or
    not placed."""
    xy, conf = landmark_pixels(lm, pairs)
    placed = place_world_landmarks(lm, camera)
    z = np.full(len(pairs), np.nan) if placed is None else fitted_depth(placed, pairs)
    if depth is not None:
        measured = depth_at(depth, xy)
        z = np.where(np.isfinite(measured), measured, z)
    pos = camera.camera_to_world(back_project(camera, xy, z))  # NaN rows stay NaN
    seen = (conf > 0) & np.isfinite(pos[:, 0])
    pos[~seen] = np.nan
    return pos, np.where(seen, conf, 0.0)


def model_observations(
    lm: PoseLandmarks | None, camera: CameraModel, t: float, depth: np.ndarray | None = None
) -> tuple[SixPoints, JointHints]:
    """The six points and the joint hints (world frame, metres) of one person's landmarks at
    ``t`` seconds, from one placement."""
    if lm is None:
        return SixPoints.unseen(t), JointHints.unseen(t)
    pos, conf = place_on_rays(lm, camera, _BOTH, depth)
    six = SixPoints(t, pos[:N_POINTS], np.full((N_POINTS, 4), np.nan), conf[:N_POINTS])
    return six, JointHints(t, pos[N_POINTS:], conf[N_POINTS:])


def model_six_points(
    lm: PoseLandmarks | None, camera: CameraModel, t: float, depth: np.ndarray | None = None
) -> SixPoints:
    """The six points (world frame, metres) of one person's landmarks at ``t`` seconds."""
    return model_observations(lm, camera, t, depth)[0]


class ModelPointsTracker:
    """Frames to six points with BlazePose, tracking one person across frames.

    State: the :class:`BlazePoseTracker` (the tracked region); ``reset()`` forgets it.
    ``last`` holds the landmarks of the latest frame (None if no person), for drawing, and
    ``hints`` that frame's :class:`~fanfive.pose.model.joint_hints.JointHints` (the joints
    beyond the six points, for the IK).
    """

    def __init__(
        self,
        landmarks: str = "full",
        threads: int | None = None,
        model: BlazePoseModel | None = None,
    ) -> None:
        self.pose = BlazePoseTracker(model or BlazePoseModel(landmarks, threads))
        self.last: PoseLandmarks | None = None
        self.hints = JointHints.unseen(0.0)

    def reset(self) -> None:
        self.pose.reset()
        self.last = None
        self.hints = JointHints.unseen(0.0)

    def measure(self, frame: Frame) -> SixPoints:
        """The six points of ``frame`` (its depth used when it has one); its joint hints are
        left in :attr:`hints`."""
        self.last = self.pose(frame.image, frame.t)
        points, self.hints = model_observations(self.last, frame.camera, frame.t, frame.depth)
        return points
