"""Synthetic photos of LayerCode-tagged parts (Embree ray casting, own shading).

Main entry points: ``render_plan(mesh, plan, view, size, ...)`` → RGBA uint8;
``render(mesh, edges_mm, colors, axis, view, size, ...)`` → ``RenderResult``; ``project(camera, points)``.
See docs/rendering.md.
"""

from layercode.render.camera import Camera, frame_camera, pixel_rays, project, sphere_views, view_vectors
from layercode.render.photo import (
    DEFAULT_COLORS,
    GREY_BLUE,
    PINK_RED,
    RenderResult,
    check_plan_fits,
    check_render_options,
    plan_bands,
    render,
    render_photo,
    render_plan,
    render_plan_result,
)
from layercode.render.shade import Lighting, parse_color

__all__ = [
    "Camera", "DEFAULT_COLORS", "GREY_BLUE", "Lighting", "PINK_RED", "RenderResult", "check_plan_fits",
    "check_render_options", "frame_camera", "parse_color", "pixel_rays", "plan_bands", "project", "render",
    "render_photo", "render_plan", "render_plan_result", "sphere_views", "view_vectors",
]
