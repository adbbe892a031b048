"""Renders the scripted performer through a pinhole camera, with a printed marker on each point.

Marker geometry (what a correct marker tracker must recover):

* A marker's *size* is the side of its black square (OpenCV's convention), metres. A white
  border of ``MarkerSet.margin`` marker cells surrounds it (paper).
* Corners are the black square's corners in OpenCV's ArUco order as seen when the marker is
  upright: top-left, top-right, bottom-right, bottom-left. In the marker's own axes (x right,
  y up, origin at the centre) they are (-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2).
* The marker's world rotation (:class:`~fanfive.capture.synthetic.performer.BodyPose`) maps
  x right, y up, z INTO the marker to world axes; it is what
  ``CameraModel.rotation_camera_to_world`` makes of the rotation ``cv2.solvePnP`` with
  ``SOLVEPNP_IPPE_SQUARE`` (x right, y up, z out of the marker) reports.

Exactness: each marker is warped from its texture by the homography of its true projected
outer corners, supersampled and box-filtered (so edges sit where the geometry puts them). With
lens distortion the scene is rendered on an ideal pinhole canvas and remapped through the exact
inverse of the camera's distortion, so ``camera.project`` of the true corners lands on the
rendered corners.

Body and visibility: the body is capsules in skin and cloth colours drawn far to near (painter's
order) with the markers; a marker whose outward normal faces away from the camera is not drawn.
``Rendering.visible`` is the fraction of each black square that ends up in the image, not hidden
by the body, an occluder or the image border.

Degradations (each off by default, all seeded): sensor noise, defocus blur, motion blur of the
markers along their image motion, a lighting change over time, a passing occluder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.capture.camera_model import CameraModel
from fanfive.capture.errors import InputError
from fanfive.capture.points import N_POINTS

from .performer import Performer

DEFAULT_MARKER_SIZE_M = 0.10
DEFAULT_DICTIONARY = "DICT_4X4_50"
_PAPER_WHITE = 235.0
_INK_BLACK = 25.0
_TEXTURE_PX_PER_CELL = 16
_SUPERSAMPLE = 4
_COLOURS = {  # BGR
    "skin": (120, 160, 215),
    "shirt": (140, 85, 45),
    "trousers": (70, 60, 55),
    "shoes": (40, 40, 45),
    "occluder": (90, 120, 100),
}
_WALL_Z_M = 6.0
_MARKER_LEAD_M = 0.06
_OCCLUDER_RADIUS_M = 0.12
_OCCLUDER_DEPTH_M = 1.3
_OCCLUDER_PERIOD_S = 5.0


@dataclass(frozen=True)
class MarkerSet:
    """The printed markers: ArUco dictionary name, ids in six-point order, black-square side
    per point (metres), white border width in marker cells."""

    dictionary: str = DEFAULT_DICTIONARY
    ids: tuple[int, ...] = tuple(range(N_POINTS))
    sizes: tuple[float, ...] = (DEFAULT_MARKER_SIZE_M,) * N_POINTS
    margin: float = 1.0

    def __post_init__(self) -> None:
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise InputError(f"marker dictionary '{self.dictionary}' is not an OpenCV ArUco DICT_*")
        if len(self.ids) != N_POINTS or len(self.sizes) != N_POINTS:
            raise InputError("marker set needs 6 ids and 6 sizes (one per point)")
        if any(not 0.005 <= s <= 1.0 for s in self.sizes):
            raise InputError(f"marker sizes must be 0.005..1 m, got {self.sizes}")
        if self.margin < 0:
            raise InputError(f"marker margin must be >= 0 cells, got {self.margin}")

    @property
    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def textures(self) -> list[np.ndarray]:
        """Per point, the printed paper as a square uint8 image (black square plus border)."""
        d = self.aruco_dictionary
        ppc = _TEXTURE_PX_PER_CELL
        cells = d.markerSize + 2
        border = round(self.margin * ppc)
        out = []
        for marker_id in self.ids:
            if not 0 <= marker_id < d.bytesList.shape[0]:
                raise InputError(f"marker id {marker_id} is not in {self.dictionary}")
            img = cv2.aruco.generateImageMarker(d, int(marker_id), cells * ppc)
            out.append(cv2.copyMakeBorder(img, *(border,) * 4, cv2.BORDER_CONSTANT, value=255))
        return out

    def paper_scale(self) -> float:
        """Paper side over black-square side."""
        cells = self.aruco_dictionary.markerSize + 2
        return (
            cells + 2 * round(self.margin * _TEXTURE_PX_PER_CELL) / _TEXTURE_PX_PER_CELL
        ) / cells


_UNIT_SQUARE = np.array([[-0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [-0.5, -0.5, 0.0]])


def marker_corners(centres: np.ndarray, rotations: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """World corners (..., 4, 3) of squares of side ``sizes`` (...,) metres centred at
    ``centres`` (..., 3) with marker rotations ``rotations`` (..., 4) (x, y, z, w), in OpenCV's
    ArUco order (top-left, top-right, bottom-right, bottom-left)."""
    shape = centres.shape[:-1]
    m = Rotation.from_quat(rotations.reshape(-1, 4)).as_matrix().reshape(*shape, 3, 3)
    local = _UNIT_SQUARE * np.asarray(sizes, dtype=float)[..., None, None]
    return centres[..., None, :] + np.einsum("...ij,...kj->...ki", m, local)


@dataclass(frozen=True)
class Degradations:
    """Image degradations; zero switches one off.

    Attributes:
        noise: sensor noise standard deviation, grey levels (0..255); Gaussian, rounded to
            whole levels, a seeded noise image shifted per frame by an offset drawn from the
            seed and the frame time.
        blur: defocus, Gaussian sigma in pixels.
        exposure: motion blur: exposure time in seconds over which markers smear.
        light: lighting change: relative amplitude of a slow gain change (0.3 = +-30 %).
        occluder: a disc passing between camera and performer now and then.
        seed: seeds every random choice above.
    """

    noise: float = 0.0
    blur: float = 0.0
    exposure: float = 0.0
    light: float = 0.0
    occluder: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("noise", "blur", "exposure", "light"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"degradation '{name}' must be >= 0, got {v}")
        if self.light >= 1:
            raise InputError(f"degradation 'light' must be < 1, got {self.light}")


@dataclass(frozen=True)
class Rendering:
    """One rendered image and what it shows.

    Attributes:
        image: (H, W, 3) uint8 BGR.
        t: seconds (the middle of the exposure).
        corners: (6, 4, 2) pixels, ``camera.project`` of the true black-square corners (OpenCV
            order), whether drawn or not; NaN behind the camera.
        drawn: (6,) bool, the marker faces the camera from in front of it, so it was drawn
            where it falls (possibly outside the image).
        visible: (6,) fraction of each black square in the image and unhidden.
    """

    image: np.ndarray
    t: float
    corners: np.ndarray
    drawn: np.ndarray
    visible: np.ndarray


@dataclass
class _Canvas:
    """The ideal pinhole image the scene is drawn on, and how it becomes the camera image."""

    matrix: np.ndarray
    size: tuple[int, int]
    # Camera pixel -> canvas pixel: float maps (exact, for markers) and fixed-point (fast).
    ideal_maps: tuple[np.ndarray, np.ndarray] | None = None
    maps: tuple[np.ndarray, np.ndarray] | None = None
    in_frame: np.ndarray | None = None
    background: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 3), np.uint8))


def _canvas_for(camera: CameraModel) -> _Canvas:
    w, h = camera.image_size
    if not np.any(camera.distortion):
        return _Canvas(camera.matrix.copy(), (w, h))
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    norm = cv2.undistortPoints(pix, camera.matrix, camera.distortion, criteria=crit)
    norm = norm.reshape(-1, 2)
    k = camera.matrix
    ideal = norm * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
    lo = np.maximum(np.floor(ideal.min(axis=0)) - 2, [-w / 2, -h / 2])
    hi = np.minimum(np.ceil(ideal.max(axis=0)) + 3, [1.5 * w, 1.5 * h])
    size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    kc = k.copy()
    kc[0, 2] -= lo[0]
    kc[1, 2] -= lo[1]
    mx = (ideal[:, 0] - lo[0]).reshape(h, w).astype(np.float32)
    my = (ideal[:, 1] - lo[1]).reshape(h, w).astype(np.float32)
    # Which canvas pixels land inside the camera image (for the visible fractions).
    cu, cv_ = np.meshgrid(
        np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64)
    )
    rays = np.stack([(cu.ravel() - kc[0, 2]) / kc[0, 0], (cv_.ravel() - kc[1, 2]) / kc[1, 1]], 1)
    rays3 = np.concatenate([rays, np.ones((rays.shape[0], 1))], axis=1)
    dist, _ = cv2.projectPoints(
        rays3.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, camera.distortion
    )
    dist = dist.reshape(size[1], size[0], 2)
    inside = (
        (dist[..., 0] > -0.5)
        & (dist[..., 0] < w - 0.5)
        & (dist[..., 1] > -0.5)
        & (dist[..., 1] < h - 0.5)
    )
    # Fixed-point maps (1/32 pixel) remap about twice as fast as float maps.
    fixed = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    return _Canvas(kc, size, (mx, my), (fixed[0], fixed[1]), inside)


def _background(camera: CameraModel, canvas: _Canvas, rng: np.random.Generator) -> np.ndarray:
    """A wall :data:`_WALL_Z_M` ahead and the floor, lit from above, with faint texture."""
    w, h = canvas.size
    kc = canvas.matrix
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(u - kc[0, 2]) / kc[0, 0], (v - kc[1, 2]) / kc[1, 1], np.ones_like(u)], -1)
    a = camera.world_from_camera[:3, :3]
    d = rays @ a.T
    origin = camera.world_from_camera[:3, 3]
    hit_wall = (_WALL_Z_M - origin[2]) / np.where(np.abs(d[..., 2]) > 1e-9, d[..., 2], 1e-9)
    y_wall = origin[1] + hit_wall * d[..., 1]
    floor = (hit_wall <= 0) | (y_wall < 0)
    img = np.empty((h, w, 3), np.float32)
    img[...] = (190.0, 196.0, 200.0)
    img *= (0.85 + 0.15 * np.clip(y_wall / 3.0, 0, 1))[..., None]
    img[floor] = (105.0, 115.0, 125.0)
    texture = cv2.GaussianBlur(rng.normal(0, 6.0, (h, w)).astype(np.float32), (0, 0), 3.0)
    img += texture[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def _motion_kernel(velocity: np.ndarray, exposure: float) -> np.ndarray | None:
    """Normalised line kernel for a smear of ``velocity`` (px/s) over ``exposure`` seconds."""
    length = float(np.linalg.norm(velocity) * exposure)
    if length < 0.5:
        return None
    r = math.ceil(length / 2) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.uint8)
    half = velocity / np.linalg.norm(velocity) * length / 2 * 16
    c = np.array([r, r]) * 16
    p0, p1 = np.round(c - half).astype(int), np.round(c + half).astype(int)
    cv2.line(k, tuple(p0), tuple(p1), 255, 1, cv2.LINE_AA, shift=4)
    kf = k.astype(np.float32) + k[::-1, ::-1].astype(np.float32)
    return kf / kf.sum()


def _roi(
    quad: np.ndarray, shape: tuple[int, ...], pad: int = 1
) -> tuple[int, int, int, int] | None:
    """Pixel box (x0, y0, x1, y1) around ``quad`` (4, 2) plus ``pad``, inside the image."""
    if not np.all(np.isfinite(quad)):
        return None
    h, w = shape[:2]
    x0, y0 = np.floor(quad.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + pad + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    return (int(x0), int(y0), int(x1), int(y1)) if x1 > x0 and y1 > y0 else None


def _composite(roi: np.ndarray, warped: np.ndarray, s: int, mask: np.ndarray | None) -> None:
    """Lay a warped paper texture (grey, alpha; supersampled by ``s``) over ``roi`` in place,
    box-filtering it down first; only where ``mask`` if given."""
    if s > 1:
        warped = cv2.resize(warped, (roi.shape[1], roi.shape[0]), interpolation=cv2.INTER_AREA)
    # Outside the paper both channels fall to 0 together: the grey is premultiplied.
    alpha = warped[..., 1:2].astype(np.float32) / 255.0
    shade = (_PAPER_WHITE - _INK_BLACK) / 255.0 * warped[..., 0:1].astype(np.float32)
    out = np.clip(roi * (1.0 - alpha) + _INK_BLACK * alpha + shade + 0.5, 0, 255).astype(np.uint8)
    if mask is None:
        roi[...] = out
    else:
        roi[mask] = out[mask]


class Renderer:
    """Renders :class:`Performer` frames through ``camera``.

    Args:
        camera: the camera (size, intrinsics, distortion, pose in the world).
        performer: who is filmed.
        markers: the printed markers.
        degradations: image degradations.
    """

    def __init__(
        self,
        camera: CameraModel,
        performer: Performer,
        markers: MarkerSet | None = None,
        degradations: Degradations | None = None,
    ) -> None:
        self.camera = camera
        self.performer = performer
        self.markers = markers or MarkerSet()
        self.degradations = degradations or Degradations()
        rng = np.random.default_rng(self.degradations.seed)
        self._canvas = _canvas_for(camera)
        self._canvas.background = _background(camera, self._canvas, rng)
        self._lens_background = self._canvas.background
        if self._canvas.maps is not None:
            self._lens_background = cv2.remap(
                self._canvas.background, *self._canvas.maps, cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )  # fmt: skip
        self._textures = [np.dstack([t, np.full_like(t, 255)]) for t in self.markers.textures()]
        self._sizes = np.array(self.markers.sizes, dtype=float)
        self._paper = self.markers.paper_scale()
        self._light_phase = rng.uniform(0, 2 * np.pi, size=2)
        self._occluder_phase = float(rng.uniform(0, _OCCLUDER_PERIOD_S))
        w, h = camera.image_size
        if self.degradations.noise > 0:
            # Whole grey levels (the std grows by 1/12 grey level squared in variance).
            self._noise = np.round(
                rng.standard_normal((h + 64, w + 64, 3)) * self.degradations.noise
            ).astype(np.int16)
        self._cam_pos = camera.world_from_camera[:3, 3]

    def _to_canvas(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ideal (undistorted) canvas pixels (..., 2) and camera depth (...,)."""
        pc = self.camera.world_to_camera(points_world)
        z = pc[..., 2]
        k = self._canvas.matrix
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = pc[..., :2] / z[..., None] * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        return uv, z

    def _distance(self, point_world: np.ndarray) -> float:
        return float(np.linalg.norm(point_world - self._cam_pos))

    def _gain(self, t: float) -> float:
        """Brightness gain of the lighting change at ``t``: two slow seeded sinusoids."""
        amp = self.degradations.light
        if amp == 0:
            return 1.0
        p = self._light_phase
        return 1.0 + amp * (
            0.7 * math.sin(2 * math.pi * t / 7.0 + p[0])
            + 0.3 * math.sin(2 * math.pi * t / 2.3 + p[1])
        )

    def _occluder(self, t: float) -> np.ndarray:
        """World centre of the passing occluder disc at time ``t``: it sweeps across the view
        :data:`_OCCLUDER_DEPTH_M` in front of the camera once per :data:`_OCCLUDER_PERIOD_S`."""
        u = ((t + self._occluder_phase) % _OCCLUDER_PERIOD_S) / _OCCLUDER_PERIOD_S
        in_camera = np.array([-1.1 + 2.2 * u, 0.1 * math.sin(2 * math.pi * u), _OCCLUDER_DEPTH_M])
        return self.camera.camera_to_world(in_camera)

    def render(self, t: float) -> Rendering:
        """Render the performer at time ``t`` (seconds)."""
        dt = 1e-3
        pose = self.performer.pose(np.array([t - dt, t, t + dt]))
        cam = self.camera
        canvas = self._canvas.background.copy()
        labels = np.zeros(canvas.shape[:2], np.uint8)
        fx = self._canvas.matrix[0, 0]

        # Painter's order by distance from the camera centre; a marker lies on the surface of
        # its body parts (drawn over them) and wins against parts up to _MARKER_LEAD_M closer.
        items: list[tuple[float, str, int]] = []
        joints = pose.joints[1]
        joint_uv, joint_z = self._to_canvas(joints)
        capsule_keys = []
        for i, cap in enumerate(self.performer.capsules):
            capsule_keys.append(self._distance(0.5 * (joints[cap.a] + joints[cap.b])))
            if joint_z[cap.a] > 0.05 and joint_z[cap.b] > 0.05:
                items.append((capsule_keys[i], "capsule", i))
        centres = pose.marker_centres[1]
        rot = Rotation.from_quat(pose.marker_rotations[1]).as_matrix()
        outward = -rot[:, :, 2]
        facing = np.einsum("pi,pi->p", outward, self._cam_pos - centres) > 0
        black = marker_corners(centres, pose.marker_rotations[1], self._sizes)
        paper = marker_corners(centres, pose.marker_rotations[1], self._sizes * self._paper)
        paper_uv, paper_z = self._to_canvas(paper)
        black_uv, _ = self._to_canvas(black)
        drawn = facing & np.all(paper_z > 0.05, axis=1)
        for p in np.flatnonzero(drawn):
            hosts = min(capsule_keys[c] for c in self.performer.marker_hosts[p])
            key = min(self._distance(centres[p]) - _MARKER_LEAD_M, hosts - 1e-6)
            items.append((key, "marker", int(p)))
        occ = self._occluder(t) if self.degradations.occluder else None
        if occ is not None:
            items.append((self._distance(occ), "occluder", 0))
        items.sort(key=lambda it: -it[0])

        extents = []  # canvas boxes of everything drawn: the lens remaps only their union
        for _, kind, i in items:
            if kind == "capsule":
                cap = self.performer.capsules[i]
                r = fx * cap.radius / (0.5 * (joint_z[cap.a] + joint_z[cap.b]))
                ends = joint_uv[[cap.a, cap.b]]
                self._capsule(canvas, labels, ends[0], ends[1], r, _COLOURS[cap.part])
            elif kind == "marker":
                self._marker(canvas, paper_uv[i], i)
                cv2.fillConvexPoly(
                    labels, np.round(paper_uv[i] * 16).astype(np.int32), i + 1, cv2.LINE_8, 4
                )
                ends, r = paper_uv[i], 0.0
            else:
                assert occ is not None
                uv, z = self._to_canvas(occ)
                r = fx * _OCCLUDER_RADIUS_M / z
                ends = uv[None]
                self._capsule(canvas, labels, uv, uv, r, _COLOURS["occluder"])
            extents += [ends.min(axis=0) - r, ends.max(axis=0) + r]

        visible = self._visible(labels, black_uv, drawn)
        paper_px = cam.project(paper)
        image = canvas
        if self._canvas.maps is not None:
            image = self._through_lens(canvas, np.array(extents))
            for p in np.flatnonzero(drawn):
                self._marker_through_lens(image, labels, paper_uv[p], paper_px[p], int(p))
        if self.degradations.exposure > 0:
            ends = cam.project(pose.marker_centres[[0, 2]])
            velocity = (ends[1] - ends[0]) / (pose.t[2] - pose.t[0])
            self._motion_blur(image, velocity, paper_px, drawn)
        image = self._finish(image, t)
        corners = cam.project(black)
        return Rendering(image, float(t), corners, drawn, visible)

    def _through_lens(self, canvas: np.ndarray, extents: np.ndarray) -> np.ndarray:
        """The camera image of ``canvas``: the lens-mapped background with the part of the
        canvas inside ``extents`` (N, 2 canvas points) remapped through the exact lens map."""
        image = self._lens_background.copy()
        if extents.size == 0:
            return image
        ch, cw = canvas.shape[:2]
        lo = np.clip(extents.min(axis=0) - 2, 0, [cw - 1, ch - 1])
        hi = np.clip(extents.max(axis=0) + 2, 0, [cw - 1, ch - 1])
        # The image of the box's boundary bounds the image of the box.
        f = np.linspace(0.0, 1.0, 17)
        edge = np.concatenate(
            [np.stack([lo[0] + f * (hi[0] - lo[0]), np.full_like(f, y)], 1) for y in (lo[1], hi[1])]
            + [
                np.stack([np.full_like(f, x), lo[1] + f * (hi[1] - lo[1])], 1)
                for x in (lo[0], hi[0])
            ]
        )
        k = self._canvas.matrix
        rays = np.column_stack([(edge - k[:2, 2]) / [k[0, 0], k[1, 1]], np.ones(len(edge))])
        cam = self.camera
        px, _ = cv2.projectPoints(
            rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.matrix, cam.distortion
        )
        w, h = cam.image_size
        box = _roi(np.clip(px.reshape(-1, 2), -1, [w, h]), (h, w), pad=2)
        if box is None:
            return image
        x0, y0, x1, y1 = box
        m1, m2 = (m[y0:y1, x0:x1] for m in self._canvas.maps)  # type: ignore[union-attr]
        image[y0:y1, x0:x1] = cv2.remap(
            canvas, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        return image

    def _capsule(
        self,
        canvas: np.ndarray,
        labels: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        radius_px: float,
        colour: tuple[int, int, int],
    ) -> None:
        pa = tuple(np.round(a * 16).astype(int))
        pb = tuple(np.round(b * 16).astype(int))
        thick = max(1, round(2 * radius_px))
        if pa == pb:
            cv2.circle(canvas, pa, round(radius_px * 16), colour, -1, cv2.LINE_AA, 4)
            cv2.circle(labels, pa, round(radius_px * 16), 0, -1, cv2.LINE_8, 4)
        else:
            cv2.line(canvas, pa, pb, colour, thick, cv2.LINE_AA, 4)
            cv2.line(labels, pa, pb, 0, thick, cv2.LINE_8, 4)

    def _marker(self, canvas: np.ndarray, quad: np.ndarray, point: int) -> None:
        """Warp marker ``point``'s paper onto the canvas so its outer corners land on ``quad``
        (4, 2) canvas pixels (TL, TR, BR, BL), supersampled then box-filtered."""
        roi = _roi(quad, canvas.shape)
        if roi is None:
            return
        x0, y0, x1, y1 = roi
        s = _SUPERSAMPLE if max(x1 - x0, y1 - y0) <= 400 else 1
        # Canvas pixel x maps to supersampled ROI pixel s * (x - x0 + 0.5) - 0.5.
        dst = (s * (quad - [x0, y0] + 0.5) - 0.5).astype(np.float32)
        hmat = cv2.getPerspectiveTransform(self._texture_corners(point), dst)
        warped = cv2.warpPerspective(
            self._textures[point], hmat, (s * (x1 - x0), s * (y1 - y0)), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT, borderValue=0,
        )  # fmt: skip
        _composite(canvas[y0:y1, x0:x1], warped, s, None)

    def _marker_through_lens(
        self,
        image: np.ndarray,
        labels: np.ndarray,
        quad_canvas: np.ndarray,
        quad_image: np.ndarray,
        point: int,
    ) -> None:
        """Draw marker ``point`` straight into the distorted camera image: each camera pixel
        goes through the exact inverse lens map to the canvas, then through the inverse paper
        homography to the texture (so the paper's edges are not resampled); the texture
        coordinates are interpolated to the supersamples. Only where the marker was on top of
        the scene (canvas ``labels``) is it drawn."""
        roi = _roi(quad_image, image.shape, pad=3)
        if roi is None or self._canvas.ideal_maps is None:
            return
        x0, y0, x1, y1 = roi
        mx, my = (m[y0:y1, x0:x1] for m in self._canvas.ideal_maps)
        to_texture = np.linalg.inv(
            cv2.getPerspectiveTransform(
                self._texture_corners(point), quad_canvas.astype(np.float32)
            )
        )
        hx, hy, hw = (
            to_texture[r, 0] * mx + to_texture[r, 1] * my + to_texture[r, 2] for r in range(3)
        )
        tx, ty = (hx / hw).astype(np.float32), (hy / hw).astype(np.float32)
        s = _SUPERSAMPLE if max(x1 - x0, y1 - y0) <= 400 else 1
        if s > 1:
            # resize puts supersample j of pixel i at i + (j + 0.5) / s - 0.5, as wanted.
            size = (s * (x1 - x0), s * (y1 - y0))
            tx = cv2.resize(tx, size, interpolation=cv2.INTER_LINEAR)
            ty = cv2.resize(ty, size, interpolation=cv2.INTER_LINEAR)
        warped = cv2.remap(
            self._textures[point], tx, ty, cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT, borderValue=0,
        )  # fmt: skip
        on_top = cv2.remap(labels, mx, my, cv2.INTER_NEAREST) == point + 1
        _composite(image[y0:y1, x0:x1], warped, s, on_top)

    def _texture_corners(self, point: int) -> np.ndarray:
        """Outer corners of the paper texture in its own pixel coordinates (TL, TR, BR, BL)."""
        n = self._textures[point].shape[0]
        return np.array(
            [[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], np.float32
        )

    def _motion_blur(
        self, image: np.ndarray, velocity: np.ndarray, quads: np.ndarray, drawn: np.ndarray
    ) -> None:
        """Smear each drawn marker's neighbourhood along its image ``velocity`` (6, 2) px/s."""
        h, w = image.shape[:2]
        for p in np.flatnonzero(drawn & np.all(np.isfinite(quads), axis=(1, 2))):
            kernel = _motion_kernel(velocity[p], self.degradations.exposure)
            if kernel is None:
                continue
            r = kernel.shape[0] // 2 + 1
            x0, y0 = np.floor(quads[p].min(axis=0)).astype(int) - r
            x1, y1 = np.ceil(quads[p].max(axis=0)).astype(int) + r + 1
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
            if x1 > x0 and y1 > y0:
                roi = image[y0:y1, x0:x1]
                roi[...] = cv2.filter2D(roi, -1, kernel, borderType=cv2.BORDER_REPLICATE)

    def _visible(self, labels: np.ndarray, black_uv: np.ndarray, drawn: np.ndarray) -> np.ndarray:
        """Fraction of each black square's area where its marker ended on top, in the image."""
        x, y = black_uv[..., 0], black_uv[..., 1]
        area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))
        frac = np.zeros(N_POINTS)
        h, w = labels.shape
        for p in np.flatnonzero(drawn & (area > 0)):
            x0, y0 = np.clip(np.floor(black_uv[p].min(axis=0)).astype(int) - 1, 0, [w, h])
            x1, y1 = np.clip(np.ceil(black_uv[p].max(axis=0)).astype(int) + 2, 0, [w, h])
            if x1 <= x0 or y1 <= y0:
                continue
            square = np.zeros((y1 - y0, x1 - x0), np.uint8)
            corners = np.round((black_uv[p] - [x0, y0]) * 16).astype(np.int32)
            cv2.fillConvexPoly(square, corners, 1, cv2.LINE_8, 4)
            mine = (labels[y0:y1, x0:x1] == p + 1) & (square > 0)
            if self._canvas.in_frame is not None:
                mine &= self._canvas.in_frame[y0:y1, x0:x1]
            frac[p] = np.count_nonzero(mine) / area[p]
        return np.clip(frac, 0.0, 1.0)

    def _finish(self, canvas: np.ndarray, t: float) -> np.ndarray:
        """Defocus, lighting and sensor noise: the camera's image."""
        deg = self.degradations
        if deg.blur > 0:
            canvas = cv2.GaussianBlur(canvas, (0, 0), deg.blur)
        gain = self._gain(t)
        if gain != 1.0:
            canvas = cv2.convertScaleAbs(canvas, alpha=gain)
        if deg.noise == 0:
            return canvas
        h, w = canvas.shape[:2]
        # The noise crop depends only on the seed and the time: render(t) is a pure function.
        ox, oy = np.random.default_rng([deg.seed, round(t * 1e6)]).integers(0, 64, size=2)
        return cv2.add(canvas, self._noise[oy : oy + h, ox : ox + w], dtype=cv2.CV_8U)
