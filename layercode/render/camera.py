"""Perspective pinhole camera looking at a part from (azimuth, elevation) about its print axis.

Directions are unit 3-vectors in the mesh's coordinates (mm). Pixel coordinates are continuous:
pixel (col, row) covers [col, col + 1) × [row, row + 1), row 0 at the top of the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from layercode.mesh import axis_index


@dataclass(frozen=True)
class Camera:
    position: np.ndarray  # (3,) mm
    forward: np.ndarray  # (3,) unit, viewing direction
    right: np.ndarray  # (3,) unit, image +col
    up: np.ndarray  # (3,) unit, image -row
    focal_px: float
    width: int
    height: int

    @property
    def centre(self) -> tuple[float, float]:
        return self.width / 2.0, self.height / 2.0


def axis_frame(axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, a): the print axis ``a`` and two unit vectors across it, right-handed (u × v = a)."""
    i = axis_index(axis)
    eye = np.eye(3)
    return eye[(i + 1) % 3], eye[(i + 2) % 3], eye[i]


def view_vectors(axis: str, azimuth_deg: float, elevation_deg: float):
    """(towards_camera, image_up) unit vectors for a view about the print ``axis``.

    Elevation 0 looks perpendicular to the print axis (layers appear horizontal, the axis points
    up in the image); elevation 90 looks down the axis from above. Azimuth turns about the axis,
    0 = from the +u side (+x for axis z).
    """
    u, v, a = axis_frame(axis)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    horizontal = np.cos(az) * u + np.sin(az) * v
    towards = np.cos(el) * horizontal + np.sin(el) * a
    up = np.cos(el) * a - np.sin(el) * horizontal
    return towards, up


def frame_camera(points, axis: str, view: tuple[float, float], size: tuple[int, int],
                 fov_deg: float = 30.0, fill: float = 0.85, iterations: int = 4) -> Camera:
    """A camera that looks at ``points`` (N×3 mm) from ``view`` so they fill ``fill`` of the image.

    ``fov_deg`` is the vertical field of view; the camera distance is chosen so the object's
    projection spans ``fill`` of the width or height (whichever is tighter), centred.
    """
    points = np.asarray(points, float)
    width, height = int(size[0]), int(size[1])
    towards, up = view_vectors(axis, *view)
    forward = -towards
    right = np.cross(forward, up)
    focal = (height / 2.0) / np.tan(np.radians(fov_deg) / 2.0)
    tan_x, tan_y = (width / 2.0) / focal, (height / 2.0) / focal
    target = (points.min(axis=0) + points.max(axis=0)) / 2.0
    for _ in range(iterations):
        rel = points - target
        x, y, s = rel @ right, rel @ up, rel @ towards
        distance = max(np.max(s + np.abs(x) / (fill * tan_x)), np.max(s + np.abs(y) / (fill * tan_y)))
        depth = distance - s
        px, py = x / depth, y / depth
        shift_x, shift_y = (px.max() + px.min()) / 2.0, (py.max() + py.min()) / 2.0
        target = target + distance * (shift_x * right + shift_y * up)
    rel = points - target
    x, y, s = rel @ right, rel @ up, rel @ towards
    distance = max(np.max(s + np.abs(x) / (fill * tan_x)), np.max(s + np.abs(y) / (fill * tan_y)))
    return Camera(target + distance * towards, forward, right, up, float(focal), width, height)


def pixel_rays(camera: Camera, cols, rows) -> np.ndarray:
    """Unit ray directions (N×3, float32) through continuous pixel coordinates ``cols``, ``rows``."""
    cx, cy = camera.centre
    cols = np.asarray(cols, np.float32)[:, None]
    rows = np.asarray(rows, np.float32)[:, None]
    forward = (camera.forward * camera.focal_px).astype(np.float32)
    dirs = forward + (cols - cx) * camera.right.astype(np.float32) - (rows - cy) * camera.up.astype(np.float32)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return dirs


def project(camera: Camera, points) -> np.ndarray:
    """Continuous pixel coordinates (N×2: col, row) of 3-D ``points`` (N×3 mm)."""
    rel = np.asarray(points, float) - camera.position
    depth = rel @ camera.forward
    cx, cy = camera.centre
    cols = cx + camera.focal_px * (rel @ camera.right) / depth
    rows = cy - camera.focal_px * (rel @ camera.up) / depth
    return np.stack([cols, rows], axis=-1)


def sphere_views(count: int = 30, max_abs_elevation: float = 75.0) -> list[tuple[float, float]]:
    """``count`` (azimuth, elevation) views spread evenly over the sphere (a Fibonacci lattice),
    skipping the caps within 90 − ``max_abs_elevation`` degrees of the print axis, as the paper
    drops the views looking along the print direction."""
    golden = np.pi * (3.0 - np.sqrt(5.0))
    limit = np.sin(np.radians(max_abs_elevation))
    views = []
    for i in range(count):
        z = limit * (1 - 2 * (i + 0.5) / count)
        views.append((float(np.degrees(i * golden) % 360.0), float(np.degrees(np.arcsin(z)))))
    return views
