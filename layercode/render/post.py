"""From linear RGB + coverage to an 8-bit RGBA photo: background, blur, sensor noise."""

from __future__ import annotations

import numpy as np

from layercode.errors import LayerCodeError
from layercode.render.shade import linear_to_srgb, parse_color, srgb_to_linear


def finish_image(rgb_linear, alpha, background=None, blur: float = 0.0, noise: float = 0.0, rng=None) -> np.ndarray:
    """H×W×4 uint8 from linear RGB (H×W×3, straight colour) and coverage ``alpha`` (H×W, 0–1).

    ``background`` None keeps a transparent background (alpha = coverage), otherwise a colour the
    object is composited over (alpha 255). ``blur``: Gaussian sigma in px on the composited image;
    ``noise``: Gaussian noise standard deviation in 8-bit levels, drawn from ``rng``.
    """
    import cv2

    if blur < 0 or noise < 0:
        raise LayerCodeError("blur and noise must not be negative", "use 0 to switch them off")
    alpha = alpha.astype(np.float32)
    if background is None:
        premultiplied = rgb_linear * alpha[..., None]
        coverage = alpha
    else:
        back = srgb_to_linear(parse_color(background))
        premultiplied = rgb_linear * alpha[..., None] + back * (1 - alpha[..., None])
        coverage = np.ones_like(alpha)
    if blur > 0:
        premultiplied = cv2.GaussianBlur(premultiplied, (0, 0), blur)
        coverage = cv2.GaussianBlur(coverage, (0, 0), blur) if background is None else coverage
    straight = premultiplied / np.maximum(coverage, 1e-6)[..., None]
    color = linear_to_srgb(straight)
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        color = color + rng.normal(0.0, noise, color.shape).astype(np.float32)
    out = np.empty(alpha.shape + (4,), np.uint8)
    out[..., :3] = np.clip(np.rint(color), 0, 255)
    out[..., 3] = np.clip(np.rint(coverage * 255), 0, 255)
    if background is None:
        out[out[..., 3] == 0, :3] = 0
    return out
