"""Renderer one: the print warped into the image by homographies, as raster graphics does it.

For each marker group (:mod:`.footprint`) the frame is drawn band of rows by band of rows
(rolling shutter: each band at its own time; a band is as tall as lets the paper move at most
:data:`BAND_MOTION_PX` during its readout) and, inside a band, at :func:`exposure_samples`
instants spread over the exposure (motion blur: their mean). At each instant every marker is
drawn far to near: its bent sheet as :data:`STRIPS` flat strips, each strip of the printed
texture warped by its own homography onto a supersampled canvas (strips sum to a partition of
unity along their seams), glare added to the texture, then the fingertip as a disc; the canvas
is box-filtered down and lit. Defocus is a disc blur of the clip's circle of confusion over
the whole frame. Compare :mod:`.raycast`, which shares none of this.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .camera_response import exposed_background, illumination, row_times
from .footprint import camera_matrix, groups
from .paper import INK, PAPER, SKIN, bend, glare, half_extent
from .scene import ClipSpec

TEXELS_PER_CELL = 16
STRIPS = 8
"""Flat strips a bent sheet is drawn as (chord sag under 0.2 mm on a 12 cm marker at a 0.3 m
radius)."""
BAND_MOTION_PX = 1.0
EXPOSURE_STEP_PX = 1.0
"""Paper motion between two exposure instants, pixels."""
MAX_EXPOSURE_SAMPLES = 48
GLARE_GRID = 33


def exposure_samples(speed_px: float, exposure_s: float) -> int:
    return int(
        np.clip(math.ceil(speed_px * exposure_s / EXPOSURE_STEP_PX), 1, MAX_EXPOSURE_SAMPLES)
    )


def texture(table: np.ndarray) -> np.ndarray:
    """(N, N) float32 reflectance of the whole sheet (black square and quiet zone)."""
    cells = table.shape[0]
    ppc = TEXELS_PER_CELL
    square = cv2.resize(table, (cells * ppc, cells * ppc), interpolation=cv2.INTER_NEAREST)
    border = round(1.0 * ppc)
    return cv2.copyMakeBorder(square, *(border,) * 4, cv2.BORDER_CONSTANT, value=PAPER)


def _disc_kernel(radius: float) -> np.ndarray:
    r = math.ceil(radius) + 1
    y, x = np.mgrid[-r : r + 1, -r : r + 1].astype(np.float32)
    # Antialiased disc: coverage from the distance to the rim.
    k = np.clip(radius + 0.5 - np.sqrt(x**2 + y**2), 0.0, 1.0)
    return (k / k.sum()).astype(np.float32)


class WarpRenderer:
    """Draws a clip's frames; ``render(t)`` is (H, W) float32 relative radiance."""

    def __init__(self, spec: ClipSpec, tables: list[np.ndarray], background: np.ndarray) -> None:
        self.spec = spec
        self.tables = tables
        self.textures = [texture(t) for t in tables]
        self.background = background
        self.k = camera_matrix(spec)
        self.cells = tables[0].shape[0]

    def render(self, t: float) -> np.ndarray:
        spec = self.spec
        out = exposed_background(spec, self.background, t)
        glared = [self._glared_texture(m, t) for m in range(len(spec.tracks))]
        for g in groups(spec, t, self.cells):
            self._group(out, g.markers, g.box, g.speed_px, glared, t)
        if spec.defocus_px > 0.25:
            out = cv2.filter2D(
                out, -1, _disc_kernel(spec.defocus_px), borderType=cv2.BORDER_REPLICATE
            )
        return out

    def _glared_texture(self, m: int, t: float) -> np.ndarray:
        """Marker ``m``'s texture with its glare at time ``t`` (glare changes slowly)."""
        tex = self.textures[m]
        pr = self.spec.prints[m]
        if pr.glare <= 0:
            return tex
        p = half_extent(self.spec.size, self.cells)
        g = np.linspace(-p, p, GLARE_GRID)
        x, y = np.meshgrid(g, -g)
        pts, normals = bend(pr.curvature, x, y)
        rots, centres = self.spec.tracks[m].poses(np.array([t]))
        cam = pts @ rots[0].T + centres[0]
        spec_light = glare(pr, self.spec.light_dir, cam, normals @ rots[0].T)
        n = tex.shape[0]
        return tex + cv2.resize(spec_light, (n, n), interpolation=cv2.INTER_LINEAR)

    def _group(
        self,
        out: np.ndarray,
        markers: tuple[int, ...],
        box: tuple[int, int, int, int],
        speed: float,
        glared: list[np.ndarray],
        t: float,
    ) -> None:
        spec = self.spec
        x0, y0, x1, y1 = box
        row_speed = speed * spec.readout_s / max(spec.height - 1, 1)  # px per row of readout
        band = y1 - y0 if row_speed <= 0 else int(np.clip(BAND_MOTION_PX / row_speed, 2, y1 - y0))
        n_exp = exposure_samples(speed, spec.exposure_s)
        s = 4 if n_exp == 1 else 2
        xs = np.arange(x0, x1, dtype=np.float64)
        for b0 in range(y0, y1, band):
            b1 = min(b0 + band, y1)
            tb = float(row_times(spec, t, np.array([(b0 + b1 - 1) / 2]))[0])
            ys = np.arange(b0, b1, dtype=np.float64)
            bg = cv2.resize(
                self.background[b0:b1, x0:x1],
                (s * (x1 - x0), s * (b1 - b0)),
                interpolation=cv2.INTER_NEAREST,
            )
            acc = np.zeros((b1 - b0, x1 - x0), np.float32)
            for k in range(n_exp):
                tau = tb + spec.exposure_s * ((k + 0.5) / n_exp - 0.5)
                canvas = self._instant(bg.copy(), markers, (x0, b0), s, glared, tau)
                if s > 1:
                    canvas = cv2.resize(canvas, (x1 - x0, b1 - b0), interpolation=cv2.INTER_AREA)
                acc += canvas * illumination(spec, xs[None, :], ys[:, None], np.array(tau))
            out[b0:b1, x0:x1] = acc / n_exp

    def _instant(
        self,
        canvas: np.ndarray,
        markers: tuple[int, ...],
        origin: tuple[int, int],
        s: int,
        glared: list[np.ndarray],
        tau: float,
    ) -> np.ndarray:
        """Reflectance (plus glare) on the supersampled canvas at one instant."""
        spec = self.spec
        poses = [spec.tracks[m].poses(np.array([tau])) for m in markers]
        order = np.argsort([-p[1][0, 2] for p in poses])
        p = half_extent(spec.size, self.cells)
        # Canvas pixel of image point (u, v): s * (u - x0 + 0.5) - 0.5.
        to_canvas = np.array(
            [[s, 0, s * (0.5 - origin[0]) - 0.5], [0, s, s * (0.5 - origin[1]) - 0.5], [0, 0, 1]]
        )
        h, w = canvas.shape
        for i in order:
            m = markers[i]
            rot, centre = poses[i][0][0], poses[i][1][0]
            pr = spec.prints[m]
            tex = glared[m]
            n = tex.shape[0]
            strips = STRIPS if pr.curvature != 0 else 1
            colour = np.zeros_like(canvas)
            alpha = np.zeros_like(canvas)
            for j in range(strips):
                c0, c1 = round(j * n / strips), round((j + 1) * n / strips)
                xf = -p + 2 * p * np.array([c0, c1, c1, c0]) / n
                yf = np.array([p, p, -p, -p])
                pts, _ = bend(pr.curvature, xf, yf)
                cam = pts @ rot.T + centre
                img = cam @ self.k.T
                dst = (img[:, :2] / img[:, 2:3]) @ to_canvas[:2, :2].T + to_canvas[:2, 2]
                src = np.array(
                    [
                        [-0.5, -0.5],
                        [c1 - c0 - 0.5, -0.5],
                        [c1 - c0 - 0.5, n - 0.5],
                        [-0.5, n - 0.5],
                    ],
                    np.float32,
                )
                hm = cv2.getPerspectiveTransform(src, dst.astype(np.float32))
                piece = np.ascontiguousarray(tex[:, c0:c1])
                colour += cv2.warpPerspective(piece, hm, (w, h), flags=cv2.INTER_LINEAR)
                alpha += cv2.warpPerspective(
                    np.ones_like(piece), hm, (w, h), flags=cv2.INTER_LINEAR
                )
            canvas = canvas * (1.0 - np.clip(alpha, 0, 1)) + colour
            if pr.occluder_radius > 0:
                c = rot @ pr.occluder_centre + centre
                uv = (self.k @ c)[:2] / c[2]
                centre_px = to_canvas[:2, :2] @ uv + to_canvas[:2, 2]
                radius = s * self.k[0, 0] * pr.occluder_radius / c[2]
                disc = np.zeros((h, w), np.uint8)
                cv2.circle(
                    disc,
                    tuple(np.round(centre_px * 16).astype(int)),
                    round(radius * 16),
                    255,
                    -1,
                    cv2.LINE_AA,
                    4,
                )
                a = disc.astype(np.float32) / 255.0
                canvas = canvas * (1.0 - a) + SKIN * a
        return np.clip(canvas, INK * 0.5, None)
