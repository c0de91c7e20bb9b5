"""Shading model: Blinn-Phong key light with cast shadows, an unshadowed fill light from the camera
and ambient light. Computations are in linear RGB (0–1); colours come in and go out as sRGB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from layercode.errors import LayerCodeError


@dataclass(frozen=True)
class Lighting:
    """Light setup. ``key_direction`` = (azimuth, elevation) in degrees relative to the camera:
    (0, 0) shines from the camera, negative azimuth from the left, positive elevation from above."""

    key_direction: tuple[float, float] = (-35.0, 40.0)
    key: float = 0.85
    fill: float = 0.25
    ambient: float = 0.12
    specular: float = 0.25
    shininess: float = 40.0
    shadows: bool = True


def parse_color(color) -> tuple[int, int, int]:
    """An sRGB colour as (r, g, b) 0–255 from ``"#rrggbb"`` or a 3-sequence of 0–255 numbers."""
    if isinstance(color, str):
        text = color.strip().lstrip("#")
        if len(text) == 6:
            try:
                return tuple(int(text[i:i + 2], 16) for i in (0, 2, 4))
            except ValueError:
                pass
        raise LayerCodeError(f"cannot read colour {color!r}", "write colours as #rrggbb, e.g. #d9807d")
    values = tuple(float(c) for c in color)
    if len(values) != 3 or not all(0 <= c <= 255 for c in values):
        raise LayerCodeError(f"colour {color!r} is not three values 0–255", "write colours as #rrggbb")
    return tuple(int(round(c)) for c in values)


def srgb_to_linear(values) -> np.ndarray:
    c = np.asarray(values, np.float32) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


_LUT_SIZE = 1 << 14
_SRGB_LUT = None


def linear_to_srgb(values) -> np.ndarray:
    """Linear 0–1 → sRGB 0–255 float32 (not rounded), via a 16k-entry table."""
    global _SRGB_LUT
    if _SRGB_LUT is None:
        c = np.linspace(0.0, 1.0, _LUT_SIZE)
        _SRGB_LUT = (255.0 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)).astype(np.float32)
    c = np.clip(np.asarray(values, np.float32), 0.0, 1.0)
    return _SRGB_LUT[(c * (_LUT_SIZE - 1) + 0.5).astype(np.int32)]


def light_vector(lighting: Lighting, camera) -> np.ndarray:
    """Unit vector from the surface towards the key light, in world coordinates."""
    az, el = np.radians(lighting.key_direction)
    towards = -camera.forward
    vector = np.cos(el) * (np.cos(az) * towards + np.sin(az) * camera.right) + np.sin(el) * camera.up
    return (vector / np.linalg.norm(vector)).astype(np.float32)


def blinn_phong(albedo, normal, ray_dir, lit, light, lighting: Lighting) -> np.ndarray:
    """Linear RGB (M×3) of surface points with ``albedo`` (linear), unit ``normal`` facing the
    camera, viewing ``ray_dir``, ``lit`` = not in shadow of the key light at ``light``."""
    n_dot_l = np.clip(normal @ light, 0.0, None)
    n_dot_v = np.clip(-np.einsum("ij,ij->i", normal, ray_dir), 0.0, None)
    key = lighting.key * n_dot_l * lit
    diffuse = lighting.ambient + lighting.fill * n_dot_v + key
    half = light[None, :] - ray_dir
    half /= np.maximum(np.linalg.norm(half, axis=1, keepdims=True), 1e-12)
    highlight = lighting.specular * np.clip(np.einsum("ij,ij->i", normal, half), 0.0, None) ** lighting.shininess
    highlight *= lit * (n_dot_l > 0)
    return albedo * diffuse[:, None] + highlight[:, None]
