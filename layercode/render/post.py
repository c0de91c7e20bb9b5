"""From linear RGB + coverage to an 8-bit RGBA photo: background, blur, sensor noise."""

from __future__ import annotations

import numpy as np

from layercode.errors import LayerCodeError
from layercode.render.shade import linear_to_srgb, parse_color


def finish_image(rgb_linear, alpha, background=None, blur: float = 0.0, noise: float = 0.0, rng=None) -> np.ndarray:
    """H×W×4 uint8 from linear RGB (H×W×3, straight colour) and coverage ``alpha`` (H×W, 0–1).

    ``background`` None keeps a transparent background (alpha = coverage), otherwise a colour the
    object is composited over in sRGB (alpha 255), as an alpha-blended PNG would be. ``blur``: Gaussian sigma in px on the composited image;
    ``noise``: Gaussian noise standard deviation in 8-bit levels, drawn from ``rng``.
    """
    import cv2

    if blur < 0 or noise < 0:
        raise LayerCodeError("blur and noise must not be negative", "use 0 to switch them off")
    alpha = alpha.astype(np.float32)
    covered = alpha > 0
    color = np.zeros(alpha.shape + (3,), np.float32)
    color[covered] = linear_to_srgb(rgb_linear[covered])
    coverage = alpha
    if background is not None:
        back = np.asarray(parse_color(background), np.float32)
        color[~covered] = back
        partial = covered & (alpha < 1)
        share = alpha[partial][:, None]
        color[partial] = color[partial] * share + back * (1 - share)
        coverage = np.ones_like(alpha)
        if blur > 0:
            color = cv2.GaussianBlur(color, (0, 0), blur)
    elif blur > 0:
        premultiplied = cv2.GaussianBlur(color * alpha[..., None], (0, 0), blur)
        coverage = cv2.GaussianBlur(alpha, (0, 0), blur)
        color = premultiplied / np.maximum(coverage, 1e-6)[..., None]
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        color += rng.normal(0.0, noise, color.shape).astype(np.float32)
    out = np.empty(coverage.shape + (4,), np.uint8)
    out[..., :3] = np.clip(color + 0.5, 0, 255)
    out[..., 3] = np.clip(coverage * 255 + 0.5, 0, 255)
    if background is None:
        out[out[..., 3] == 0, :3] = 0
    return out
