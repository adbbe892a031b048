"""Renderer two: rays cast through a thin lens onto the bent sheet, as a path tracer does it.

Every pixel of a marker group's box (:mod:`.footprint`) gets :data:`SAMPLES` rays, stratified
over the pixel (4 x 4 cells, jittered) and, independently permuted, over the exposure; each
ray's time adds its row's rolling-shutter offset at its own sub-pixel row. Each ray leaves a
point of the lens aperture (uniform on the disc whose circle of confusion at the clip's
distance is the clip's defocus) toward the in-focus point of its pixel, is moved into every
marker's frame at the ray's own instant, meets the bent sheet analytically (Newton on the
sheet's height field), reads the printed cell it lands in exactly (no texture, no
interpolation), adds the Phong glare of the sheet's normal there, and is hidden by a nearer
fingertip sphere. A ray that meets nothing sees the background at its pixel. The mean of the
lit rays is the pixel. Compare :mod:`.warp`, which shares none of this.
"""

from __future__ import annotations

import numpy as np

from .camera_response import exposed_background, illumination, row_times
from .footprint import camera_matrix, groups
from .paper import SKIN, glare, intersect, reflectance
from .scene import ClipSpec

GRID = 3
SAMPLES = GRID * GRID


def _lens_radius(spec: ClipSpec) -> float:
    """Aperture radius (metres) giving the clip's circle of confusion at its distance:
    a point at depth z is smeared over radius f * A * |1 / z - 1 / F| pixels."""
    mis = abs(1.0 / spec.distance - 1.0 / spec.focus_m)
    return 0.0 if mis < 1e-6 else spec.defocus_px / (spec.focal_px * mis)


class RayCaster:
    """Draws a clip's frames; ``render(t)`` is (H, W) float32 relative radiance."""

    def __init__(self, spec: ClipSpec, tables: list[np.ndarray], background: np.ndarray) -> None:
        self.spec = spec
        self.tables = tables
        self.background = background
        self.k = camera_matrix(spec)
        self.cells = tables[0].shape[0]
        self.aperture = _lens_radius(spec)

    def render(self, t: float) -> np.ndarray:
        out = exposed_background(self.spec, self.background, t)
        rng = np.random.default_rng([self.spec.seed, self.spec.index, round(t * 1e6)])
        for g in groups(self.spec, t, self.cells):
            self._group(out, g.markers, g.box, t, rng)
        return out

    def _group(
        self,
        out: np.ndarray,
        markers: tuple[int, ...],
        box: tuple[int, int, int, int],
        t: float,
        rng: np.random.Generator,
    ) -> None:
        spec = self.spec
        x0, y0, x1, y1 = box
        h, w = y1 - y0, x1 - x0
        py, px = np.mgrid[y0:y1, x0:x1]
        n = h * w
        cell = np.arange(SAMPLES)
        sx = (cell % GRID + rng.uniform(size=(n, SAMPLES))) / GRID - 0.5
        sy = (cell // GRID + rng.uniform(size=(n, SAMPLES))) / GRID - 0.5
        order = np.argsort(rng.uniform(size=(n, SAMPLES)), axis=1)
        st = (order + rng.uniform(size=(n, SAMPLES))) / SAMPLES - 0.5
        x = (px.reshape(-1, 1) + sx).ravel()
        y = (py.reshape(-1, 1) + sy).ravel()
        tau = row_times(spec, t, y) + spec.exposure_s * st.ravel()
        f, cx, cy = self.k[0, 0], self.k[0, 2], self.k[1, 2]
        focus = spec.focus_m * np.column_stack([(x - cx) / f, (y - cy) / f, np.ones_like(x)])
        r = self.aperture * np.sqrt(rng.uniform(size=x.size))
        a = rng.uniform(0, 2 * np.pi, x.size)
        origin = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(x)])
        direction = focus - origin
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        best = np.full(x.size, np.inf)
        value = self.background[py, px].reshape(-1, 1).repeat(SAMPLES, axis=1).ravel()
        for m in markers:
            rots, centres = spec.tracks[m].poses(tau)
            pr = spec.prints[m]
            o_m = np.einsum("nji,nj->ni", rots, origin - centres)
            d_m = np.einsum("nji,nj->ni", rots, direction)
            hit_t, xf, yf = intersect(pr.curvature, o_m, d_m)
            refl = reflectance(self.tables[m], spec.size, xf, yf)
            hit = np.isfinite(hit_t) & np.isfinite(refl) & (hit_t < best)
            if np.any(hit):
                ka = pr.curvature * xf[hit]
                normal_m = np.column_stack([np.sin(ka), np.zeros_like(ka), np.cos(ka)])
                normal = np.einsum("nij,nj->ni", rots[hit], normal_m)
                point = origin[hit] + hit_t[hit, None] * direction[hit]
                value[hit] = refl[hit] + glare(pr, spec.light_dir, point, normal)
                best[hit] = hit_t[hit]
            if pr.occluder_radius > 0:
                c = np.einsum("nij,j->ni", rots, pr.occluder_centre) + centres
                oc = origin - c
                b = np.einsum("ni,ni->n", oc, direction)
                disc = b**2 - (np.einsum("ni,ni->n", oc, oc) - pr.occluder_radius**2)
                with np.errstate(invalid="ignore"):
                    t_occ = -b - np.sqrt(disc)
                finger = (disc > 0) & (t_occ > 0) & (t_occ < best)
                value[finger] = SKIN
                best[finger] = t_occ[finger]
        lit = value * illumination(spec, x, y, tau)
        out[y0:y1, x0:x1] = lit.reshape(h, w, SAMPLES).mean(axis=2)
