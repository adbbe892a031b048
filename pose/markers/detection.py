"""Six body points from printed square markers: detection, sub-pixel corners, pose, fusion.

Pipeline for one frame (every step but :class:`AmbiguityResolver` is a function of that frame):

1. :class:`MarkerDetector` finds the markers of a
   :class:`~fanfive.pose.markers.marker_set.MarkerSet` with OpenCV's ``ArucoDetector`` and refines
   their corners (fanfive's edge fits by default,
   :mod:`fanfive.pose.markers.corner_refinement`; OpenCV's own refinements on request).
2. :func:`marker_poses` solves each marker's pose in the OpenCV camera frame with
   ``SOLVEPNP_IPPE_SQUARE`` and keeps both solutions of the planar ambiguity with their
   reprojection errors.
3. :class:`AmbiguityResolver` picks one solution per marker: the lower reprojection error
   when it is clearly lower, otherwise the one closer to that marker's previous orientation.
4. :func:`fuse_points` turns every marker into its body point (through the marker's rigid
   offset), fuses several markers of one point (weights from reprojection error, apparent size
   and viewing angle) and converts to the world frame only through
   :class:`~fanfive.capture.camera_model.CameraModel`. A point without a marker this frame is
   NaN with confidence 0.

:class:`MarkerTracker` chains the four for a stream of frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.points import N_POINTS, SixPoints

from .blur_pose import edge_weights, refine_on_edges, reprojection_rms
from .corner_refinement import refine_edges
from .marker_set import MarkerSet

REFINEMENTS: dict[str, int] = {
    "fanfive": cv2.aruco.CORNER_REFINE_NONE,
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}
"""Corner refinements by name: ``fanfive`` is ours (edge line fits); the others are
OpenCV's ``CORNER_REFINE_*`` alone."""

AMBIGUITY_MARGIN_PX = 0.5
"""Two IPPE solutions whose RMS reprojection errors differ by less than this are ambiguous."""
ERROR_FLOOR_PX = 0.1
"""Added to a marker's reprojection error in its fusion weight (no marker is perfect)."""
WEIGHTED_STEPS = 3
"""Gauss-Newton steps of the weighted joint refinement of a point seen by several markers."""
CONFIDENCE_SCALE_PX = 2.0
"""Point confidence is exp(-error / this), with error the fused RMS reprojection error."""


@dataclass(frozen=True)
class Detections:
    """Markers of the set found in one image.

    Attributes:
        ids: (K,) marker ids.
        rows: (K,) row of each marker in the marker set.
        corners: (K, 4, 2) corners in pixels, ArUco order (clockwise from the marker's
            top-left in the image).
        blur: (K, 4) blur of edge i (corner i to i + 1), standard deviation across the edge
            in pixels; NaN where not measured (OpenCV's refinements).
    """

    ids: np.ndarray
    rows: np.ndarray
    corners: np.ndarray
    blur: np.ndarray | None = None

    def edge_blur(self) -> np.ndarray:
        """(K, 4) :attr:`blur`, NaN throughout when it was not measured."""
        return np.full((len(self), 4), np.nan) if self.blur is None else self.blur

    def __len__(self) -> int:
        return int(self.ids.size)


class MarkerDetector:
    """Finds a marker set's markers in an image; stateless between calls."""

    def __init__(
        self, marker_set: MarkerSet, refinement: str = "fanfive", encoding_gamma: float = 1.0
    ) -> None:
        if refinement not in REFINEMENTS:
            raise InputError(
                f"--refinement: unknown corner refinement '{refinement}' "
                f"(choose from {', '.join(REFINEMENTS)})"
            )
        self.marker_set = marker_set
        self.refinement = refinement
        if not (math.isfinite(encoding_gamma) and 0.2 <= encoding_gamma <= 5.0):
            raise InputError(f"--encoding-gamma: must be 0.2..5, got {encoding_gamma}")
        self.encoding_gamma = encoding_gamma
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = REFINEMENTS[refinement]
        dictionary = marker_set.cv_dictionary
        self._cells = int(dictionary.markerSize) + 2 * int(params.markerBorderBits)
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)

    def detect(self, image: np.ndarray) -> Detections:
        """Markers of the set in ``image`` ((H, W, 3) BGR or (H, W) grey uint8)."""
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return Detections(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 4, 2)))
        ids = ids.ravel().astype(int)
        c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
        rows = self.marker_set.lookup(ids)
        keep = rows >= 0
        ids, rows, c = ids[keep], rows[keep], c[keep]
        blur = np.full((len(ids), 4), np.nan)
        if self.refinement == "fanfive" and len(ids):
            c, blur = refine_edges(gray, c, self._cells, self.encoding_gamma)
        return Detections(ids, rows, c, blur)


@dataclass(frozen=True)
class MarkerPoses:
    """Both IPPE solutions of every detected marker, OpenCV camera frame.

    Attributes:
        detections: the markers they belong to.
        rotations: (K, 2, 3, 3) marker axes (x right, y up, z out of the face) to camera axes.
        translations: (K, 2, 3) marker centre, metres.
        errors: (K, 2) RMS reprojection error of each solution, pixels; the first is lower.
        sizes: (K,) side length of each marker, metres.
    """

    detections: Detections
    rotations: np.ndarray
    translations: np.ndarray
    errors: np.ndarray
    sizes: np.ndarray


def _square_object_points(size: float) -> np.ndarray:
    # SOLVEPNP_IPPE_SQUARE requires exactly this order, which is also ArUco's corner order.
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_poses(
    detections: Detections,
    marker_set: MarkerSet,
    camera: CameraModel,
    blur_aware: bool = False,
) -> MarkerPoses:
    """Both ``SOLVEPNP_IPPE_SQUARE`` poses of each detected marker; with ``blur_aware``, each
    refined on its edges weighted by their sharpness (:mod:`.blur_pose`)."""
    k = len(detections)
    rots = np.full((k, 2, 3, 3), np.nan)
    trans = np.full((k, 2, 3), np.nan)
    errs = np.full((k, 2), np.inf)
    sizes = marker_set.sizes[detections.rows]
    for i in range(k):
        obj = _square_object_points(float(sizes[i]))
        n, rvecs, tvecs, rms = cv2.solvePnPGeneric(
            obj,
            detections.corners[i],
            camera.matrix,
            camera.distortion,
            flags=cv2.SOLVEPNP_IPPE_SQUARE,
        )
        for j in range(min(int(n), 2)):
            rots[i, j] = cv2.Rodrigues(rvecs[j])[0]
            trans[i, j] = np.asarray(tvecs[j]).ravel()
            errs[i, j] = float(np.asarray(rms).ravel()[j])
        if n == 1:
            rots[i, 1], trans[i, 1] = rots[i, 0], trans[i, 0]
    if blur_aware and k:
        obj = np.stack([_square_object_points(float(v)) for v in sizes])
        ok = np.isfinite(trans).all(axis=2)  # (K, 2)
        obj2 = np.repeat(obj, 2, axis=0)[ok.ravel()]
        c2 = np.repeat(detections.corners, 2, axis=0)[ok.ravel()]
        w2 = np.repeat(edge_weights(detections.edge_blur()), 2, axis=0)[ok.ravel()]
        r2, t2 = refine_on_edges(obj2, c2, w2, camera, rots[ok], trans[ok])
        rots[ok], trans[ok] = r2, t2
        errs[ok] = reprojection_rms(obj2, c2, camera, r2, t2)
        swap = errs[:, 1] < errs[:, 0]
        rots[swap], trans[swap], errs[swap] = rots[swap, ::-1], trans[swap, ::-1], errs[swap, ::-1]
    return MarkerPoses(detections, rots, trans, errs, sizes)


def best_solution(poses: MarkerPoses) -> np.ndarray:
    """(K,) index of the lower-error solution of each marker (stateless choice)."""
    return np.argmin(poses.errors, axis=1)


@dataclass
class AmbiguityResolver:
    """Temporal state for the planar ambiguity: each marker id's last chosen orientation.

    When a marker's two IPPE solutions reproject within :data:`AMBIGUITY_MARGIN_PX` of each
    other, the one whose orientation is closer to the marker's last chosen one wins (if it
    was seen within ``max_age_s``); otherwise the lower error wins.
    """

    max_age_s: float = 0.5
    last_rotation: dict[int, np.ndarray] = field(default_factory=dict)
    last_time: dict[int, float] = field(default_factory=dict)

    def reset(self) -> None:
        self.last_rotation.clear()
        self.last_time.clear()

    def choose(self, poses: MarkerPoses, t: float) -> np.ndarray:
        """(K,) chosen solution of each marker; remembers the choice."""
        choice = best_solution(poses)
        ambiguous = np.abs(poses.errors[:, 1] - poses.errors[:, 0]) < AMBIGUITY_MARGIN_PX
        for i, marker_id in enumerate(poses.detections.ids.tolist()):
            prev = self.last_rotation.get(marker_id)
            if (
                ambiguous[i]
                and prev is not None
                and t - self.last_time[marker_id] <= self.max_age_s
            ):
                # Angle between rotations from the trace of R_prev^T R.
                tr = np.einsum("ij,kij->k", prev, poses.rotations[i])
                choice[i] = int(np.argmax(tr))
            self.last_rotation[marker_id] = poses.rotations[i, choice[i]]
            self.last_time[marker_id] = t
        return choice


def fuse_points(
    poses: MarkerPoses, choice: np.ndarray, marker_set: MarkerSet, camera: CameraModel, t: float
) -> SixPoints:
    """The six points in the world frame from the chosen marker poses.

    Each marker gives its body point's pose through the marker's offset and rotation in the
    point's frame. Markers of one point are averaged with weights
    ``cos(viewing angle) * (f * side / depth**2)**2 / (error + ERROR_FLOOR_PX)**2``: the inverse
    of the expected variance of a square's depth, which grows as depth² / (focal · side), scaled
    by how squarely the marker faces the camera and how well it reprojects. A point seen by
    several markers is then refined by :func:`refine_rigid_pose` over all their corners at
    once (markers on a curved belt or a cube are not coplanar: no planar ambiguity, and a
    longer baseline for depth), each corner weighted by ``cos(viewing angle) / (error +
    ERROR_FLOOR_PX)**2`` of its marker, starting from that average and from every marker's
    two solutions.
    """
    det = poses.detections
    k = len(det)
    positions = np.full((N_POINTS, 3), np.nan)
    rotations = np.full((N_POINTS, 4), np.nan)
    confidence = np.zeros(N_POINTS)
    if k == 0:
        return SixPoints(t, positions, rotations, confidence)
    rows = det.rows
    r_bm = marker_set.rotations[rows]
    # Body pose in the camera of both solutions of every marker: (K, 2, 3, 3) and (K, 2, 3).
    r_cb_all = poses.rotations @ np.transpose(r_bm, (0, 2, 1))[:, None]
    t_cb_all = poses.translations - np.einsum("kjab,kb->kja", r_cb_all, marker_set.offsets[rows])
    idx = np.arange(k)
    r_cm = poses.rotations[idx, choice]
    t_cm = poses.translations[idx, choice]
    err = poses.errors[idx, choice]
    r_cb, t_cb = r_cb_all[idx, choice], t_cb_all[idx, choice]
    depth = np.maximum(t_cm[:, 2], 1e-6)
    view = t_cm / np.linalg.norm(t_cm, axis=1, keepdims=True)
    cos_view = np.clip(-np.einsum("ki,ki->k", r_cm[:, :, 2], view), 0.05, 1.0)
    apparent = camera.fx * marker_set.sizes[rows] / depth**2
    weight = cos_view * apparent**2 / (err + ERROR_FLOOR_PX) ** 2
    point = marker_set.points[rows]
    wsum = np.bincount(point, weights=weight, minlength=N_POINTS)
    seen = wsum > 0
    p_cam = np.stack(
        [np.bincount(point, weights=weight * t_cb[:, a], minlength=N_POINTS) for a in range(3)],
        axis=1,
    )
    p_cam[seen] = p_cam[seen] / wsum[seen, None]
    rms = np.sqrt(
        np.bincount(point, weights=weight * err**2, minlength=N_POINTS) / wsum.clip(1e-300)
    )
    q_cam = _weighted_quaternion_mean(Rotation.from_matrix(r_cb).as_quat(), weight, point)
    counts = np.bincount(point, minlength=N_POINTS)
    for p in np.flatnonzero(counts >= 2):
        mine = np.flatnonzero(point == p)
        start_r = [Rotation.from_quat(q_cam[p]).as_matrix(), *r_cb_all[mine].reshape(-1, 3, 3)]
        start_t = [p_cam[p], *t_cb_all[mine].reshape(-1, 3)]
        obj = _body_corners(marker_set, rows[mine])
        # Corner pixel noise grows as the marker turns away and with its own misfit.
        corner_w = np.repeat(cos_view[mine] / (err[mine] + ERROR_FLOOR_PX) ** 2, 4)
        r_best, t_best, rms[p] = refine_rigid_pose(
            obj, det.corners[mine].reshape(-1, 2), camera, start_r, start_t, corner_w
        )
        q_cam[p] = Rotation.from_matrix(r_best).as_quat()
        p_cam[p] = t_best
    positions[seen] = camera.camera_to_world(p_cam[seen])
    confidence[seen] = np.exp(-rms[seen] / CONFIDENCE_SCALE_PX)
    rotations[seen] = camera.rotation_camera_to_world(Rotation.from_quat(q_cam[seen])).as_quat()
    return SixPoints(t, positions, rotations, confidence)


def _body_corners(marker_set: MarkerSet, rows: np.ndarray) -> np.ndarray:
    """(4 K, 3) corners of markers ``rows`` in their point's frame, metres, ArUco order."""
    square = np.stack([_square_object_points(float(s)) for s in marker_set.sizes[rows]])
    body = np.einsum("kab,kjb->kja", marker_set.rotations[rows], square)
    return (body + marker_set.offsets[rows][:, None]).reshape(-1, 3)


def refine_rigid_pose(
    object_points: np.ndarray,
    image_points: np.ndarray,
    camera: CameraModel,
    start_rotations: list[np.ndarray],
    start_translations: list[np.ndarray],
    point_weights: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Pose of a rigid set of points (N, 3) from their pixels (N, 2) and several starts.

    Each start is refined by Levenberg-Marquardt (``cv2.solvePnPRefineLM``); the one with the
    lowest RMS reprojection error is then refined by :data:`WEIGHTED_STEPS` Gauss-Newton steps
    on the reprojection errors weighted by ``point_weights`` (N,) (inverse pixel variances).
    Returns the rotation (body to camera axes), translation (metres, camera frame) and the RMS
    reprojection error (pixels).
    """
    best: tuple[np.ndarray, np.ndarray, float] | None = None
    for r0, t0 in zip(start_rotations, start_translations, strict=True):
        if not (np.all(np.isfinite(r0)) and np.all(np.isfinite(t0))):
            continue
        rvec, tvec = cv2.solvePnPRefineLM(
            object_points,
            image_points,
            camera.matrix,
            camera.distortion,
            cv2.Rodrigues(r0)[0],
            np.asarray(t0, float).reshape(3, 1).copy(),
        )
        e = _rms(object_points, image_points, camera, rvec, tvec)
        if tvec[2, 0] > 0 and (best is None or e < best[2]):
            best = (rvec, tvec, e)
    if best is None:
        return start_rotations[0], np.asarray(start_translations[0], float), float("inf")
    rvec, tvec, e = best
    w = np.repeat(point_weights / point_weights.mean(), 2)  # x and y residual of each point
    for _ in range(WEIGHTED_STEPS):
        proj, jac = cv2.projectPoints(object_points, rvec, tvec, camera.matrix, camera.distortion)
        r = (proj.reshape(-1, 2) - image_points).ravel()
        j = jac[:, :6]
        step = np.linalg.lstsq(j.T @ (w[:, None] * j), -(j.T @ (w * r)), rcond=None)[0]
        rvec, tvec = rvec + step[:3, None], tvec + step[3:, None]
    e_w = _rms(object_points, image_points, camera, rvec, tvec)
    if not (np.isfinite(e_w) and tvec[2, 0] > 0):
        rvec, tvec, e_w = best
    return cv2.Rodrigues(rvec)[0], tvec.ravel(), e_w


def _rms(
    obj: np.ndarray, img: np.ndarray, camera: CameraModel, rvec: np.ndarray, tvec: np.ndarray
) -> float:
    proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.matrix, camera.distortion)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))


def _weighted_quaternion_mean(q: np.ndarray, weight: np.ndarray, group: np.ndarray) -> np.ndarray:
    """(N_POINTS, 4) weighted mean of unit quaternions (K, 4) per group (K,).

    Each quaternion is first put on the hemisphere of its group's heaviest one; the normalised
    weighted sum is then the rotation mean to second order in the spread, ample for markers
    of one rigid body that agree within a few degrees.
    """
    order = np.lexsort((-weight, group))
    first = np.ones(len(order), dtype=bool)
    first[1:] = group[order][1:] != group[order][:-1]
    ref = np.zeros((N_POINTS, 4))
    ref[group[order][first]] = q[order][first]
    signs = np.where(np.einsum("ki,ki->k", q, ref[group]) < 0, -1.0, 1.0)
    total = np.zeros((N_POINTS, 4))
    np.add.at(total, group, q * (signs * weight)[:, None])
    norm = np.linalg.norm(total, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / norm


@dataclass(frozen=True)
class TrackedFrame:
    """One frame's marker measurement: the six points and what they came from."""

    points: SixPoints
    poses: MarkerPoses
    choice: np.ndarray


class MarkerTracker:
    """Frames to six measured points (unfiltered).

    ``encoding_gamma``: the camera's encoding curve, undone before the marker edges are
    measured (:data:`~.corner_refinement.WEBCAM_GAMMA` for a webcam; 1 for fanfive's own
    renderer, which has none). ``blur_aware``: each marker's pose refined on its edges by
    their sharpness (:mod:`.blur_pose`).

    Its only temporal state is the ambiguity resolver's; ``last`` keeps the newest
    measurement (for drawing it).
    """

    def __init__(
        self,
        marker_set: MarkerSet | None = None,
        refinement: str = "fanfive",
        blur_aware: bool = True,
        encoding_gamma: float = 1.0,
    ) -> None:
        self.marker_set = MarkerSet.default() if marker_set is None else marker_set
        self.blur_aware = blur_aware
        self.detector = MarkerDetector(self.marker_set, refinement, encoding_gamma)
        self.resolver = AmbiguityResolver()
        self.last: TrackedFrame | None = None

    def reset(self) -> None:
        self.resolver.reset()
        self.last = None

    def measure(self, image: np.ndarray, camera: CameraModel, t: float) -> TrackedFrame:
        det = self.detector.detect(image)
        poses = marker_poses(det, self.marker_set, camera, self.blur_aware)
        choice = self.resolver.choose(poses, t)
        points = fuse_points(poses, choice, self.marker_set, camera, t)
        self.last = TrackedFrame(points, poses, choice)
        return self.last

    def __call__(self, frame: Frame) -> SixPoints:
        return self.measure(frame.image, frame.camera, frame.t).points


def draw_tracked(image: np.ndarray, tracked: TrackedFrame, camera: CameraModel) -> np.ndarray:
    """A copy of ``image`` with the markers detected in it: outline, id and the chosen pose's
    axes (half the marker's side long). The six points are drawn over it by the tracking's
    annotation (:func:`fanfive.pose.tracking.markers.annotate`), with a legend instead of labels."""
    out = image.copy()
    det = tracked.poses.detections
    if not len(det):
        return out
    cv2.aruco.drawDetectedMarkers(
        out,
        [c.reshape(1, 4, 2).astype(np.float32) for c in det.corners],
        det.ids.reshape(-1, 1),
    )
    idx = np.arange(len(det))
    for r, tv, size in zip(
        tracked.poses.rotations[idx, tracked.choice],
        tracked.poses.translations[idx, tracked.choice],
        tracked.poses.sizes,
        strict=True,
    ):
        rvec = cv2.Rodrigues(r)[0]
        cv2.drawFrameAxes(out, camera.matrix, camera.distortion, rvec, tv, 0.5 * size)
    return out
