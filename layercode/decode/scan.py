"""The profile reader: 1-D profiles traced across the stripes (no region graph).

The coding layers are locally parallel stripes. The photo's object pixels are split into the
two colours by 2-means on their *gamma-encoded* RGB (JPEG compression and chroma subsampling
mix colours in that space, so the half-way value between the clusters falls on the layer
edge; in linear light thin layers of the lighter colour came out up to twice too wide), and
each pixel gets its position on the axis between the two cluster centres (0 black, 1 white).
The profiles across the stripes and their run lengths come from
:mod:`layercode.decode.profiles` (streamlines along the structure-tensor normal, cut at the
local mid-level, sub-pixel boundaries at the 0.5 crossings). Between two markers (runs
thicker than √(M·N) × the local thin level) every run is
classified thin (h) or thick (M·h) by a two-level fit with a linear trend (the projected layer
width drifts across a curved surface); the bits are the level changes. Classifying levels
rather than thresholding each neighbour ratio matters at 2–4 px layers: blur shrinks a thin
layer between two thin layers of the other colour and widens its neighbours, which flips
two ratio bits but leaves every layer on its side of the level threshold.
The marker stages work on all rows at once (:func:`standing_out_rows`,
:func:`marker_pairs_rows`); :func:`standing_out` and :func:`marker_pairs` are their
one-row calls.
Strings of the same length vote bitwise, one vote per *site* (the cell of the string's start
marker), so seeds on the same streamline do not count twice. :func:`scan_decode` abstains
unless several sites agree exactly and every bit's levels stand clear of the threshold.

Units: ``_px`` at the working scale (stripes about ``target_width_px`` wide) unless noted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from layercode import codec
from layercode.decode import segment
from layercode.decode.io import Photo, photo_from_array, rgb_part
from layercode.decode.levels import split_at_jumps, two_levels
from layercode.decode.profiles import (Runs, distinct_streamlines, level_profiles_windows, normal_field,
                                       profile_runs, ragged_index, row_of, row_offsets, seed_points,
                                       trace_streamlines)
from layercode.decode.result import BLANK_REASON, vote_confidence
from layercode.decode.segment import object_mask
from layercode.payload import PayloadFormat, decode_payload, format_for, total_bits

__all__ = ["ScanSettings", "ScanResult", "Colours", "chromaticity", "fit_colours", "label_changes", "object_mask",
           "stripe_runs", "stripe_value", "fit_log_m", "two_levels", "standing_out_rows", "standing_out",
           "marker_pairs_rows", "marker_pairs", "fit_levels", "read_levels", "bits_of_levels", "strings_in_runs",
           "vote", "scan_decode"]


@dataclass(frozen=True)
class ScanSettings:
    """Tunable constants (``_px`` at the working scale)."""

    probe_side_px: int = 512        # long side of the first look (colours, stripe width, box)
    target_width_px: float = 6.0   # median stripe width wanted at the working scale
    max_upscale: float = 4.0
    min_thin_px: float = 3.0       # the narrowest quarter of the stripes at least this wide at the working scale
    min_stripe_px: float = 1.2     # narrower stripes at full resolution: refuse
    min_separation: float = 2.0    # colour clusters closer than this (pooled σ): refuse
    luma_widths: float = 3.0       # stripes narrower than this many chroma samples of a subsampled JPEG: read its luma
    seeds: int = 800               # seeds on a grid over the object
    step_px: float = 1.0           # streamline step
    turn_cos: float = 0.8          # stop where the normal turns by more than acos(turn_cos)
    min_run_px: float = 1.0        # runs shorter than this are speckle, merged into the neighbours
    level_windows: tuple = (2.0, 5.0)  # the cut follows the local mid-level over ± this many widths (0: fixed 0.5);
                                   # the strings found with each window vote together
    trend_order: int = 1           # polynomial drift of the layer width along one string
    jump: float = 1.3              # neighbouring layers differing by more than this × log M: a crease,
                                   # each side its own level fit (0: off)
    min_part: int = 6              # the parts must have at least this many layers
    min_step: float = 1.0          # and their thin levels differ at the jump by this × log M
    loose: float = 0.25            # with a length hint: marker pairs stand out by cut − this × min(log M, log N/M)
    ledges: int = 1                # with a length hint and check bits: markers a pair may hold between them
                                   # where too few sites read it without (a step's top face widens its layer)
    local_runs: int = 4            # the thin-layer level is taken within ± this many runs
    cell_widths: float = 3.0       # sites: start markers in one square of this many widths
    min_sites: int = 3             # sites that voted for the length
    min_exact: int = 3             # sites whose string equals the vote exactly
    min_agreement: float = 0.6     # weighted majority of every bit
    checked_agreement: float = 0.5  # the same where check bits pass and checked_exact sites read the vote exactly
    checked_exact: int = 6
    min_margin: float = 0.3        # every bit's median level margin (raw payloads)
    min_share: float = 0.34        # share of the voting sites (on readable lengths) on the chosen length
    open_share: float = 0.5        # the same for a raw payload without a hint
    checked_share: float = 0.1     # the same with check bits (below min_share: the raw margin too)
    open_raw_min_bits: int = 8     # shortest raw payload accepted without a length hint
    closer: float = 1.5            # a vote every reader refused is looked at again at this × the working scale

    def looking_closer(self) -> "ScanSettings":
        """These settings at ``closer`` × the working scale: every stripe that many times wider."""
        return replace(self, target_width_px=self.target_width_px * self.closer,
                       min_thin_px=self.min_thin_px * self.closer, closer=1.0)


@dataclass
class ScanResult:
    """A tag read by the profile scan.

    ``bits``: framed payload bits in printed order; ``id``: the ID (MSB first, None if the
    check failed — never returned); ``check``: "ok" or "none"; ``confidence`` in [0, 1];
    ``profiles``: sites (independent start-marker cells) that voted; ``exact``: sites that
    read exactly these bits; ``lengths``: data length → sites; ``M``: the ratio used;
    ``lines``: where some of the exact strings were read (for the overlay).
    """

    bits: str
    id: int | None
    check: str
    confidence: float
    profiles: int
    exact: int
    lengths: dict[int, int] = field(default_factory=dict)
    M: float = 0.0
    seconds: float = 0.0
    stages: dict = field(default_factory=dict)
    lines: list = field(default_factory=list)  # photo-px polylines (n×2 x, y) of exact strings, ≤ 1 per site
    format: dict = field(default_factory=dict)  # the payload format read (PayloadFormat.to_dict())


UNTAGGED_REASON = "the layers show no bit ratio (equal layers, or no two thicknesses): no tag in view"
"""The profiles' neighbour ratios show one mode: no tag (``stages["untagged"]``; the graph
decoder read none of the 12 such photos of tags, the authors' and ours, and misread one)."""
LUMA = np.array([0.299, 0.587, 0.114])  # Rec. 601 weights: the Y that JPEG keeps at full resolution


@dataclass(frozen=True)
class Colours:
    """The two colour clusters: centres (2×3, darker first) in ``space`` — "rgb", the
    gamma-encoded RGB 0–1, or "chroma", the chromaticity RGB / (R + G + B) — the separation
    of their projections (distance of the means in pooled standard deviations), and the same
    for their luma alone (``luma_separation``; ``rgb_centres``: the chromaticity clusters'
    mean RGB, which their luma is placed between)."""

    centres: np.ndarray
    separation: float
    luma_separation: float = 0.0
    space: str = "rgb"
    rgb_centres: np.ndarray | None = None

    def value(self, rgb: np.ndarray) -> np.ndarray:
        """Each pixel's position on the axis from the darker centre (0) to the lighter (1)
        (float32 H×W, not clipped)."""
        c0, c1 = self.centres.astype(np.float32)
        if self.space == "chroma":  # c · axis with c = (rgb + ε) / Σ(rgb + ε), as two projections
            axis = (c1 - c0) / np.float32(np.dot(c1 - c0, c1 - c0))
            eps = np.float32(CHROMA_EPS * 255)
            rgb = np.ascontiguousarray(rgb, dtype=np.float32)  # (converted once for both projections)
            along = self._project(rgb, axis, -eps * float(axis.sum()))
            total = self._project(rgb, np.ones(3, np.float32), -3 * eps)
            return along / total - np.float32(np.dot(axis, c0))
        axis = (c1 - c0) / np.float32(np.dot(c1 - c0, c1 - c0) * 255.0)
        return self._project(rgb, axis, float(np.dot(axis, c0)) * 255.0)

    def luma_value(self, rgb: np.ndarray) -> np.ndarray:
        """Each pixel's luma placed between the two centres' lumas (0 the darker centre's
        colour, 1 the other's; float32 H×W, not clipped)."""
        y0, y1 = (self.centres if self.rgb_centres is None else self.rgb_centres) @ LUMA
        axis = (LUMA / ((y1 - y0) * 255.0)).astype(np.float32)
        return self._project(rgb, axis, y0 / (y1 - y0))

    @staticmethod
    def _project(rgb: np.ndarray, axis: np.ndarray, offset: float) -> np.ndarray:
        h, w = rgb.shape[:2]
        flat = cv2.transform(np.ascontiguousarray(rgb, dtype=np.float32), axis[None, :]).reshape(h, w)
        return flat - np.float32(offset)


CHROMA_EPS = 1e-3  # added to each channel (0–1) before dividing by the sum: black pixels are grey


def chromaticity(px: np.ndarray) -> np.ndarray:
    """(RGB + ε) / Σ(RGB + ε) of n×3 float RGB 0–1."""
    px = px + np.float32(CHROMA_EPS)
    return px / px.sum(1, keepdims=True)


def _two_means(px: np.ndarray, order: np.ndarray):
    """(centres 2×k, labels, separation) of 2-means on ``px`` (n×k float32), the cluster of
    the lower mean ``order`` (n) first; None with a cluster under 3 % or one centre twice
    (two colours of one chromaticity, e.g. black and white)."""
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-4)
    cv2.setRNGSeed(0)
    _, label, centres = cv2.kmeans(px, 2, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    label = label.ravel()
    if min(np.mean(label == 0), np.mean(label == 1)) < 0.03 or np.square(centres[1] - centres[0]).sum() < 1e-9:
        return None
    if order[label == 0].mean() > order[label == 1].mean():
        centres, label = centres[::-1], 1 - label
    c0, c1 = centres
    t = (px - c0) @ (c1 - c0) / max(float(np.dot(c1 - c0, c1 - c0)), 1e-9)
    pooled = math.sqrt(0.5 * (np.var(t[label == 0]) + np.var(t[label == 1])))
    return centres, label, 1.0 / max(pooled, 1e-6)


def fit_colours(rgb: np.ndarray, mask: np.ndarray, max_samples: int = 20000, chroma: bool = False,
                chroma_changes: float = 1.5) -> Colours | None:
    """2-means on the gamma-encoded RGB of the ``mask`` pixels; None with too few pixels or
    a cluster under 3 % of them.

    With ``chroma``, 2-means on their chromaticity too, which names the materials where
    shading splits the object into lit and shaded faces more than its two colours do: the
    chromaticity split is taken where its labels change between neighbouring pixels
    ``chroma_changes`` times as often as the RGB split's (the materials are the split that
    shows the stripes; a lit face against a shaded one is a single boundary).
    """
    inside = np.flatnonzero(mask)
    if len(inside) < 50:
        return None
    inside = inside[:: max(1, len(inside) // max_samples)]
    px = np.take(rgb.reshape(-1, 3), inside, axis=0).astype(np.float32) / np.float32(255)  # (faster than rgb[mask])
    y = px @ LUMA.astype(np.float32)
    fit, space, used = _two_means(px, px.sum(1)), "rgb", slice(None)
    if chroma:
        few = slice(None, None, max(1, len(px) // 5000))  # (5,000 samples place two clusters)
        other = _two_means(chromaticity(px[few]), y[few])
        grid, inner = rgb[::2, ::2], mask[::2, ::2]  # (the changes counted on every other pixel)
        if other is not None and (fit is None or chroma_changes * label_changes(Colours(fit[0], fit[2]), grid, inner)
                                  <= label_changes(Colours(other[0], other[2], space="chroma"), grid, inner)):
            fit, space, used = other, "chroma", few
    if fit is None:
        return None
    centres, label, separation = fit
    px, y = px[used], y[used]
    rgb_centres = np.stack([px[label == 0].mean(0), px[label == 1].mean(0)]) if space == "chroma" else None
    pooled_y = math.sqrt(0.5 * (np.var(y[label == 0]) + np.var(y[label == 1])))
    luma = abs(float(np.mean(y[label == 1]) - np.mean(y[label == 0]))) / max(pooled_y, 1e-6)
    return Colours(centres=centres.astype(np.float64), separation=separation, luma_separation=luma, space=space,
                   rgb_centres=None if rgb_centres is None else rgb_centres.astype(np.float64))


def label_changes(colours: Colours, rgb: np.ndarray, mask: np.ndarray) -> int:
    """How often the label changes between neighbouring ``mask`` pixels (rows and columns)."""
    white = colours.value(rgb) > 0.5
    return int(np.count_nonzero((white[:, 1:] != white[:, :-1]) & mask[:, 1:] & mask[:, :-1])
               + np.count_nonzero((white[1:] != white[:-1]) & mask[1:] & mask[:-1]))


def stripe_runs(labels: np.ndarray) -> np.ndarray:
    """Lengths (px) of the runs of one colour along rows and columns that are bounded by the
    other colour on both sides (``labels``: 0 unused, 1, 2). Counting runs, not pixels,
    keeps stripe-less faces from inflating the widths."""
    runs = []
    for grid in (labels, labels.T):
        flat = np.concatenate([grid, np.zeros((grid.shape[0], 1), grid.dtype)], 1).ravel()
        change = np.nonzero(flat[1:] != flat[:-1])[0] + 1  # first index of every new run
        starts = np.concatenate([[0], change])
        lengths = np.diff(np.concatenate([starts, [len(flat)]]))
        value = flat[starts]
        before = np.concatenate([[0], value[:-1]])
        after = np.concatenate([value[1:], [0]])
        ok = (value > 0) & (before > 0) & (after > 0) & (before != value) & (after != value)
        runs.append(lengths[ok])
    return np.concatenate(runs)


def stripe_value(photo: Photo, settings: ScanSettings = ScanSettings()):
    """The working-scale picture of the stripes, or a reason string.

    Returns (value, mask, width, scale, stages): ``value`` float32 H×W (0 black, 1 white,
    boundaries at the 0.5 crossings), ``mask`` bool (the object minus highlights and
    shadows), ``width`` the median stripe width (px) at the working scale, ``scale``
    working px per photo px.
    """
    stages: dict = {}
    h0, w0 = photo.rgb.shape[:2]
    probe = min(1.0, settings.probe_side_px / max(h0, w0))
    small = photo.shrunk(probe)
    alpha = None if photo.alpha is None else small[..., 3].astype(np.float32) / 255
    rgb = rgb_part(small)
    mask, background = photo.kept(("object", probe), lambda: object_mask(rgb, alpha, photo.grey, scale=probe))
    # a subsampled JPEG's colour is as fine as its first look once a look pixel spans a colour sample
    colours = fit_colours(rgb, mask, chroma=probe * photo.chroma_step <= 1 and not photo.grey)
    if colours is None:
        return "no object in the photo" if mask.sum() < 50 else "the object does not show two colours"
    stages["colour_separation"] = round(colours.separation, 2)
    if colours.separation < settings.min_separation:
        return "the object does not show two distinct colours"
    labels = np.where(mask, np.where(colours.value(rgb) > 0.5, segment.WHITE, segment.BLACK), 0).astype(np.uint8)
    runs = stripe_runs(labels)
    if len(runs) < 20:
        return "no stripes on the object"
    width_full, thin_full = (float(w) / probe for w in np.percentile(runs, [50, 25]))  # (25: the thin layers)
    stages["layer_width_px"] = round(width_full, 2)
    if width_full < settings.min_stripe_px:
        return f"stripes are {width_full:.1f} px wide: too fine to read"
    ys, xs = np.flatnonzero(mask.any(1))[[0, -1]], np.flatnonzero(mask.any(0))[[0, -1]]  # the object's box
    pad = 8
    x0, y0 = max(0, int(xs[0] / probe) - pad), max(0, int(ys[0] / probe) - pad)
    x1, y1 = min(w0, int((xs[1] + 1) / probe) + pad), min(h0, int((ys[1] + 1) / probe) + pad)
    # where most layers are thick (M = 3, or a code of many thick layers) the median is a thick
    # layer's width, and the thin ones must not shrink below min_thin_px
    scale = min(settings.max_upscale, max(settings.target_width_px / width_full, settings.min_thin_px / thin_full))
    crop = photo.resized((x0, y0, x1, y1), scale, "linear")
    alpha = None if photo.alpha is None else crop[..., 3].astype(np.float32) / 255
    rgb = rgb_part(crop)
    mask, _ = object_mask(rgb, alpha, photo.grey, background, scale, (x0, y0))
    # A subsampled JPEG keeps colour only every chroma_step px; on stripes a few chroma samples
    # wide the edges are in its luma alone (when the two colours differ in luma)
    luma = (photo.chroma_step > 1 and width_full < settings.luma_widths * photo.chroma_step
            and colours.luma_separation >= settings.min_separation)
    value = colours.luma_value(rgb) if luma else colours.value(rgb)
    width = width_full * scale
    stages.update(scale=round(scale, 3), box=[x0, y0, x1, y1], width=round(width, 2),
                  value="luma" if luma else "chroma" if colours.space == "chroma" else "colour")
    return value, mask, width, scale, stages


def fit_log_m(abs_ratios: np.ndarray, log_n: float, iterations: int = 40, bins: int = 1024) -> float | None:
    """log M from |log ratios| of neighbouring runs: EM of a half-normal at 0 plus a normal
    at log M (one shared spread) plus uniform outliers on [0, 0.85 log N]; several starts
    (run side by side, one row each), no prior M. The values are counted in ``bins`` bins
    over that range (each bin at its centre: the fit moves by < 1e-4 and is 3× faster).
    None with too few values or no second mode."""
    top = 0.85 * log_n
    x = np.asarray(abs_ratios, np.float64)
    x = x[x < top][:: max(1, len(x) // 6000)]
    starts = [mu0 for mu0 in (0.35, 0.6, 0.9, 1.2) if mu0 < top]
    if len(x) < 30 or not starts:
        return None
    counts, edges = np.histogram(x, bins=bins, range=(0.0, top))
    used = counts > 0
    c = counts[used].astype(np.float64)
    x = ((edges[:-1] + edges[1:]) / 2)[used]
    k = len(starts)
    root = math.sqrt(2 * math.pi)
    centre = np.zeros((k, 2, 1))  # per start (row): the two modes, 0 and log M,
    centre[:, 1, 0] = starts
    sd = np.full((k, 1, 1), 0.12)  # the shared spread,
    w = np.tile([0.45, 0.45, 0.1], (k, 1))  # and the weights of (0, log M, outliers)
    fold = np.array([[2.0], [1.0]])  # the half-normal at 0 has twice a normal's density
    for _ in range(iterations):
        z = (x - centre) / sd
        p = np.exp(-0.5 * z * z) * (w[:, :2, None] * fold / (sd * root))  # k × 2 × bins
        outlier = w[:, 2:3] / top
        tot = p.sum(1) + (outlier + 1e-300)
        share = c / tot
        r = p * share[:, None, :]  # the modes' responsibilities × counts
        s = r.sum(2)
        w = np.concatenate([s, (share * outlier).sum(1)[:, None]], 1) / c.sum()
        w = np.maximum(w, 1e-3)
        w /= w.sum(1, keepdims=True)
        centre[:, 1, 0] = np.clip((r[:, 1] * x).sum(1) / (s[:, 1] + 1e-12), 0.2, top)
        d = x - centre
        var = (r * d * d).sum((1, 2)) / (s.sum(1) + 1e-12)
        sd = np.clip(np.sqrt(var), 0.03, 0.5)[:, None, None]
    loglik = (c * np.log(tot)).sum(1)
    best = None
    for j in range(k):
        mu, spread = centre[j, 1, 0], sd[j, 0, 0]
        if w[j, 1] > 0.1 and mu > 2.0 * spread and (best is None or loglik[j] > best[0]):
            best = (float(loglik[j]), float(mu))
    return None if best is None else best[1]


def standing_out(logl: np.ndarray, local_runs: int = 4) -> np.ndarray:
    """How far each run's log width stands above the local thin-layer level: the 25th
    percentile of the runs within ± ``local_runs`` (ends reflected); 0 on profiles of fewer
    than ``local_runs`` + 2 runs. One row of :func:`standing_out_rows`."""
    return standing_out_rows(logl, np.array([0, len(logl)], np.int64), local_runs)


def marker_pairs(above: np.ndarray, log_m: float, log_n: float, data_bits: int | None = None,
                 loose: float = 0.25) -> list[tuple[int, int]]:
    """Run indices (i, j) of the two markers bounding each candidate string of one profile,
    from ``above`` (:func:`standing_out`).

    A marker is a run thicker than √(M·N) × the local thin-layer level; without a hint every
    two consecutive markers at least 6 runs apart bound a string. With ``data_bits`` (the
    framed length) the markers are matched in pairs exactly ``data_bits`` + 4 runs apart,
    both ends at least ``cut − loose·min(log M, log N/M)`` above the level and no marker
    between them.
    One row of :func:`marker_pairs_rows`.
    """
    _, i, j = marker_pairs_rows(above, np.array([0, len(above)], np.int64), log_m, log_n, data_bits, loose)
    return list(zip(i.tolist(), j.tolist()))


def standing_out_rows(logl: np.ndarray, offsets: np.ndarray, local_runs: int = 4) -> np.ndarray:
    """:func:`standing_out` of every row at once (``logl`` end to end, rows at
    ``offsets``; the result has the same rows, 0 on rows of fewer than ``local_runs`` + 2)."""
    logl = np.asarray(logl, np.float64)
    sizes = np.diff(offsets)
    out = np.zeros(len(logl))
    long = np.nonzero(sizes >= local_runs + 2)[0]
    if not len(long):
        return out
    n, start = sizes[long], offsets[long]
    # the long rows end to end, each between its ends reflected (without repeating the end run)
    padded = row_offsets(n + 2 * local_runs)
    local = np.abs(np.arange(padded[-1]) - np.repeat(padded[:-1] + local_runs, n + 2 * local_runs))
    last = np.repeat(n - 1, n + 2 * local_runs)
    seq = logl[np.repeat(start, n + 2 * local_runs) + np.where(local > last, 2 * last - local, local)]
    # in every window (one from each element of seq on) its local_runs // 2 + 1 smallest values, in order
    width, k = 2 * local_runs + 1, local_runs // 2
    m = len(seq) - width + 1
    low = [np.full(m, np.inf) for _ in range(k + 1)]
    for i in range(width):
        v = seq[i:i + m]
        for j in range(k, 0, -1):
            low[j] = np.minimum(low[j], np.maximum(low[j - 1], v))
        low[0] = np.minimum(low[0], v)
    at = ragged_index(start, n)
    out[at] = logl[at] - low[k][ragged_index(padded[:-1], n)]
    return out


def marker_pairs_rows(above: np.ndarray, offsets: np.ndarray, log_m: float, log_n: float,
                      data_bits: int | None = None, loose: float = 0.25, through: int = 0):
    """:func:`marker_pairs` of every row at once (``above`` end to end, rows at ``offsets``):
    (row, i, j) int64 arrays, ordered by row and then i, with i and j run indices within the row;
    with ``data_bits``, a pair may hold up to ``through`` markers between them."""
    above = np.asarray(above)
    sizes = np.diff(offsets)
    row = row_of(offsets)
    n = sizes[row]
    fits = (n >= 6) if data_bits is None else (n >= 6) & (n >= data_bits + 5)
    cut = (log_m + log_n) / 2
    marker = (above >= cut) & fits
    if data_bits is None:
        at = np.nonzero(marker)[0]
        ok = (row[at[1:]] == row[at[:-1]]) & (at[1:] - at[:-1] >= 6)
        i, j = at[:-1][ok], at[1:][ok]
    else:
        # (loose: a share of the smaller step, thin → thick or thick → marker: with M = 3 and
        # N = 5 a share of log M would let a thick layer pass for a marker)
        near = (above >= cut - loose * min(log_m, log_n - log_m)) & fits
        gap = data_bits + 4
        strong = np.cumsum(marker)
        i = np.nonzero(near)[0]
        i = i[(i - offsets[row[i]] + gap) < n[i]]
        j = i + gap
        i = i[near[j] & (strong[j - 1] - strong[i] <= through)]
        j = i + gap
    r = row[i]
    return r, i - offsets[r], j - offsets[r]


def fit_levels(logl: np.ndarray, log_m: float, order: int = 1, sizes: np.ndarray | None = None,
               settings: ScanSettings = ScanSettings()):
    """(z, margin, contrast) of :func:`two_levels` on the strings' log widths (K×n, each
    row's first ``sizes`` values), each side of a crease fitted on its own
    (:func:`split_at_jumps` with ``settings.jump``, ``min_part``, ``min_step``; jump 0: off)."""
    z, margin, contrast = two_levels(logl, order, sizes=sizes)
    if settings.jump > 0:
        z, margin, contrast = split_at_jumps(logl, z, margin, contrast, log_m, settings.jump, order, sizes,
                                             settings.min_part, settings.min_step)
    return z, margin, contrast


def read_levels(logl: np.ndarray, log_m: float, order: int = 1, settings: ScanSettings = ScanSettings()) -> list:
    """Framed data bits from the log widths of the layers between two markers (K×n, one
    string per row, all of one length): per row (data bits in printed order, margin of
    every data bit) or None.

    The layers are split into two levels (:func:`fit_levels`); a bit is 1 where the level
    changes, and its margin is the smaller of its two layers' margins. A row is dropped
    when the level contrast is not near log M, or when it does not start (in one of the two
    directions) with two thin layers and the guard bits 0 … 1.
    """
    return bits_of_levels(*fit_levels(logl, log_m, order, settings=settings), log_m)


def bits_of_levels(z: np.ndarray, margin: np.ndarray, contrast: np.ndarray, log_m: float) -> list:
    """:func:`read_levels` from the levels of its strings (:func:`two_levels` of K×n)."""
    k, n = np.shape(z)
    if n < 4:  # fewer than 3 pair bits: no guard bits around a data bit
        return [None] * k
    change = z[:, 1:] != z[:, :-1]  # the pair bits
    forwards = (z[:, 0] == 0) & (z[:, 1] == 0) & change[:, -1]
    backwards = (z[:, -1] == 0) & (z[:, -2] == 0) & change[:, 0]  # (never both: change[:, -1] differs)
    ok = np.nonzero((0.5 * log_m < contrast) & (contrast < 1.6 * log_m) & (forwards | backwards))[0]
    ahead = forwards[ok, None]
    bits = np.where(ahead, change[ok], change[ok, ::-1])[:, 1:-1]
    bit_margin = np.minimum(margin[ok, :-1], margin[ok, 1:])
    bit_margin = np.where(ahead, bit_margin, bit_margin[:, ::-1])[:, 1:-1]
    text = (bits.view(np.uint8) + ord("0")).tobytes().decode()
    out = [None] * k
    for q, r in enumerate(ok.tolist()):
        out[r] = (text[q * (n - 3):(q + 1) * (n - 3)], bit_margin[q])
    return out


def strings_in_runs(lengths: np.ndarray, log_m: float, log_n: float, data_bits: int | None = None,
                    local_runs: int = 4, loose: float = 0.25, order: int = 1):
    """The data bit strings (printed order) between markers of one profile:
    [(data bits, index of the first marker run, margin of every data bit)]
    (:func:`marker_pairs`, then :func:`read_levels`)."""
    logl = np.log(np.maximum(np.asarray(lengths, np.float64), 1e-6))
    out = []
    for i, j in marker_pairs(standing_out(logl, local_runs), log_m, log_n, data_bits, loose):
        got = read_levels(logl[None, i + 1:j], log_m, order)[0]
        if got is not None:
            out.append((got[0], i, got[1]))
    return out


def vote(strings: list[tuple]):
    """Bitwise majority of equal-length strings ``(bits, site key, margin per bit, …)``,
    each site weighted 1 in all.

    Returns (bits, min agreement, sites, exact sites, min margin): the margin of a bit is
    the median of its level margins over the strings — a bit read near the level threshold
    everywhere is a systematic error that agreement cannot reveal."""
    weight: dict = {}
    for string in strings:
        weight[string[1]] = weight.get(string[1], 0) + 1
    w = [1.0 / weight[string[1]] for string in strings]
    total = 0.0
    for v in w:
        total += v
    ones = np.frombuffer("".join(string[0] for string in strings).encode(), np.uint8) == ord("1")
    ones = np.cumsum(np.array(w)[:, None] * ones.reshape(len(strings), -1), axis=0)[-1]  # added in string order
    share = ones / total
    bits = "".join("1" if s > 0.5 else "0" for s in share)
    agreement = float(np.min(np.maximum(share, 1 - share)))
    exact = len({string[1] for string in strings if string[0] == bits})
    margin = float(np.min(np.median(np.stack([string[2] for string in strings]), axis=0)))
    return bits, agreement, len(weight), exact, margin


def scan_decode(image: np.ndarray | Photo, alpha: np.ndarray | None = None, *, bits: int | None = None,
                check: str = "crc8", ecc_symbols: int = 0, M: float | None = None, N: float = codec.DEFAULT_N,
                settings: ScanSettings = ScanSettings(), stages: dict | None = None,
                detail: dict | None = None) -> ScanResult | None:
    """Read a tag by tracing profiles across the stripes; None (abstain) when in doubt.

    Inputs as :func:`layercode.decode.decode_image`: ``image`` a Photo or an array
    (``alpha`` optional), ``bits`` the ID length if known, ``check``/``ecc_symbols`` the
    payload format, ``M`` the bit ratio (estimated when None), ``N`` the marker thickness in
    h. ``stages`` (a dict, optional) receives diagnostics, including ``reason`` on refusal;
    ``detail`` (a dict, optional) the profiles' run lengths (``runs``, working px) and the
    ``log_m`` they were read with, once both are known (refused or not).
    """
    start = time.perf_counter()
    stages = {} if stages is None else stages
    photo = image if isinstance(image, Photo) else photo_from_array(image, alpha)

    def refuse(reason: str):
        stages["reason"] = reason
        stages["seconds"] = time.perf_counter() - start
        return None

    got = stripe_value(photo, settings)
    if isinstance(got, str):
        return refuse(got)
    value, mask, width, scale, st = got
    stages.update(st)
    nx, ny, coh = normal_field(value, mask, width)
    seeds = seed_points(mask, settings.seeds, border_px=1.0)
    if len(seeds) < settings.min_sites:
        return refuse("the object is too small")
    traced = trace_streamlines(value, mask, nx, ny, coh, seeds, settings.step_px, settings.turn_cos)
    profiles = distinct_streamlines(traced, settings.step_px)
    stages["profiles"] = len(profiles)
    # one row of runs per (level window, profile), the windows one after the other
    windows = [int(round(widths * width / settings.step_px)) for widths in settings.level_windows]
    per_window = [profile_runs(levelled, profiles.offsets, settings.step_px, settings.min_run_px)
                  for levelled in level_profiles_windows(profiles.values, profiles.offsets, windows)]
    runs = Runs.join(per_window)
    stages["seeds"] = len(seeds)
    log_n = math.log(N)
    if M is None:
        run_row = row_of(runs.offsets)
        ratios = np.abs(np.diff(np.log(runs.lengths)))[run_row[1:] == run_row[:-1]]  # neighbours in one row
        if not len(ratios):
            return refuse("no stripes crossed by the profiles")
        log_m = fit_log_m(ratios, log_n)
        if log_m is None:
            stages["untagged"] = True  # (every layer one thickness, or no two: no tag to ask anyone for)
            return refuse(UNTAGGED_REASON)
    else:
        codec.check_parameters(M, N)
        log_m = math.log(M)
    stages["M_estimate"] = round(math.exp(log_m), 3)
    if detail is not None:
        detail.update(runs=runs, log_m=log_m)
    if log_m >= log_n - 0.1:
        return refuse(f"M = {math.exp(log_m):.2f} is not below N = {N}")

    cell = settings.cell_widths * width
    hinted = None if bits is None else PayloadFormat(bits=bits, check=check, ecc_symbols=ecc_symbols)
    want = None if hinted is None else total_bits(hinted)
    logs = np.log(np.maximum(runs.lengths, 1e-6))
    above = standing_out_rows(logs, runs.offsets, settings.local_runs)

    def points_of(row: int) -> np.ndarray:
        """The samples (x, y) of the profile that run row ``row`` was read from."""
        p = row % len(profiles)
        return profiles.points[profiles.offsets[p]:profiles.offsets[p + 1]]

    read = {}  # (first layer's run index, layers) → read_levels of that string: collect re-reads strings

    def read_strings(wanted: list) -> None:
        """:func:`read_levels` of the strings (first layer's run index, layers) in ``wanted``
        not read before, into ``read``: all lengths in one level fit (each row as alone)."""
        new = list(dict.fromkeys(key for key in wanted if key not in read))
        if not new:
            return
        first, size = np.array(new).T
        at = np.minimum(first[:, None] + np.arange(size.max()), len(logs) - 1)  # (past a row's end: ignored)
        z, margin, contrast = fit_levels(logs[at], log_m, settings.trend_order, size, settings)
        for n in np.unique(size).tolist():
            rows = np.flatnonzero(size == n)
            got = bits_of_levels(z[rows, :n], margin[rows, :n], contrast[rows], log_m)
            read.update(zip([new[r] for r in rows.tolist()], got))

    def collect(data_bits, through=0):
        """Strings of the framed length ``data_bits`` (None: between consecutive markers; else
        up to ``through`` markers between them), grouped by length:
        [(bits, site key, margins, first and last sample, run row)]."""
        groups: dict[int, list] = {}
        rows, first_run, last_run = marker_pairs_rows(above, runs.offsets, log_m, log_n, data_bits,
                                                      settings.loose, through)
        layers = last_run - first_run - 1
        found, seen_at = np.unique(layers, return_index=True)
        lengths = [n for n in found[np.argsort(seen_at)].tolist()  # (the lengths in the order first met)
                   if data_bits is None or n - 3 == data_bits]
        picks = [np.nonzero(layers == n)[0] for n in lengths]
        starts = [(runs.offsets[rows[pick]] + first_run[pick] + 1).tolist() for pick in picks]
        read_strings([(s, n) for n, firsts in zip(lengths, starts) for s in firsts])
        for n, pick, firsts in zip(lengths, picks, starts):
            got = [read[s, n] for s in firsts]
            kept = [q for q, g in enumerate(got) if g is not None]
            if not kept:
                continue
            k = pick[kept]
            p = rows[k]
            line = p % len(profiles)  # the profile that run row p was read from (points_of)
            first, last = (np.minimum(profiles.sizes[line] - 1, np.round(runs.centres[at]).astype(int))
                           for at in (runs.offsets[p] + first_run[k], runs.offsets[p] + last_run[k]))  # marker samples
            keys = (profiles.points[profiles.offsets[line] + first] // cell).astype(int).tolist()
            groups[n - 3] = [(got[q][0], tuple(key), got[q][1], a, b, r)
                             for q, key, a, b, r in zip(kept, keys, first.tolist(), last.tolist(), p.tolist())]
        return groups

    groups = collect(want)
    plain_sites = len({g[1] for g in groups.get(want, [])})
    if hinted is not None and not hinted.is_raw and settings.ledges and plain_sites < settings.min_sites:
        # a face parallel to the layers (a step's top) widens the layer it shows into a false
        # marker; where too few sites read the hinted length, a pair may hold one (the check
        # bits vouch for what it reads)
        past = collect(want, settings.ledges)
        if len({g[1] for g in past.get(want, [])}) > plain_sites:
            groups = past
    if bits is None and groups:
        # the lengths proposed between consecutive markers, re-read with the markers matched
        # exactly that far apart (one noisy marker between them no longer splits the string)
        proposed = [L for L in sorted(groups, key=lambda L: -len({g[1] for g in groups[L]}))
                    if format_for(L, None, check, ecc_symbols) is not None][:3]
        for length in proposed:
            exact = collect(length).get(length, [])
            if len(exact) >= len(groups[length]):
                groups[length] = exact
    sites = {L: len({g[1] for g in strings}) for L, strings in groups.items()}
    stages["lengths"] = dict(sorted(sites.items(), key=lambda kv: -kv[1])[:5])
    if not groups:
        return refuse("no complete string between two markers")
    best = None
    readable = [L for L in sorted(groups, key=lambda L: -sites[L])
                if format_for(L, bits, check, ecc_symbols) is not None]
    # strings of a length no payload of this format has are misframed, not a rival reading
    all_sites = len({g[1] for L in readable for g in groups[L]})
    for length in readable[:3]:
        fmt = format_for(length, bits, check, ecc_symbols)
        voted, agreement, count, exact, margin = vote(groups[length])
        payload = decode_payload(voted, fmt)
        cand = (payload.check != "failed", count, length, fmt, voted, agreement, exact, payload, margin)
        if best is None or cand[:2] > best[:2]:
            best = cand
    if best is None:
        return refuse("no string length matches the payload format")
    passed, count, length, fmt, voted, agreement, exact, payload, margin = best
    share = count / all_sites
    stages.update(sites=count, exact=exact, agreement=agreement, share=share,
                  margin=margin, voted=voted)  # the vote, kept when it is refused (unrounded: bench_calibration replays the limits)
    open_raw = bits is None and fmt.is_raw
    reasons = []
    if payload.blank:
        reasons.append(BLANK_REASON)
    elif not passed:
        reasons.append("the check bits do not match")
    if count < settings.min_sites:
        reasons.append(f"only {count} sites read {length} bits")
    if exact < settings.min_exact:
        reasons.append(f"only {exact} sites read exactly the voted bits")
    confirmed = passed and not fmt.is_raw and exact >= settings.checked_exact
    if agreement < (settings.checked_agreement if confirmed else settings.min_agreement):
        reasons.append(f"a bit is uncertain (agreement {agreement:.2f})")
    # check bits vouch for the bits; but on a length most sites did not read, a misframed
    # string passes a CRC-8 one time in 256: there the vote must also hold as a raw one, and
    # so where another length is read at more sites (a string cut short by a false marker)
    vouched = not fmt.is_raw and share >= settings.min_share and count >= max(sites[L] for L in readable)
    if margin < (0.0 if vouched else settings.min_margin):
        reasons.append(f"a bit's layers are too close to the thin/thick threshold (margin {margin:.2f})")
    need_share = settings.open_share if open_raw else settings.min_share if fmt.is_raw else settings.checked_share
    if share < need_share:
        reasons.append(f"profiles disagree on the length ({share:.0%} read {length} bits)")
    if open_raw and length < settings.open_raw_min_bits:
        reasons.append(f"{length} bits without a check is too short to trust")
    if reasons:
        return refuse("; ".join(reasons))
    confidence = vote_confidence(agreement, margin, exact, share)
    x0, y0 = stages["box"][:2]
    lines, seen = [], set()
    for data, key, _, a, b, p in groups[length]:
        if data == voted and key not in seen and len(lines) < 12:
            seen.add(key)
            lines.append(points_of(p)[min(a, b):max(a, b) + 1] / np.float32(scale) + np.float32([x0, y0]))
    seconds = time.perf_counter() - start
    stages["seconds"] = seconds
    return ScanResult(bits=voted, id=payload.id, check=payload.check, confidence=round(confidence, 3),
                      profiles=count, exact=exact, lengths=dict(stages["lengths"]), M=math.exp(log_m),
                      seconds=seconds, stages=stages, lines=lines, format=fmt.to_dict())
