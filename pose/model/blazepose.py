"""MediaPipe BlazePose GHUM on onnxruntime: detector, landmark model and ROI tracking.

The pre- and post-processing follow MediaPipe's own pose graphs (``pose_detection_cpu``,
``pose_landmark_by_roi_cpu``, ``pose_landmark_cpu``; Bazarevsky et al. 2020, "BlazePose:
On-device Real-time Body Pose tracking"), so the landmarks land within a few pixels of
MediaPipe's:

* detector: the frame's long-side square letterboxed (bilinear, zero border) to 224×224, RGB in
  [−1, 1]; SSD anchors; sigmoid scores above 0.5; weighted non-maximum suppression at IoU 0.3;
* region of interest: centred on the detector's keypoint 0 (mid-hip), side 2·1.25·|kp1 − kp0|,
  rotated so that kp0 → kp1 points up;
* landmark model: that rotated square warped to 256×256 (bilinear, replicated border), in
  [0, 1], BGR (the converted model's first convolution takes the channels reversed, so no colour
  swap per frame); 39 landmarks (the segmentation output is dropped at conversion), refined from
  the 64×64 heatmaps (7×7 window, sigmoid-weighted mean where the window's peak is at least 0.5),
  projected back into the image;
* tracking: landmarks 33 and 34, smoothed as MediaPipe smooths them, give the next frame's
  region, so the detector runs only on the first frame and after the pose is lost
  (:class:`BlazePoseTracker`).

Pixel coordinates are OpenCV's (x right, y down, pixel centres at integers), in the full image.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.special import expit

from fanfive.capture.errors import InputError

MODEL_DIR = Path(__file__).resolve().parent / "weights"
LANDMARK_MODELS = ("lite", "full", "heavy")
N_LANDMARKS = 33
"""BlazePose's 33 body landmarks (0 nose … 32 right foot index); 33–34 only steer the ROI."""

# Detector: MediaPipe pose_detection_cpu (SsdAnchorsCalculator, TensorsToDetectionsCalculator).
_DET_SIZE = 224
_DET_STRIDES = (8, 16, 32, 32, 32)
_DET_MIN_SCALE, _DET_MAX_SCALE = 0.1484375, 0.75
_DET_SCORE_THRESHOLD = 0.5
_DET_SCORE_CLIP = 100.0
_NMS_IOU = 0.3
# Landmark model: MediaPipe pose_landmark_by_roi_cpu.
_LM_SIZE = 256
_N_OUT = 39
_ROI_SCALE = 1.25
_HEATMAP_KERNEL = 7
_HEATMAP_MIN_CONFIDENCE = 0.5
_HEATMAP_STEPS = np.arange(_HEATMAP_KERNEL) - (_HEATMAP_KERNEL - 1) // 2
_HEATMAP_MOMENTS = np.stack(
    [
        np.ones(_HEATMAP_KERNEL**2),
        np.tile(_HEATMAP_STEPS, _HEATMAP_KERNEL),
        np.repeat(_HEATMAP_STEPS, _HEATMAP_KERNEL),
    ],
    axis=1,
)  # (49, 3): a row-major 7x7 window's weight, column and row offsets from its centre cell
_POSE_THRESHOLD = 0.5
_LM_SCALE = (np.arange(256, dtype=np.float32) * np.float32(1.0 / 255.0)).reshape(1, 256)
"""uint8 -> [0, 1] as a lookup table (cv2.LUT): the same float32 products as multiplying."""


def ssd_anchors() -> np.ndarray:
    """(2254, 2) anchor centres (x, y) in [0, 1] of the detector input, MediaPipe's order.

    Layers with the same stride are merged; each layer adds two anchors per cell (aspect
    ratio 1 and the interpolated scale), all with a fixed size of 1.
    """
    centres = []
    layer = 0
    while layer < len(_DET_STRIDES):
        same = layer
        per_cell = 0
        while same < len(_DET_STRIDES) and _DET_STRIDES[same] == _DET_STRIDES[layer]:
            per_cell += 2
            same += 1
        n = math.ceil(_DET_SIZE / _DET_STRIDES[layer])
        grid = (np.arange(n) + 0.5) / n
        yy, xx = np.meshgrid(grid, grid, indexing="ij")
        cell = np.stack([xx.ravel(), yy.ravel()], axis=1)
        centres.append(np.repeat(cell, per_cell, axis=0))
        layer = same
    return np.concatenate(centres)


_ANCHORS = ssd_anchors()


@dataclass(frozen=True)
class Roi:
    """A rotated square region of an image.

    Attributes:
        centre: (2,) pixels.
        size: side in pixels.
        rotation: radians; positive turns the region clockwise on screen (y down).
    """

    centre: np.ndarray
    size: float
    rotation: float

    @classmethod
    def from_keypoints(cls, kp0: np.ndarray, kp1: np.ndarray) -> Roi:
        """The region MediaPipe builds from a centre point ``kp0`` and a scale point ``kp1``
        (pixels): AlignmentPointsRectsCalculator (target angle 90°) then
        RectTransformationCalculator (scale 1.25, square)."""
        x0, y0 = float(kp0[0]), float(kp0[1])
        dx, dy = float(kp1[0]) - x0, float(kp1[1]) - y0
        rotation = math.pi / 2 - math.atan2(-dy, dx)
        rotation = rotation - 2 * math.pi * math.floor((rotation + math.pi) / (2 * math.pi))
        size = 2.0 * math.hypot(dx, dy) * _ROI_SCALE
        return cls(np.array([x0, y0]), size, rotation)

    def crop_matrix(self, out_size: int) -> np.ndarray:
        """(2, 3) affine from output pixels (u, v) of an ``out_size`` square to image pixels.

        MediaPipe maps the region's corners to the output's corners (0 and ``out_size``).
        """
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        k = self.size / out_size
        half = self.size / 2.0
        cx, cy = float(self.centre[0]), float(self.centre[1])
        return np.array([[c * k, -s * k, cx - (c - s) * half], [s * k, c * k, cy - (s + c) * half]])


@dataclass(frozen=True)
class PoseLandmarks:
    """One person's BlazePose landmarks in one image.

    Attributes:
        image: (33, 3) x, y in pixels of the full image; z relative depth in the same pixel scale
            (MediaPipe's; smaller is nearer the camera, origin at the hips).
        visibility: (33,) probability that the landmark is visible (not occluded), in [0, 1].
        presence: (33,) probability that the landmark is inside the image, in [0, 1].
        world: (33, 3) metres, origin between the hips, axes as the camera's (x right, y down,
            z away from the camera), MediaPipe's "world landmarks".
        score: pose-present probability of the landmark model.
        roi: the region the landmarks were read from.
        aux: (2, 2) pixels, landmarks 33 (centre) and 34 (scale point) that steer the next
            frame's region.
    """

    image: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    world: np.ndarray
    score: float
    roi: Roi
    aux: np.ndarray

    def __post_init__(self) -> None:
        for name, shape in (
            ("image", (N_LANDMARKS, 3)),
            ("visibility", (N_LANDMARKS,)),
            ("presence", (N_LANDMARKS,)),
            ("world", (N_LANDMARKS, 3)),
            ("aux", (2, 2)),
        ):
            if np.shape(getattr(self, name)) != shape:
                raise InputError(f"PoseLandmarks.{name} must have shape {shape}")


def model_path(name: str) -> Path:
    """The ONNX file of a BlazePose model: ``detection`` or a landmark model name."""
    if name != "detection" and name not in LANDMARK_MODELS:
        raise InputError(
            f"pose model '{name}': choose one of {', '.join(LANDMARK_MODELS)} (landmarks)"
        )
    stem = "pose_detection" if name == "detection" else f"pose_landmark_{name}"
    path = MODEL_DIR / f"{stem}.onnx"
    if not path.is_file():
        raise InputError(
            f"pose model '{name}': {path} is missing (run pose/model/weights/convert_blazepose.py"
            + (" --heavy)" if name == "heavy" else ")")
        )
    return path


DEFAULT_THREADS = {"lite": 1, "full": 2, "heavy": 2}
"""onnxruntime intra-op threads per landmark model when none are asked for (at most the
machine's cores). Measured on a 2-core machine with a core free, landmark ``session.run``
throughput: full 33 fps on one thread, 52 on two; lite 57 on one, 54 on two (its convolutions
are too small to split)."""


def default_threads(landmarks: str) -> int:
    """The intra-op threads :class:`BlazePoseModel` uses for ``landmarks`` by default."""
    return max(1, min(DEFAULT_THREADS.get(landmarks, 1), os.cpu_count() or 1))


def _session(path: Path, threads: int) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    # Idle pool threads sleep instead of spinning: with other work on the two cores (the
    # capture thread's decoding, other processes) spinning halved the full model's throughput
    # on two threads (59 -> 15-30 fps), and it bought nothing measurable without such work.
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])


def _weighted_nms(boxes: np.ndarray, points: np.ndarray, scores: np.ndarray) -> list[np.ndarray]:
    """MediaPipe's weighted NMS: each group overlapping the best remaining box by IoU > 0.3
    becomes one detection, its keypoints the score-weighted mean. Returns (4, 2) keypoint arrays
    (detector-input units), best first. ``boxes`` (N, 4) are xmin, ymin, xmax, ymax."""
    order = np.argsort(-scores, kind="stable")
    boxes, points, scores = boxes[order], points[order], scores[order]
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    remaining = np.arange(len(scores))
    out = []
    while remaining.size:
        b = boxes[remaining[0]]
        rest = boxes[remaining]
        iw = np.clip(np.minimum(rest[:, 2], b[2]) - np.maximum(rest[:, 0], b[0]), 0, None)
        ih = np.clip(np.minimum(rest[:, 3], b[3]) - np.maximum(rest[:, 1], b[1]), 0, None)
        inter = iw * ih
        union = area[remaining] + area[remaining[0]] - inter
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        group = remaining[iou > _NMS_IOU]
        if group.size == 0:
            break
        w = scores[group]
        out.append(np.einsum("n,nij->ij", w, points[group]) / w.sum())
        remaining = remaining[iou <= _NMS_IOU]
    return out


class BlazePoseModel:
    """The two networks with MediaPipe's pre- and post-processing; no state between calls.

    Args:
        landmarks: ``lite``, ``full`` or ``heavy`` (heavy only if converted locally).
        threads: onnxruntime intra-op threads of both networks; None: :func:`default_threads`
            (two for the full model, whose time they cut by a third when a core is free).
        wrap_session: called as ``wrap_session(name, session)`` for ``"detection"`` and the
            landmark model's name; what it returns runs instead (e.g. a session that times its
            ``run`` calls, as ``fanfive bench model`` does). Default: the sessions themselves.
    """

    def __init__(
        self,
        landmarks: str = "full",
        threads: int | None = None,
        wrap_session: Callable[[str, Any], Any] | None = None,
    ) -> None:
        if threads is None:
            threads = default_threads(landmarks)
        if threads < 1:
            raise InputError(f"pose model threads must be >= 1, got {threads}")
        wrap = wrap_session or (lambda _name, session: session)
        self.landmarks_name = landmarks
        detector = _session(model_path("detection"), threads)
        landmarker = _session(model_path(landmarks), threads)
        self._det_input = detector.get_inputs()[0].name
        self._lm_crop = np.empty((_LM_SIZE, _LM_SIZE, 3), dtype=np.uint8)
        self._lm_tensor = np.empty((1, _LM_SIZE, _LM_SIZE, 3), dtype=np.float32)
        self._lm_feed = {landmarker.get_inputs()[0].name: self._lm_tensor}
        self.detector = wrap("detection", detector)
        self.landmarker = wrap(landmarks, landmarker)

    # ---- detector ------------------------------------------------------------------------
    def detector_input(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (1, 224, 224, 3) detector tensor and the (2, 3) affine from its pixels to the
        image's (the long-side square of the image, centred)."""
        h, w = image_bgr.shape[:2]
        side = float(max(w, h))
        k = side / _DET_SIZE
        m = np.array([[k, 0.0, w / 2.0 - side / 2.0], [0.0, k, h / 2.0 - side / 2.0]])
        crop = cv2.warpAffine(
            image_bgr,
            m,
            (_DET_SIZE, _DET_SIZE),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 0, 0),
        )
        rgb = cv2.cvtColor(crop, cv2.COLOR_BGR2RGB)[None]
        x = np.multiply(rgb, np.float32(2.0 / 255.0), dtype=np.float32)
        x -= np.float32(1.0)
        return x, m

    def detect(self, image_bgr: np.ndarray) -> list[Roi]:
        """Regions of interest of the people the detector finds, most confident first."""
        x, m = self.detector_input(image_bgr)
        raw, logits = self.detector.run(None, {self._det_input: x})
        return self.decode_detections(raw[0], logits[0, :, 0], m)

    @staticmethod
    def decode_detections(raw: np.ndarray, logits: np.ndarray, m: np.ndarray) -> list[Roi]:
        """Regions from the detector's (2254, 12) regressions and (2254,) score logits;
        ``m`` maps detector pixels to image pixels."""
        scores = expit(np.clip(logits, -_DET_SCORE_CLIP, _DET_SCORE_CLIP))
        keep = np.flatnonzero(scores >= _DET_SCORE_THRESHOLD)
        if keep.size == 0:
            return []
        r = raw[keep].astype(float) / _DET_SIZE
        anchors = _ANCHORS[keep]
        centre = r[:, 0:2] + anchors
        half = r[:, 2:4] / 2.0
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        points = r[:, 4:12].reshape(-1, 4, 2) + anchors[:, None, :]
        rois = []
        for kp in _weighted_nms(boxes, points, scores[keep]):
            px = kp * _DET_SIZE @ m[:, :2].T + m[:, 2]
            rois.append(Roi.from_keypoints(px[0], px[1]))
        return rois

    # ---- landmarks -----------------------------------------------------------------------
    def landmark_input(self, image_bgr: np.ndarray, roi: Roi) -> tuple[np.ndarray, np.ndarray]:
        """The (1, 256, 256, 3) landmark tensor of ``roi`` (BGR, as the converted models read
        it) and its (2, 3) crop-to-image affine.

        The tensor is this model's own input buffer (no allocation per frame): the next call
        overwrites it.
        """
        m = roi.crop_matrix(_LM_SIZE)
        cv2.warpAffine(
            image_bgr,
            m,
            (_LM_SIZE, _LM_SIZE),
            dst=self._lm_crop,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        cv2.LUT(self._lm_crop, _LM_SCALE, dst=self._lm_tensor[0])
        return self._lm_tensor, m

    def landmarks(self, image_bgr: np.ndarray, roi: Roi) -> PoseLandmarks | None:
        """The pose inside ``roi``, or None when the model says no pose is there."""
        _, m = self.landmark_input(image_bgr, roi)
        outputs = self.landmarker.run(None, self._lm_feed)
        return self.decode_landmarks(outputs, roi, m)

    @staticmethod
    def decode_landmarks(
        outputs: list[np.ndarray], roi: Roi, m: np.ndarray
    ) -> PoseLandmarks | None:
        """Landmarks from the landmark model's outputs (landmarks, pose flag, heatmaps, world
        landmarks: the converted models have no segmentation output) for the crop ``m`` of
        ``roi``."""
        raw, flag, heatmap, world = outputs
        score = float(flag.flat[0])
        if score < _POSE_THRESHOLD:
            return None
        n = N_LANDMARKS
        lm = raw.reshape(_N_OUT, 5)[: n + 2].astype(float)
        lm[:, :2] = refine_from_heatmap(lm[:, :2] / _LM_SIZE, heatmap[0])
        # Row vectors (x, y in [0, 1] of the crop, z in crop pixels) to image pixels.
        (a, b, tx), (c, d, ty) = m.tolist()
        k = float(_LM_SIZE)
        to_image = np.array([[a * k, c * k, 0.0], [b * k, d * k, 0.0], [0.0, 0.0, roi.size / k]])
        image = lm[:, :3] @ to_image + np.array([tx, ty, 0.0])  # (35, 3): 33 + the aux points
        cos, sin = math.cos(roi.rotation), math.sin(roi.rotation)
        # Row vectors: (x, y, z) -> (cos·x − sin·y, sin·x + cos·y, z), the crop's rotation undone.
        unrotate = np.array([[cos, sin, 0.0], [-sin, cos, 0.0], [0.0, 0.0, 1.0]])
        scores = expit(lm[:n, 3:5])
        return PoseLandmarks(
            image=image[:n],
            visibility=scores[:, 0],
            presence=scores[:, 1],
            world=world.reshape(_N_OUT, 3)[:n] @ unrotate,  # float32 rows, float64 result
            score=score,
            roi=roi,
            aux=image[n:, :2],
        )


def refine_from_heatmap(xy: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """MediaPipe's RefineLandmarksFromHeatmapCalculator.

    ``xy`` (N, 2) landmark positions in [0, 1] of the crop; ``heatmap`` (64, 64, C ≥ N) logits,
    channel i for landmark i. Where the sigmoid's peak in the 7×7 window around a landmark is
    ≥ 0.5, the landmark moves to the sigmoid-weighted mean of the window's cell indices (divided
    by 64, as MediaPipe does).
    """
    hm_h, hm_w, channels = heatmap.shape
    n = len(xy)
    size = np.array([hm_w, hm_h])
    cell = (xy * size).astype(int)  # (N, 2) column, row; C++ float-to-int truncates toward zero
    window = cell[:, :, None] + _HEATMAP_STEPS  # (N, 2, 7): the window's columns and rows
    in_map = window.astype(np.uintp) < size[:, None]  # a negative index wraps to a huge one
    valid = in_map[:, 1, :, None] & in_map[:, 0, None, :]  # (N, 7 rows, 7 columns)
    # MediaPipe checks the column against the height too; the heatmap is square.
    inside = in_map[:, :, _HEATMAP_KERNEL // 2].all(axis=1)
    # Cells outside the heatmap read some clipped cell; ``valid`` zeroes their weight.
    flat = (window[:, 1, :, None] * hm_w + window[:, 0, None, :]) * channels
    logits = heatmap.reshape(-1).take(flat + np.arange(n)[:, None, None], mode="clip")
    conf = expit(logits, dtype=float) * valid
    refine = inside & (conf.max(axis=(1, 2)) >= _HEATMAP_MIN_CONFIDENCE)
    moments = conf.reshape(n, -1) @ _HEATMAP_MOMENTS  # (N, 3): total, column and row offsets
    total = np.where(refine, moments[:, 0], 1.0)[:, None]
    return np.where(refine[:, None], (cell + moments[:, 1:] / total) / size, xy)


# MediaPipe pose_landmark_filtering: the auxiliary landmarks are always smoothed ("heavier than
# main landmarks to make ROI crop for pose landmarks prediction very stable").
_AUX_MIN_CUTOFF_HZ = 0.01
_AUX_BETA = 10.0
_AUX_D_CUTOFF_HZ = 1.0
_AUX_DEFAULT_RATE_HZ = 30.0
_AUX_MIN_OBJECT_SCALE_PX = 1e-6


def _alpha(cutoff_hz: float, rate_hz: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau * rate_hz)


class AuxLandmarkSmoother:
    """MediaPipe's One Euro variant for landmarks 33–34 (its ``OneEuroFilter`` with value
    scaling): the speed is taken against the previous *raw* sample and divided by the object
    scale, here 2·|kp1 − kp0| in pixels, so the smoothing does not depend on the person's size
    in the image. Positions in pixels, times in seconds. The four coordinates are plain floats
    (a frame's handful of numpy calls on 2×2 arrays cost more than the arithmetic).
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.t_prev: float | None = None
        self.rate_hz = _AUX_DEFAULT_RATE_HZ
        self.raw_prev: list[float] | None = None
        self.value: list[float] = []
        self.speed: list[float] = []

    def __call__(self, aux: np.ndarray, t: float) -> np.ndarray:
        """The smoothed (2, 2) points for the raw ``aux`` seen at ``t``."""
        if self.t_prev is not None and t <= self.t_prev:
            return aux
        if self.t_prev is not None:
            self.rate_hz = 1.0 / (t - self.t_prev)
        self.t_prev = t
        raw = aux.ravel().tolist()
        scale = 2.0 * math.hypot(raw[2] - raw[0], raw[3] - raw[1])
        if scale < _AUX_MIN_OBJECT_SCALE_PX:
            return aux
        if self.raw_prev is None:
            self.raw_prev, self.value, self.speed = raw, raw, [0.0] * len(raw)
            return aux
        rate = self.rate_hz
        a_d = _alpha(_AUX_D_CUTOFF_HZ, rate)
        self.speed = [
            s + a_d * ((r - p) / scale * rate - s)
            for s, r, p in zip(self.speed, raw, self.raw_prev, strict=True)
        ]
        self.value = [
            v + _alpha(_AUX_MIN_CUTOFF_HZ + _AUX_BETA * abs(s), rate) * (r - v)
            for v, s, r in zip(self.value, self.speed, raw, strict=True)
        ]
        self.raw_prev = raw
        return np.array(self.value).reshape(aux.shape)


class BlazePoseTracker:
    """One person tracked over frames: the detector runs only when no region is being tracked.

    State: :attr:`roi`, the region for the next frame (None: detect), and the smoother of the
    landmarks that steer it. ``reset()`` forgets both. When the tracked region loses the pose,
    the detector runs on the same frame (MediaPipe waits for the next one).
    """

    def __init__(self, model: BlazePoseModel) -> None:
        self.model = model
        self.smoother = AuxLandmarkSmoother()
        self.roi: Roi | None = None
        self.detector_runs = 0

    def reset(self) -> None:
        self.roi = None
        self.smoother.reset()

    def __call__(self, image_bgr: np.ndarray, t: float) -> PoseLandmarks | None:
        """The pose in this frame taken at ``t`` seconds (None if no person)."""
        result = None
        if self.roi is not None:
            result = self.model.landmarks(image_bgr, self.roi)
        if result is None:
            self.reset()
            self.detector_runs += 1
            rois = self.model.detect(image_bgr)
            result = self.model.landmarks(image_bgr, rois[0]) if rois else None
        if result is None:
            return None
        aux = self.smoother(result.aux, t)
        self.roi = Roi.from_keypoints(aux[0], aux[1])
        return result


def estimate_landmarks(image_bgr: np.ndarray, model: BlazePoseModel) -> PoseLandmarks | None:
    """The most confident person's landmarks in a single image (detector every time)."""
    rois = model.detect(image_bgr)
    return model.landmarks(image_bgr, rois[0]) if rois else None
