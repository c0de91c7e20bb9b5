"""Image stages before the graph: object mask, highlight/shadow rejection, black/white labels.

Labels are ``uint8``: 0 = not used (background, highlight, shadow), 1 = "black" (the darker
material), 2 = "white". Colours are clustered per image by a two-component Gaussian mixture
on shading-invariant chromaticities fitted on a pixel sample, so no fixed thresholds are needed.
Grey images (no chroma) are clustered on lightness after removing the slow shading.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

UNUSED, BLACK, WHITE = 0, 1, 2

_c = np.arange(256, dtype=np.float64) / 255.0
_LINEAR = np.where(_c <= 0.04045, _c / 12.92, ((_c + 0.055) / 1.055) ** 2.4).astype(np.float32)
"""sRGB code value → linear light (0–1)."""
del _c


def lightness(rgb: np.ndarray) -> np.ndarray:
    """Lightness 0–100 (float32) from RGB uint8 (the luma of ITU-R BT.601)."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) * np.float32(100.0 / 255.0)


@dataclass(frozen=True)
class Background:
    """The background of a photo without alpha: its colour (RGB), the colour distance (max
    over channels, grey levels) above which a pixel is the object, ``flood``: the object
    is also every pixel that the background does not reach (:func:`background_region`), and
    ``ramp``: where the table is lit unevenly, its colour per channel as a quadratic in the
    photo's pixel coordinates (:func:`fit_ramp`; None: one colour everywhere)."""

    colour: tuple[float, float, float]
    threshold: float
    flood: bool = False
    ramp: tuple | None = None


HALO_PX = 16
"""How far JPEG ringing reaches from an edge (file px): one 16 × 16 block of 4:2:0 colour."""
RAMP_SPREAD = 10.0
"""The border's spread (levels, 99th percentile) above which the table's colour is fitted as a ramp."""
RAMP_GAIN = 2.0
"""The ramp is used where it leaves at most 1/``RAMP_GAIN`` of the border's spread."""
DARK_BACKGROUND = 48
"""A border colour whose brightest channel is below this (levels) is dark: the flood is gated there."""


@functools.cache
def _blas():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread():
    """A context in which BLAS runs on one thread. Its threads gain nothing on products as
    small as the table's ramp and, on a busy machine, wait for each other many times longer
    than the product takes (each output element is summed by one thread either way: the
    same numbers)."""
    return _blas().limit(limits=1, user_api="blas")


def _border(image: np.ndarray) -> np.ndarray:
    """The pixels of the image border (top, bottom, left and right rows), in that order."""
    return np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])


def _coordinates(count: int, scale: float, origin: float = 0.0) -> np.ndarray:
    """The centres of ``count`` pixels along one axis in photo px / 1000 (``scale``: this
    image's px per photo px; ``origin``: its first pixel's edge in photo px)."""
    return (origin + (np.arange(count) + 0.5) / scale - 0.5) / 1000.0


def _border_terms(shape: tuple[int, int], scale: float) -> np.ndarray:
    """The ramp's terms (1, x, y, x², y², x·y) at the border pixels, in :func:`_border`'s order."""
    h, w = shape
    x, y = _coordinates(w, scale), _coordinates(h, scale)
    xs = np.concatenate([x, x, np.full(h, x[0]), np.full(h, x[-1])])
    ys = np.concatenate([np.full(w, y[0]), np.full(w, y[-1]), y, y])
    return np.stack([np.ones_like(xs), xs, ys, xs * xs, ys * ys, xs * ys], 1)


def fit_ramp(rgb: np.ndarray, scale: float = 1.0, keep: float = 0.8) -> np.ndarray:
    """Coefficients (6×3) of the table's colour per channel as a + b·x + c·y + d·x² + e·y² +
    f·x·y over the image border (x, y in photo px / 1000): least squares, then again on the
    ``keep`` share of border pixels it fits best (an object or shadow touching the border)."""
    terms, values = _border_terms(rgb.shape[:2], scale), _border(rgb).astype(np.float64)
    with _one_blas_thread():
        coef = np.linalg.lstsq(terms, values, rcond=None)[0]
        residual = np.abs(terms @ coef - values).max(1)
        best = residual <= np.quantile(residual, keep)
        return np.linalg.lstsq(terms[best], values[best], rcond=None)[0]


def background_colour(background: Background, shape: tuple[int, int], scale: float = 1.0,
                      origin: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The table's colour at each pixel of an image of ``shape`` that is the photo resized by
    ``scale`` from ``origin`` (photo px): float32 3×H×W (a channel per plane), or its one
    colour (3,)."""
    if background.ramp is None:
        return np.asarray(background.colour, np.float32)
    h, w = shape
    x, y = _coordinates(w, scale, origin[0]), _coordinates(h, scale, origin[1])
    a, b, c, d, e, f = np.asarray(background.ramp)[..., None]  # (each 3×1: one per channel)
    # per channel a rank-3 product: (a + c·y + e·y², b + f·y, d) · (1, x, x²)
    rows = np.stack([a + c * y + e * y * y, b + f * y, np.broadcast_to(d, (3, h))], 2)  # 3×H×3
    powers = np.stack([np.ones_like(x), x, x * x]).astype(np.float32)
    with _one_blas_thread():
        return (rows.reshape(3 * h, 3).astype(np.float32) @ powers).reshape(3, h, w)


def estimate_background(rgb: np.ndarray, noise_factor: float = 3.0, lost_share: float = 1.25,
                        flood_share: float = 1.2, scale: float = 1.0, light_share: float = 1.0) -> Background:
    """The median colour of the image border, and the distance to it above which a pixel is
    the object: half an Otsu threshold (≥ 12 levels) — or, where a cut just above the
    border's own spread (``noise_factor`` × its 99th percentile + 4, ≥ 8 levels) keeps
    ``lost_share`` times as many pixels, that cut: one of the materials is then close to the
    background's colour (a blue-grey layer on a grey table) and the Otsu cut dropped its
    layers. Halos and shadows around an object add less (≤ 1.15× on every 15th of the
    authors' JPEGs). Where the pixels the background does not reach (``flood``) are
    ``flood_share`` times those of the cut on a background darker than
    :data:`DARK_BACKGROUND` (its halos and soft shadows stand above its noise), else
    ``light_share`` times (1: always), they are the object too (``rgb`` is the photo resized
    by ``scale``). Where the border's spread exceeds :data:`RAMP_SPREAD` levels and
    a quadratic ramp (:func:`fit_ramp`) leaves ≤ 1/:data:`RAMP_GAIN` of it, the distances
    are to the ramp (a table lit unevenly, a vignette)."""
    return _background_and_object(rgb, noise_factor, lost_share, flood_share, scale, light_share)[0]


def background_and_object(rgb: np.ndarray, scale: float = 1.0) -> tuple[Background, np.ndarray]:
    """(:func:`estimate_background` of ``rgb``, :func:`foreground_mask` of ``rgb`` with it and
    ``erode_px`` 1): the estimate finds that mask on its way (the same distances and the same
    object pixels), so it is not found twice."""
    background, flooded, cut = _background_and_object(rgb, scale=scale)
    return background, flooded if background.flood else cut


def _background_and_object(rgb: np.ndarray, noise_factor: float = 3.0, lost_share: float = 1.25,
                           flood_share: float = 1.2, scale: float = 1.0, light_share: float = 1.0):
    """(background, object pixels with the flood, without) of :func:`estimate_background`."""
    border = _border(rgb).astype(np.int16)
    colour = np.median(border, axis=0)
    spread = float(np.percentile(np.abs(border - np.round(colour).astype(np.int16)).max(1), 99))
    ramp = None
    if spread > RAMP_SPREAD:
        coef = fit_ramp(rgb, scale)
        left = float(np.percentile(np.abs(_border_terms(rgb.shape[:2], scale) @ coef - border).max(1), 99))
        if left * RAMP_GAIN <= spread:
            ramp, spread = tuple(map(tuple, coef.tolist())), left
    found = Background(tuple(float(c) for c in colour), 0.0, ramp=ramp)
    dist = _distance(rgb, background_colour(found, rgb.shape[:2], scale))
    otsu, _ = cv2.threshold(dist, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    loose = max(12.0, 0.5 * float(otsu))
    tight = max(8.0, noise_factor * spread + 4)
    if tight < loose and np.count_nonzero(dist > tight) >= lost_share * np.count_nonzero(dist > loose):
        loose = tight
    inner = ~background_region(dist)
    flooded, cut = _object_pixels(dist, loose, inner, scale), _object_pixels(dist, loose, None, scale)
    share = flood_share if max(colour) < DARK_BACKGROUND else light_share
    flood = np.count_nonzero(flooded) >= share * np.count_nonzero(cut)
    return Background(found.colour, loose, flood=bool(flood), ramp=ramp), flooded, cut


def _distance(rgb: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """The colour distance (max over channels, uint8 H×W) of each pixel to ``colour``: one
    colour (3,) or one per pixel (3×H×W, :func:`background_colour`)."""
    if np.ndim(colour) == 1:
        ref = np.clip(np.asarray(colour, np.float32).round(), 0, 255).astype(np.uint8)
        r, g, b = cv2.split(cv2.absdiff(rgb, (*ref.tolist(), 0)))  # (the colour as a scalar: whole levels)
        return cv2.max(cv2.max(r, g), b)
    far = None
    for channel, plane in zip(cv2.split(rgb), colour):
        gap = cv2.absdiff(channel.astype(np.float32), plane)
        far = gap if far is None else cv2.max(far, gap)
    return cv2.convertScaleAbs(far)  # (rounded, saturated at 255)


def background_region(dist: np.ndarray, hole_px: int = 5) -> np.ndarray:
    """The background (bool H×W) from each pixel's colour ``dist``ance to the background
    colour (uint8): the pixels within the border's own noise (3 × the border's median
    distance + 2, ≥ 3 levels) 4-connected to the image border, and enclosed ones that fill a
    ``hole_px`` square (the table seen through a hole; a layer of a material close to the
    table's colour is narrower or speckled by noise). A material close to the background's
    colour but above its noise stays out of it, whole faces too."""
    close = (dist <= max(3.0, 3 * float(np.median(_border(dist))) + 2)).astype(np.uint8)
    count, comp = cv2.connectedComponents(close, connectivity=4)
    touching = np.zeros(count, bool)
    touching[_border(comp)] = True
    touching[0] = False  # (label 0: the pixels not close)
    opened = cv2.morphologyEx(close, cv2.MORPH_OPEN, np.ones((hole_px, hole_px), np.uint8))
    return touching[comp] | (opened > 0)


def _object_pixels(dist: np.ndarray, threshold: float, inner: np.ndarray | None, scale: float,
                   erode_px: int = 1) -> np.ndarray:
    """``dist`` > ``threshold``, with ``inner`` (bool, or None) farther than :data:`HALO_PX`
    × ``scale`` from its outline, opened 3×3 and eroded by ``erode_px``."""
    mask = dist > threshold
    if inner is not None:
        halo = 2 * int(round(HALO_PX * scale)) + 1
        mask |= cv2.erode(inner.astype(np.uint8), np.ones((halo, halo), np.uint8)) > 0
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    if erode_px > 0:
        mask = cv2.erode(mask, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
    return mask > 0


def foreground_mask(rgb: np.ndarray, alpha: np.ndarray | None = None, erode_px: int = 1,
                    background: Background | None = None, scale: float = 1.0,
                    origin: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Pixels of the object (bool H×W).

    With ``alpha``: alpha > 0.5. Without: pixels farther than the threshold from the
    background colour (``background``, estimated from the image border when None; ``rgb`` is
    the photo resized by ``scale`` from ``origin``, photo px); with ``background.flood`` also
    those the background does not reach, but not within :data:`HALO_PX` × ``scale`` of their
    outline, where JPEG rings. ``erode_px`` trims the silhouette, where colours mix with the
    background.
    """
    if alpha is None:
        background = background or estimate_background(rgb, scale=scale)
        dist = _distance(rgb, background_colour(background, rgb.shape[:2], scale, origin))
        inner = ~background_region(dist) if background.flood else None
        return _object_pixels(dist, background.threshold, inner, scale, erode_px)
    mask = alpha > 0.5
    if erode_px > 0 and mask.any():
        kernel = np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8)
        mask = cv2.erode(mask.astype(np.uint8), kernel) > 0
    return mask


def object_mask(rgb: np.ndarray, alpha, grey: bool, background=None, scale: float = 1.0, origin=(0, 0),
                light: np.ndarray | None = None):
    """(mask, background): the object's pixels (alpha, else away from the border colour)
    without highlights and shadows; ``rgb`` is the photo resized by ``scale`` from ``origin``
    (photo px), ``light`` its :func:`lightness` if already known. Without alpha and
    ``background``, the background is estimated."""
    if alpha is None and background is None and tuple(origin) == (0, 0):
        background, mask = background_and_object(rgb, scale)
    else:
        if alpha is None and background is None:
            background = estimate_background(rgb, scale=scale)
        mask = foreground_mask(rgb, alpha, erode_px=1, background=background, scale=scale, origin=origin)
    light = lightness(rgb) if light is None else light
    return reject_highlights_shadows(light, mask, rgb=None if grey else rgb), background


def _median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a 1-D float array, from one partition (faster)."""
    if len(values) == 0:
        return float(np.median(values))
    k = len(values) // 2
    part = np.partition(values, k)
    if np.isnan(part[k:]).any():  # (NaN sorts last)
        return float(np.median(values))
    if len(values) % 2:
        return float(part[k])
    return float(np.array([part[:k].max(), part[k]]).mean())  # (the mean np.median takes)


def reject_highlights_shadows(lightness: np.ndarray, mask: np.ndarray, shadow: float = 0.4,
                              highlight: float = 1.6, rgb: np.ndarray | None = None,
                              washed: float = 0.4) -> np.ndarray:
    """``mask`` without shadows and highlights (bool H×W).

    ``lightness`` is 0–100. Shadows are darker than ``shadow`` × the median lightness of the
    object, highlights brighter than ``highlight`` × the median (or L > 97). With ``rgb``,
    specular highlights are also the pixels lighter than the median whose saturation
    (max − min) / max is below ``washed`` × the median saturation: the light's colour has
    replaced the material's.
    """
    if not mask.any():
        return mask
    inside = np.flatnonzero(mask)  # everything is decided on the object's pixels only
    step = max(1, len(inside) // 50000)
    light = lightness.ravel()[inside]
    median = _median(light[::step])
    keep = (light >= shadow * median) & (light <= min(97.0, highlight * median))
    if rgb is not None:
        colours = np.take(rgb.reshape(-1, 3), inside, axis=0)  # (np.take: faster than [inside])
        r, g, b = colours[:, 0], colours[:, 1], colours[:, 2]
        top = np.maximum(np.maximum(r, g), b)
        spread = top - np.minimum(np.minimum(r, g), b)
        sat = spread.astype(np.float32) / np.maximum(top, 1).astype(np.float32)
        med_sat = _median(sat[::step])
        keep &= ~((light > median) & (sat < washed * med_sat))
    out = np.zeros(mask.shape, bool)
    out.ravel()[inside] = keep
    return out


@dataclass
class ColourModel:
    """Two colour clusters found in one photo: a linear discriminant ``w·x + c`` (> 0 means
    "white", the lighter cluster) over the feature channels, and the clusters' separation
    ``d`` (distance of the means in pooled standard deviations)."""

    w: np.ndarray
    c: float
    d: float
    means: np.ndarray


def _mahalanobis(d: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """Σ_ij d_ni · inv_ij · d_nj per row of ``d`` (n×k), the terms added in the order
    (i, j) = (0, 0), (0, 1), …, as ``np.einsum("ni,ij,nj->n", d, inv, d)`` adds them (same
    bits, twice as fast)."""
    k = d.shape[1]
    dt = np.ascontiguousarray(d.T)
    return ((dt[:, None, :] * inv[:, :, None]) * dt[None, :, :]).reshape(k * k, -1).sum(0)


def fit_two_gaussians(x: np.ndarray, iterations: int = 25, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EM for a 2-component full-covariance Gaussian mixture on samples ``x`` (n×k).

    Returns (weights (2,), means (2×k), covariances (2×k×k)).
    """
    x = np.asarray(x, np.float64)
    n, k = x.shape
    # Initialise by splitting along the first principal axis.
    centred = x - x.mean(0)
    _, _, vt = np.linalg.svd(centred[:: max(1, n // 5000)], full_matrices=False)
    proj = centred @ vt[0]
    middle = np.median(proj)
    resp = np.stack([proj <= middle, proj > middle], 1).astype(np.float64)
    eye = np.eye(k) * 1e-3
    for _ in range(iterations):
        nk = resp.sum(0) + 1e-9
        weights = nk / n
        means = (resp.T @ x) / nk[:, None]
        covs = np.empty((2, k, k))
        logp = np.empty((n, 2))
        for j in range(2):
            d = x - means[j]
            covs[j] = (resp[:, j, None] * d).T @ d / nk[j] + eye
            inv = np.linalg.inv(covs[j])
            logp[:, j] = np.log(weights[j]) - 0.5 * (_mahalanobis(d, inv) + np.log(np.linalg.det(covs[j])))
        logp -= np.maximum(logp[:, 0], logp[:, 1])[:, None]  # (= logp.max(1): faster for two columns)
        new = np.exp(logp)
        new /= (new[:, 0] + new[:, 1])[:, None]
        if np.abs(new - resp).max() < 1e-4:
            resp = new
            break
        resp = new
    return weights, means, covs


def fit_colour_model(features: np.ndarray, lightness: np.ndarray, max_samples: int = 1500,
                     seed: int = 0, where: np.ndarray | None = None) -> ColourModel | None:
    """Fit the two colour clusters on a sample of object pixels.

    ``features`` is n×k (chroma, or shading-free lightness for grey photos), ``lightness``
    the n lightness values (to name the darker cluster "black"). None with too few pixels.
    With ``where`` (bool H×W), ``features`` is H×W×k and ``lightness`` H×W: the same as
    passing ``features[where]`` and ``lightness[where]``, without gathering every pixel.
    """
    if where is not None:
        rows = np.flatnonzero(where)
        features, lightness = features.reshape(-1, features.shape[-1]), lightness.ravel()
        n = len(rows)
    else:
        n = len(features)
    if n < 50:
        return None
    rng = np.random.default_rng(seed)
    pick = rng.choice(n, size=min(n, max_samples), replace=False)
    if where is not None:
        pick = rows[pick]
    x = features[pick].astype(np.float64)
    weights, means, covs = fit_two_gaussians(x)
    if min(weights) < 0.03:
        return None
    pooled = weights[0] * covs[0] + weights[1] * covs[1]
    w = np.linalg.solve(pooled, means[1] - means[0])
    # the midpoint of the means, without the prior term: a half-and-half (anti-aliased) pixel
    # scores 0, so the boundary between the colours is not shifted towards the rarer one
    c = -float(w @ (means[0] + means[1]) / 2)
    d = float(np.sqrt(max((means[1] - means[0]) @ w, 0.0)))
    side = (x @ w + c) > 0
    light = lightness[pick]
    if side.any() and (~side).any() and light[side].mean() < light[~side].mean():
        w, c = -w, -c
    return ColourModel(w=w, c=c, d=d, means=means)


def colour_features(rgb: np.ndarray, light: np.ndarray, grey: bool, shading_px: float,
                    mask: np.ndarray | None = None, linear: bool = True) -> np.ndarray:
    """Per-pixel features for clustering (H×W×k float32).

    Every photo: lightness minus its local mean over ``shading_px`` within ``mask`` (slow
    shading removed; it carries the sharp detail where JPEG subsamples the chroma). Colour
    photos also: the chromaticities r = R/(R+G+B) and b = B/(R+G+B) of the linear-light
    values, which shading (a common factor on R, G, B) leaves unchanged. ``linear`` False
    takes them from the gamma-encoded values instead (where JPEG compression mixes colours).
    """
    size = int(max(3, round(shading_px)) | 1)
    if mask is None:
        detail = light - cv2.blur(light, (size, size))
    else:
        m = mask.astype(np.float32)
        local = cv2.blur(light * m, (size, size)) / np.maximum(cv2.blur(m, (size, size)), np.float32(1e-3))
        detail = (light - local) * m
    if grey:
        return detail[..., None]
    if linear:
        values = cv2.LUT(rgb, _LINEAR.reshape(1, 256))  # rendering mixes in linear light
    else:
        values = rgb.astype(np.float32) * np.float32(1 / 255)
    total = cv2.transform(values, np.ones((1, 3), np.float32))
    scale = np.float32(100.0) / (total + np.float32(1e-2))
    out = np.empty(values.shape, np.float32)  # (r, b) · scale and the detail, channel by channel
    np.multiply(values[..., 0], scale, out=out[..., 0])
    np.multiply(values[..., 2], scale, out=out[..., 1])
    out[..., 2] = detail
    return out


def colour_score(features: np.ndarray, model: ColourModel) -> np.ndarray:
    """The discriminant ``w·x + c`` per pixel (float32 H×W; > 0 white, < 0 black)."""
    h, w = features.shape[:2]
    score = cv2.transform(features.astype(np.float32), model.w.astype(np.float32)[None, :]).reshape(h, w)
    return score + np.float32(model.c)


def label_colours(features: np.ndarray, model: ColourModel, mask: np.ndarray, smooth: int = 3,
                  score: np.ndarray | None = None) -> np.ndarray:
    """Black/white labels (uint8 H×W: 0 unused, 1 black, 2 white) from the colour model
    (or its precomputed ``score``). A ``smooth``×``smooth`` median filter on the binary
    decision removes speckle.
    """
    if score is None:
        score = colour_score(features, model)
    white = (score > 0).astype(np.uint8)
    if smooth >= 3:
        white = cv2.medianBlur(white * 255, smooth) > 127
    labels = np.add(white, BLACK, dtype=np.uint8)  # (WHITE = BLACK + 1)
    labels *= mask  # (UNUSED = 0)
    return labels
