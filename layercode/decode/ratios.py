"""Edge thickness ratios, the two-mode mixture that estimates log M, and the markers (§4.1).

All ratios are natural logs: ``r = log h_b − log h_a`` for the edge from region a to b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from layercode.decode.regions import Samples, argsort_stable, bilinear


@dataclass
class Edges:
    """Boundary pieces between adjacent regions ``a`` < ``b`` (one row per piece, indexed by
    the piece number of :class:`~layercode.decode.regions.Boundary`).

    ``r``: median log ratio log h_b − log h_a over the samples where neither side was censored
    (NaN when none); ``n``: how many;
    ``b_thicker`` / ``a_thicker``: median of log h_b − log h_a (resp. its negative) including
    the samples where only the thicker side was censored (lower bounds), for marker tests;
    ``log_ha``/``log_hb``: median log thickness (px) of a and b there (uncensored samples);
    ``v``: unit mean normal from a into b (x, y); ``length``: samples taken.
    """

    a: np.ndarray
    b: np.ndarray
    r: np.ndarray
    n: np.ndarray
    log_ha: np.ndarray
    log_hb: np.ndarray
    b_thicker: np.ndarray
    a_thicker: np.ndarray
    v: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return len(self.a)


def _group_median(key: np.ndarray, value: np.ndarray, groups: int) -> tuple[np.ndarray, np.ndarray]:
    """Median of ``value`` per integer ``key`` in [0, groups); returns (median, count)."""
    med = np.full(groups, np.nan)
    count = np.bincount(key, minlength=groups)
    if len(key) == 0:
        return med, count
    finite = value[np.isfinite(value)]
    lo_v, span = (float(finite.min()), float(np.ptp(finite)) + 1e-9) if finite.size else (0.0, 1.0)
    # one argsort on key + value scaled into [0, 0.5): faster than lexsort (ties between
    # equal values may come in any order: the medians are the same)
    order = argsort_stable(key + (np.nan_to_num(value, nan=lo_v) - lo_v) * (0.5 / span), values=value)
    v = value[order]
    starts = np.r_[0, np.cumsum(count)[:-1]]
    has = count > 0
    lo = starts[has] + (count[has] - 1) // 2
    hi = starts[has] + count[has] // 2
    med[has] = (v[lo] + v[hi]) / 2
    return med, count


def edge_table(samples: Samples, seg_a: np.ndarray, seg_b: np.ndarray) -> Edges:
    """Aggregate the thickness samples per boundary piece (``seg_a``/``seg_b``: its regions)."""
    m = len(seg_a)
    edge = samples.segment
    ok = (samples.h_a > 0) & (samples.h_b > 0)
    log_a, log_b = np.log(np.maximum(samples.h_a, 1e-3)), np.log(np.maximum(samples.h_b, 1e-3))
    r_s = log_b - log_a
    both = ok & ~samples.cens_a & ~samples.cens_b
    r, n = _group_median(edge[both], r_s[both], m)
    log_ha, _ = _group_median(edge[both], log_a[both], m)
    log_hb, _ = _group_median(edge[both], log_b[both], m)
    sel_b = ok & ~samples.cens_a
    b_thicker, _ = _group_median(edge[sel_b], r_s[sel_b], m)
    sel_a = ok & ~samples.cens_b
    a_thicker, _ = _group_median(edge[sel_a], -r_s[sel_a], m)
    v = np.stack([np.bincount(edge, samples.normal[:, 0], m), np.bincount(edge, samples.normal[:, 1], m)],
                 1).astype(np.float64).reshape(m, 2)
    v /= np.linalg.norm(v, axis=1, keepdims=True) + 1e-12
    length = np.bincount(edge, minlength=m)
    return Edges(np.asarray(seg_a), np.asarray(seg_b), r, n, log_ha, log_hb, b_thicker, a_thicker, v, length)


@dataclass
class Mixture:
    """The fitted mixture of |log ratio| values: a half-normal at 0 (``sigma0``, bit 0), a
    normal at ``log_m`` (``sigma1``, bit 1) with weight ``weight1``, and an outlier share."""

    log_m: float
    sigma0: float
    sigma1: float
    weight1: float
    outliers: float
    loglik: float

    @property
    def M(self) -> float:
        return float(np.exp(self.log_m))


def fit_log_m(values: np.ndarray, weights: np.ndarray | None = None, iterations: int = 30) -> Mixture | None:
    """Maximum-likelihood fit of the |log ratio| mixture (no prior on M).

    Several starts for log M between 0.4 and 1.1 are tried and the best likelihood is kept;
    both modes share one spread, and log M stays within [0.3, 1.6] (M from 1.35 to 5).
    A uniform outlier component absorbs markers and gross errors. None with < 8 values.
    """
    x = np.abs(np.asarray(values, np.float64))
    w = np.ones_like(x) if weights is None else np.asarray(weights, np.float64)
    keep = np.isfinite(x)
    x, w = x[keep], w[keep]
    if len(x) < 8:
        return None
    top = max(float(x.max()), 1e-3)
    # the four starts side by side, one row each: the same arithmetic as one at a time
    starts = (0.4, 0.6, 0.8, 1.1)
    mu = np.array(starts)[:, None]  # per start (4×1): the log M mode, the shared spread
    s0 = mu / 4
    pi = np.tile([0.45, 0.45, 0.1], (len(starts), 1))  # and the weights of (0, log M, outliers)
    root = np.sqrt(2 * np.pi)
    for _ in range(iterations):
        p0 = pi[:, 0:1] * 2 * np.exp(-0.5 * (x / s0) ** 2) / (s0 * root)
        p1 = pi[:, 1:2] * np.exp(-0.5 * ((x - mu) / s0) ** 2) / (s0 * root)
        p2 = pi[:, 2:3] / top
        total = p0 + p1
        total += p2
        total += 1e-300
        # the responsibilities p_c / total · w, one component at a time (in place)
        g0 = np.divide(p0, total, out=p0)
        g0 *= w
        g1 = np.divide(p1, total, out=p1)
        g1 *= w
        g2 = p2 / total
        g2 *= w
        nk = np.stack([g0.sum(1), g1.sum(1), g2.sum(1)], 1) + 1e-12
        pi = np.clip(nk / nk.sum(1, keepdims=True), 0.01, None)
        pi /= pi.sum(1, keepdims=True)
        mu = np.clip((g1 * x).sum(1) / nk[:, 1], 0.3, 1.6)[:, None]
        # one noise level for both modes: the same measurement makes both
        var = ((g0 * x * x).sum(1) + (g1 * (x - mu) ** 2).sum(1)) / (nk[:, 0] + nk[:, 1])
        cap = mu[:, 0] / 2.5
        s0 = np.clip(np.sqrt(var), 0.02, np.where(cap < 0.3, cap, 0.3))[:, None]  # min(0.3, mu/2.5)
    loglik = (w * np.log(total)).sum(1)
    best = None
    for r in range(len(starts)):
        if best is None or float(loglik[r]) > best.loglik:
            best = Mixture(float(mu[r, 0]), float(s0[r, 0]), float(s0[r, 0]), float(pi[r, 1]), float(pi[r, 2]),
                           float(loglik[r]))
    return best


def marker_threshold(log_m: float, log_n: float) -> float:
    """|log ratio| above which a neighbour is a marker: midway between log M and log N."""
    return max((log_m + log_n) / 2, 1.25 * log_m)


def find_markers(edges: Edges, regions_count: int, log_m: float, log_n: float) -> np.ndarray:
    """Region ids that are markers: thicker than a neighbour by more than the marker threshold
    (censored marches count as lower bounds, so a marker cut by the silhouette still counts)."""
    thr = marker_threshold(log_m, log_n)
    marked = np.zeros(regions_count + 1, bool)
    marked[edges.b[np.nan_to_num(edges.b_thicker, nan=-9) > thr]] = True
    marked[edges.a[np.nan_to_num(edges.a_thicker, nan=-9) > thr]] = True
    return np.nonzero(marked)[0]


def colour_bias(samples: Samples, colour: np.ndarray, max_ratio: float = 1.0, window: float = 0.3,
                levels: float = 0.2, iterations: int = 20, limit: float = np.inf) -> tuple[float, int]:
    """The boundary shift δ (px) that makes black and white layers equally thick.

    If every boundary lies δ px inside the black layer, a white layer measures 2δ too thick
    and a black one 2δ too thin; sample i is explained exactly by δ_i = (h_white − h_black)/4.
    Neighbours of equal thickness (bit 0, thin/thin or thick/thick) are as often black-first
    as white-first, so their signed ratio log((h_white − 2δ)/(h_black + 2δ)) is centred on 0.
    Bit-1 pairs (±log M) are not balanced within one image: the colour of the thick layers
    is fixed by the code, and every copy repeats it; so the plain median of δ_i (``window``
    0; |log ratio| ≤ ``max_ratio``, marker neighbours being one colour in every copy) is
    pulled towards them, and δ is instead the *mode* of the bit-0 cluster. It is searched
    from the difference of the thin-layer levels (the ``levels`` quantile of each colour's
    thicknesses, ÷ 4; with a large shift a thin white layer next to a thick black one looks
    more equal than two thin layers, so a search from 0 can lock on that pair) by mean
    shift: δ ← the mean of δ_i over the samples whose corrected |signed ratio| is below
    ``window`` (the mean also undoes the whole-pixel steps of the marches), within
    ±``limit``. Samples with a censored side are left out. ``colour`` is per region (1
    black, 2 white).
    Returns (δ, samples in the final window); (0, 0) without samples.
    """
    from layercode.decode.segment import WHITE

    # the samples measured on both sides (``sel``), and of them those within ``max_ratio``
    sel = ~samples.cens_a & ~samples.cens_b & (samples.h_a > 0) & (samples.h_b > 0)
    h_a, h_b = samples.h_a[sel], samples.h_b[sel]
    ok = np.abs(np.log(np.maximum(h_b, 1e-3) / np.maximum(h_a, 1e-3))) <= max_ratio
    if not ok.any():
        return 0.0, 0
    bw = colour[samples.b[sel]] == WHITE
    hw = np.where(bw, h_b, h_a).astype(np.float64)
    hb = np.where(bw, h_a, h_b).astype(np.float64)
    h_white, h_black = hw[ok], hb[ok]
    each = (h_white - h_black) / 4
    delta = float(np.median(each)) if window <= 0 else 0.0
    used = len(each)
    if levels > 0 and window > 0:
        # the start: the difference of the thin-layer levels (the ``levels`` quantile of each
        # colour's thicknesses; marches step whole pixels, so each value is spread over ±0.5)
        jitter = np.random.default_rng(0).uniform(-0.5, 0.5, (2, len(hw)))
        delta = float(np.quantile(hw + jitter[0], levels) - np.quantile(hb + jitter[1], levels)) / 4
        delta = float(np.clip(delta, -limit, limit))
    for _ in range(iterations if window > 0 else 0):
        r = np.log(np.maximum(h_white - 2 * delta, 1e-3) / np.maximum(h_black + 2 * delta, 1e-3))
        sel = np.abs(r) < window
        if sel.sum() < 8:
            break
        new = float(np.clip(each[sel].mean(), -limit, limit))
        used = int(sel.sum())
        if abs(new - delta) < 1e-3:
            delta = new
            break
        delta = new
    return delta, used


def threshold_shift(score: np.ndarray, samples: Samples, delta: float, cap: float,
                    max_samples: int = 4000) -> tuple[float, float]:
    """How far to move the colour-score threshold so the boundaries move ``delta`` px:
    δ × the median slope of ``score`` (float32 H×W) across the boundaries at (up to
    ``max_samples`` of) the sample points, along their normals. Returns (wanted, shift): the
    shift is clipped to ±``cap`` (a quarter of the way to a cluster mean, the means scoring
    ±d²/2: a sharp edge has no slope to move along)."""
    import cv2

    gx = cv2.Sobel(score, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(score, cv2.CV_32F, 0, 1, ksize=3)
    pick = slice(None, None, max(1, len(samples) // max_samples))
    pt, nv = samples.point[pick], samples.normal[pick]
    # (÷ 8 after the interpolation: a power of two, the same bits as before it)
    slope = np.abs(bilinear(gx, pt) / 8 * nv[:, 0] + bilinear(gy, pt) / 8 * nv[:, 1])
    wanted = float(delta * np.median(slope)) if len(slope) else 0.0
    return wanted, float(np.clip(wanted, -cap, cap))


def remove_colour_bias(samples: Samples, colour: np.ndarray, delta: float, floor: float = 0.25) -> Samples:
    """``samples`` with white thicknesses 2δ thinner and black ones 2δ thicker (≥ ``floor`` px)."""
    from dataclasses import replace

    from layercode.decode.segment import WHITE

    if delta == 0.0 or len(samples) == 0:
        return samples
    sign_a = np.where(colour[samples.a] == WHITE, -2.0, 2.0).astype(np.float32)
    shift = np.float32(delta) * sign_a
    h_a = np.maximum(samples.h_a + shift, np.float32(floor)).astype(np.float32)
    h_b = np.maximum(samples.h_b - shift, np.float32(floor)).astype(np.float32)
    return replace(samples, h_a=h_a, h_b=h_b)
