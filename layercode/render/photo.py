"""Synthetic photos of a part printed in two (or more) colours, banded along its print axis.

A band's colour comes from the hit point's part-local height along the print axis (0 = the part's
lowest point), so the mesh is never cut. Pipeline: frame a perspective camera, cast one ray per
pixel, re-sample pixels on silhouettes / band / shadow / crease edges with n×n jittered rays,
shade (Blinn-Phong + shadow rays), then optional blur and sensor noise.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from layercode.errors import LayerCodeError
from layercode.mesh import axis_index
from layercode.render.camera import Camera, frame_camera, pixel_rays, project
from layercode.render.post import finish_image
from layercode.render.shade import Lighting, blinn_phong, light_vector, parse_color, srgb_to_linear
from layercode.render.trace import tracer_for

CHUNK = 1 << 18
THREADS = max(1, min(4, os.cpu_count() or 1))
INSIDE_MM = 1e-3

# sRGB colours close to the LayerCode authors' renders (shared/data/paper/renders).
PINK_RED = (224, 120, 116)
GREY_BLUE = (112, 114, 140)
DEFAULT_COLORS = {"black": GREY_BLUE, "white": PINK_RED}


@dataclass
class RenderResult:
    """``rgba``: H×W×4 uint8 photo; ``labels``: H×W int16 band index seen at each pixel centre
    (-1 = background); ``camera``: the camera used (see ``layercode.render.project``)."""

    rgba: np.ndarray
    labels: np.ndarray
    camera: Camera


def _size(size) -> tuple[int, int]:
    if np.isscalar(size):
        size = (size, size)
    width, height = int(size[0]), int(size[1])
    if not (1 <= width <= 16384 and 1 <= height <= 16384):
        raise LayerCodeError(f"image size {width}×{height} is out of range", "use 1–16384 pixels per side")
    return width, height


class _Scene:
    """Everything needed to shade a batch of rays."""

    def __init__(self, mesh, edges, band_colors, axis, camera, lighting, smooth_angle_deg):
        self.tracer = tracer_for(mesh, smooth_angle_deg)
        self.camera = camera
        self.axis = axis_index(axis)
        self.low = float(np.asarray(mesh.vertices)[:, self.axis].min())
        self.edges = np.asarray(edges, float)
        self.albedo = srgb_to_linear([parse_color(c) for c in band_colors])
        self.lighting = lighting
        self.light = light_vector(lighting, camera)
        self.offset = 2e-5 * self.tracer.scale + 1e-4
        self.eye_local = (camera.position - self.tracer.origin).astype(np.float32)
        self.low_local = self.low - self.tracer.origin[self.axis]

    def shade(self, cols, rows):
        """Per ray: linear RGB (N×3), band (N, -1 = miss), lit (N), depth (N), normal (N×3)."""
        count = len(cols)
        out = (np.zeros((count, 3), np.float32), np.full(count, -1, np.int16), np.zeros(count, bool),
               np.zeros(count, np.float32), np.zeros((count, 3), np.float32))
        parts = [slice(start, min(start + CHUNK, count)) for start in range(0, count, CHUNK)]
        if len(parts) > 1 and THREADS > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(THREADS) as pool:
                list(pool.map(lambda part: self._shade_part(cols, rows, part, out), parts))
        else:
            for part in parts:
                self._shade_part(cols, rows, part, out)
        return out

    def _shade_part(self, cols, rows, part, out):
        rgb, band, lit, depth, normal_out = out
        dirs = pixel_rays(self.camera, cols[part], rows[part])
        hits = self.tracer.first_hits(self.camera.position, dirs)
        rows_hit = np.flatnonzero(hits.face >= 0)
        if not len(rows_hit):
            return
        d = dirs[rows_hit]
        t = hits.distance[rows_hit]
        points = self.eye_local + t[:, None] * d  # relative to the mesh centre: float32 stays exact
        outward = self.tracer.face_normals[hits.face[rows_hit]]
        flip = np.where(np.einsum("ij,ij->i", outward, d) > 0, -1.0, 1.0).astype(np.float32)[:, None]
        face_normal = outward * flip
        normal = self.tracer.shading_normals(hits, rows_hit) * flip
        normal = np.where(np.einsum("ij,ij->i", normal, d)[:, None] > 0, face_normal, normal)
        # look the colour up just inside the material: a top face at a band edge belongs to
        # the band below it, a bottom face to the band above (as printed)
        height = points[:, self.axis] - self.low_local - INSIDE_MM * outward[:, self.axis]
        index = np.clip(np.searchsorted(self.edges, height, side="right") - 1, 0, len(self.albedo) - 1)
        visible = np.ones(len(rows_hit), bool)
        if self.lighting.shadows:
            # faces turned away from the light are dark through n·l already; no ray from them
            # (it would hit its own face and put a faceted edge on smooth terminators)
            facing = np.flatnonzero(face_normal @ self.light > 0)
            shadow_origins = points[facing] + self.offset * face_normal[facing]
            shadow_dirs = np.broadcast_to(self.light, shadow_origins.shape)
            visible[facing] = ~self.tracer.occluded(shadow_origins, shadow_dirs, local=True)
        target = rows_hit + part.start
        rgb[target] = blinn_phong(self.albedo[index], normal, d, visible, self.light, self.lighting)
        band[target] = index
        lit[target] = visible
        depth[target] = t
        normal_out[target] = normal


MAX_ANTIALIAS = 8  # 64 rays per edge pixel


def check_render_options(view, fov_deg, antialias, noise, blur, seed) -> None:
    """Refuse a view, field of view (degrees), antialias, noise, blur or seed ``render`` cannot use."""
    if not all(np.isfinite(v) for v in view) or not -90.0 <= view[1] <= 90.0:
        raise LayerCodeError(f"view (azimuth, elevation) = {tuple(view)} degrees is not a direction",
                             "give finite degrees with elevation within -90..90, e.g. 30,15")
    if not 0.0 < fov_deg < 180.0:
        raise LayerCodeError(f"field of view {fov_deg} degrees is out of range",
                             "use more than 0 and less than 180 degrees, e.g. 30")
    if int(antialias) != antialias or not 1 <= antialias <= MAX_ANTIALIAS:
        raise LayerCodeError(f"antialias {antialias} is out of range",
                             f"use 1 (off) to {MAX_ANTIALIAS} rays per side of an edge pixel, e.g. 3")
    if not (np.isfinite(noise) and np.isfinite(blur)):
        raise LayerCodeError("blur and noise must be finite numbers", "use 0 to switch them off")
    if int(seed) != seed or seed < 0:
        raise LayerCodeError(f"seed {seed} is not a whole number ≥ 0", "e.g. --seed 0")


def _edge_pixels(band, lit, depth, normal, focal_px) -> np.ndarray:
    """Pixels next to a change of coverage, band, shadow, depth jump (> 8 pixel footprints) or
    crease (normals > ~25° apart) with a 4-neighbour."""
    flags = np.zeros(band.shape, bool)
    footprint = np.maximum(depth, 1e-6) / focal_px
    for lo, hi in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                   ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        both = (band[lo] >= 0) & (band[hi] >= 0)
        jump = (np.abs(depth[lo] - depth[hi]) > 8 * footprint[lo]) | \
            (np.einsum("...k,...k->...", normal[lo], normal[hi]) < 0.9)
        differ = (band[lo] != band[hi]) | (lit[lo] != lit[hi]) | (both & jump)
        flags[lo] |= differ
        flags[hi] |= differ
    return flags


def _object_window(camera: Camera, mesh):
    """(rows, cols) slices of the pixels the mesh can cover, None if none; the whole image if
    part of the mesh is behind the camera."""
    rel = np.asarray(mesh.vertices, float) - camera.position
    if np.any(rel @ camera.forward <= 0):
        return slice(0, camera.height), slice(0, camera.width)
    pixels = project(camera, mesh.vertices)
    c0, r0 = np.floor(pixels.min(axis=0)).astype(int) - 1
    c1, r1 = np.ceil(pixels.max(axis=0)).astype(int) + 1
    c0, c1 = max(c0, 0), min(c1, camera.width)
    r0, r1 = max(r0, 0), min(r1, camera.height)
    if c0 >= c1 or r0 >= r1:
        return None
    return slice(r0, r1), slice(c0, c1)


def render(mesh, edges_mm, band_colors, axis: str = "z", view: tuple[float, float] = (30.0, 15.0),
           size=1024, *, fov_deg: float = 30.0, fill: float = 0.85, background=None,
           antialias: int = 3, smooth_angle_deg: float = 30.0, lighting: Lighting | None = None,
           noise: float = 0.0, blur: float = 0.0, seed: int = 0, camera: Camera | None = None) -> RenderResult:
    """Render ``mesh`` banded along ``axis`` and return a ``RenderResult``.

    ``edges_mm``: sorted band boundaries, K + 1 part-local heights in mm (0 = the part's lowest
    point along ``axis``); band k covers [edges[k], edges[k+1]) and has colour ``band_colors[k]``
    (``"#rrggbb"`` or (r, g, b) 0–255). Points below the first / above the last edge take the
    first / last band's colour. ``view`` = (azimuth, elevation) in degrees about the print axis
    (elevation 0 looks across the layers). ``size`` = (width, height) px or one number.
    ``fov_deg``: vertical field of view; the object fills ``fill`` of the frame. ``background``:
    None = transparent, else a colour. ``antialias``: n for n×n jittered rays at edge pixels
    (1 = off). ``smooth_angle_deg``: normals are smoothed across edges flatter than this (0 = flat
    faces). ``noise``: Gaussian sensor noise, standard deviation in 8-bit levels; ``blur``:
    Gaussian blur sigma in px; both seeded by ``seed``. ``camera``: use this camera (its size
    wins over ``size``; ``view``, ``fov_deg`` and ``fill`` are then ignored).
    """
    width, height = _size(size)
    check_render_options(view, fov_deg, antialias, noise, blur, seed)
    edges = np.asarray(edges_mm, float)
    if edges.ndim != 1 or len(edges) != len(band_colors) + 1 or len(edges) < 2:
        raise LayerCodeError("band edges must be one more than band colours (K + 1 and K, K ≥ 1)",
                             "pass the start of every band plus the end of the last")
    if np.any(np.diff(edges) < 0):
        raise LayerCodeError("band edges are not sorted", "give band boundaries from bottom to top")
    if len(mesh.faces) == 0:
        raise LayerCodeError("the mesh has no faces", "give a mesh with triangles")
    lighting = lighting or Lighting()
    if camera is None:
        camera = frame_camera(np.asarray(mesh.vertices), axis, view, (width, height), fov_deg, fill)
    width, height = camera.width, camera.height
    scene = _Scene(mesh, edges, band_colors, axis, camera, lighting, smooth_angle_deg)
    shape = (height, width)
    rgb = np.zeros(shape + (3,), np.float32)
    band = np.full(shape, -1, np.int16)
    lit = np.zeros(shape, bool)
    depth = np.zeros(shape, np.float32)
    normal = np.zeros(shape + (3,), np.float32)
    window = _object_window(camera, mesh)
    if window is not None:
        rows, cols = np.mgrid[window]
        traced = scene.shade(cols.ravel() + 0.5, rows.ravel() + 0.5)
        for whole, part in zip((rgb, band, lit, depth, normal), traced):
            whole[window] = part.reshape(whole[window].shape)
    alpha = (band >= 0).astype(np.float32)
    rng = np.random.default_rng(seed)
    n = int(antialias)
    if n > 1:
        edge = _edge_pixels(band, lit, depth, normal, camera.focal_px)
        ey, ex = np.nonzero(edge)
        if len(ey):
            grid = (np.arange(n * n) % n, np.arange(n * n) // n)
            jitter = rng.random((len(ey), n * n, 2))
            sub_x = ex[:, None] + (grid[0][None, :] + jitter[..., 0]) / n
            sub_y = ey[:, None] + (grid[1][None, :] + jitter[..., 1]) / n
            sub_rgb, sub_band, *_ = scene.shade(sub_x.ravel(), sub_y.ravel())
            covered = (sub_band >= 0).reshape(len(ey), n * n)
            coverage = covered.mean(axis=1)
            summed = (sub_rgb.reshape(len(ey), n * n, 3) * covered[..., None]).sum(axis=1)
            rgb[ey, ex] = summed / np.maximum(covered.sum(axis=1), 1)[:, None]
            alpha[ey, ex] = coverage
    rgba = finish_image(rgb, alpha, background=background, blur=blur, noise=noise, rng=rng)
    return RenderResult(rgba, band, camera)


def render_photo(mesh, boundaries_mm, colors, axis: str = "z", view=(30.0, 15.0), size=1024, **options) -> np.ndarray:
    """Like ``render`` but returns only the H×W×4 RGBA uint8 image."""
    return render(mesh, boundaries_mm, colors, axis, view, size, **options).rgba


def _field(layer, name):
    return layer[name] if isinstance(layer, dict) else getattr(layer, name)


def plan_bands(plan, colors=None) -> tuple[np.ndarray, list]:
    """(edges_mm, band colours) of a ``LayerPlan``; ``colors`` maps "black"/"white" to colours."""
    palette = dict(DEFAULT_COLORS)
    palette.update(colors or {})
    layers = list(plan.layers)
    if not layers:
        raise LayerCodeError("the plan has no layers", "make the plan with layercode.plan.make_plan")
    edges = [float(_field(layer, "start")) for layer in layers] + [float(_field(layer, "end")) for layer in layers[-1:]]
    try:
        band_colors = [palette[_field(layer, "color")] for layer in layers]
    except KeyError as exc:
        raise LayerCodeError(f"no colour given for plan colour {exc.args[0]!r}", "pass colors={'black': ..., 'white': ...}") from None
    return np.asarray(edges), band_colors


def check_plan_fits(mesh, plan) -> None:
    """Refuse a plan made for a different part height than ``mesh`` has along the plan's axis."""
    i = axis_index(plan.axis)
    vertices = np.asarray(mesh.vertices)[:, i]
    part = float(vertices.max() - vertices.min())
    planned = float(plan.height_mm)
    if abs(part - planned) > 0.01 * part + 0.05:
        raise LayerCodeError(
            f"the plan is for a {planned:.2f} mm tall part but the mesh is {part:.2f} mm along {plan.axis}",
            "make the plan with the mesh's height along the same axis",
        )


def render_plan(mesh, plan, view=(30.0, 15.0), size=1024, *, colors=None, **options) -> np.ndarray:
    """RGBA uint8 photo of ``mesh`` tagged with ``plan`` (a ``LayerPlan``), banded along ``plan.axis``.

    ``colors`` maps the plan's colours to sRGB (default: black = grey-blue, white = pinkish red);
    other options as for ``render``. For labels and the camera use ``render_plan_result``.
    """
    return render_plan_result(mesh, plan, view, size, colors=colors, **options).rgba


def render_plan_result(mesh, plan, view=(30.0, 15.0), size=1024, *, colors=None, **options) -> RenderResult:
    """Like ``render_plan`` but returns the full ``RenderResult`` (labels = plan layer index)."""
    check_plan_fits(mesh, plan)
    edges, band_colors = plan_bands(plan, colors)
    return render(mesh, edges, band_colors, plan.axis, view, size, **options)
