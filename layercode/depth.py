"""Depth from a decoded tag (paper §4.4 and Appendix B).

The boundary between two coding layers lies in a plane ``z = height`` of the print (world
frame: print axis = +Z, the table at z = 0). With the camera's intrinsics ``K`` and its pose
(``R``, ``t``: world -> camera, ``x_cam = R x_world + t``), each boundary pixel's ray meets its
plane at one point: the pixel's 3D position and its depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from layercode.errors import LayerCodeError


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: ``K`` 3×3 intrinsics (pixels), ``R`` 3×3 and ``t`` (mm) world -> camera."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in world coordinates (mm): q = -Rᵀ t."""
        return -self.R.T @ np.asarray(self.t, float)


def boundary_heights(units: list[float], h_mm: float, base_mm: float = 0.0) -> np.ndarray:
    """Heights (mm) of the boundaries after each layer of a decoded run of coding layers.

    ``units`` are the layers' thicknesses in units of h (1, M or N, as decoded), bottom first;
    ``base_mm`` is the height of the first layer's lower boundary.
    """
    if h_mm <= 0:
        raise LayerCodeError(f"h must be positive (got {h_mm})")
    return base_mm + h_mm * np.cumsum(np.asarray(units, float))


def rays(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """World-frame ray directions v = Rᵀ K⁻¹ [u, v, 1]ᵀ for (n, 2) pixel coordinates (x, y)."""
    pixels = np.asarray(pixels, float)
    homogeneous = np.column_stack([pixels, np.ones(len(pixels))])
    return (camera.R.T @ np.linalg.solve(camera.K, homogeneous.T)).T


def intersect_planes(camera: Camera, pixels: np.ndarray, heights_mm: np.ndarray) -> np.ndarray:
    """(n, 3) world points where each pixel's ray meets the plane z = its height (Eq. 7–8)."""
    directions = rays(camera, pixels)
    q = camera.centre
    heights = np.asarray(heights_mm, float)
    dz = directions[:, 2]
    if np.any(np.abs(dz) < 1e-12):
        raise LayerCodeError("a pixel's ray is parallel to the layer planes",
                             "the camera looks exactly along the layers; tilt it")
    lam = (heights - q[2]) / dz
    if np.any(lam <= 0):
        raise LayerCodeError("some layer planes lie behind the camera",
                             "check the camera pose (R, t) and the layer heights")
    return q + lam[:, None] * directions


def depth_map(camera: Camera, pixels: np.ndarray, heights_mm: np.ndarray) -> np.ndarray:
    """Depth (mm along the optical axis) of each pixel's point."""
    points = intersect_planes(camera, pixels, heights_mm)
    return (camera.R @ points.T).T[:, 2] + np.asarray(camera.t, float)[2]
