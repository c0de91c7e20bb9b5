"""A second way to read a tag: 1-D profiles traced across the stripes (no region graph).

The coding layers are locally parallel stripes. From the black/white labels the local stripe
normal is estimated (structure tensor); from seeds spread over the object, streamlines are
traced along the normal in both directions (all seeds at once), sampling the smoothed label.
Each profile becomes a sequence of run lengths (sub-pixel boundaries at the 0.5 crossings);
neighbouring log ratios give the bits, thick runs the markers. Strings of the same length
vote bitwise, one vote per *site* (the cell of the string's start marker), so seeds on the
same streamline do not count twice. :func:`scan_decode` abstains unless many sites agree.

Units: ``_px`` at the working scale (stripes about ``target_width_px`` wide) unless noted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from layercode import codec
from layercode.decode import segment
from layercode.decode.io import Photo, photo_from_array
from layercode.decode.regions import layer_width
from layercode.payload import PayloadFormat, decode_payload, formats_for_length, total_bits

__all__ = ["ScanSettings", "ScanResult", "scan_decode", "stripe_value", "normal_field", "seed_points",
           "trace_profiles", "run_lengths", "fit_log_m", "strings_in_runs", "vote"]


@dataclass(frozen=True)
class ScanSettings:
    """Tunable constants (``_px`` at the working scale)."""

    probe_side_px: int = 512        # long side of the first look (colours, stripe width, box)
    target_width_px: float = 10.0  # mean stripe width wanted at the working scale
    max_upscale: float = 3.0
    min_stripe_px: float = 1.5     # narrower stripes at full resolution: refuse
    min_separation: float = 0.8    # colour clusters closer than this (pooled σ): refuse
    seeds: int = 600               # seeds on a grid over the object
    step_px: float = 0.75          # streamline step
    turn_cos: float = 0.8          # stop where the normal turns by more than acos(turn_cos)
    min_run_px: float = 1.0        # runs shorter than this are speckle, merged into the neighbours
    use_score: bool = False        # sample the colour score (True) or the median-filtered labels
    margin: float = 0.1            # every |log ratio| at least this × log M/2 away from log M/2
    loose: float = 0.25            # with a length hint: marker pairs stand out by cut − this × log M
    alternate: bool = True         # require the thick/thin layers to alternate
    max_ratio: float = 1.6         # … and below this × log M (else a boundary was missed)
    local_runs: int = 4            # the thin-layer level is taken within ± this many runs
    cell_widths: float = 3.0       # sites: start markers in one square of this many widths
    min_sites: int = 8             # sites that voted for the length
    min_exact: int = 4             # sites whose string equals the vote exactly
    min_agreement: float = 0.7     # weighted majority of every bit
    min_margin: float = 0.3        # every bit's median |log ratio| this × log M/2 off the threshold (raw)
    min_share: float = 0.34        # share of all voting sites on the chosen length (hint given)
    open_share: float = 0.5        # the same without a hint
    open_raw_min_bits: int = 8     # shortest raw payload accepted without a length hint


@dataclass
class ScanResult:
    """A tag read by the profile scan.

    ``bits``: framed payload bits in printed order; ``id``: the ID (MSB first, None if the
    check failed — never returned); ``check``: "ok" or "none"; ``confidence`` in [0, 1];
    ``profiles``: sites (independent start-marker cells) that voted; ``exact``: sites that
    read exactly these bits; ``lengths``: data length → sites; ``M``: the ratio used.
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


def _resize(array: np.ndarray, scale: float) -> np.ndarray:
    if abs(scale - 1.0) < 1e-6:
        return array
    h, w = array.shape[:2]
    size = (max(1, int(round(w * scale))), max(1, int(round(h * scale))))
    return cv2.resize(array, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)


def _labels(rgb, alpha, grey, width_px, model=None, background=None):
    """(mask, labels, model, background) at one scale with the public segment stages."""
    if alpha is None and background is None:
        background = segment.estimate_background(rgb)
    mask = segment.foreground_mask(rgb, alpha, erode_px=1, background=background)
    light = segment.lightness(rgb)
    mask = segment.reject_highlights_shadows(light, mask, rgb=None if grey else rgb)
    feats = segment.colour_features(rgb, light, grey, 4 * width_px, mask)
    if model is None:
        if mask.sum() < 50:
            return mask, None, None, background, None
        model = segment.fit_colour_model(feats[mask], light[mask])
        if model is None:
            return mask, None, None, background, None
    score = segment.colour_score(feats, model)
    labels = segment.label_colours(feats, model, mask, smooth=3, score=score)
    return mask, labels, model, background, score


def stripe_value(photo: Photo, settings: ScanSettings = ScanSettings()):
    """The working-scale picture of the stripes, or a reason string.

    Returns (value, mask, width, scale, stages): ``value`` float32 H×W in [0, 1] (1 = white,
    the label lightly blurred so that boundaries fall at the 0.5 crossings), ``mask`` bool
    (the object minus highlights and shadows), ``width`` the mean stripe width (px) at the
    working scale, ``scale`` working px per photo px.
    """
    stages: dict = {}
    h0, w0 = photo.rgb.shape[:2]
    image = photo.rgb if photo.alpha is None else photo.rgba
    probe = min(1.0, settings.probe_side_px / max(h0, w0))
    small = _resize(image, probe)
    alpha = None if photo.alpha is None else small[..., 3].astype(np.float32) / 255
    mask, labels, model, background, _ = _labels(np.ascontiguousarray(small[..., :3]), alpha, photo.grey, 8.0)
    if labels is None:
        return "no object in the photo"
    stages["colour_separation"] = round(model.d, 2)
    if model.d < settings.min_separation:
        return "the object does not show two distinct colours"
    width = layer_width(labels)
    if not math.isfinite(width):
        return "no stripes on the object"
    width_full = width / probe
    stages["layer_width_px"] = round(width_full, 2)
    if width_full < settings.min_stripe_px:
        return f"stripes are {width_full:.1f} px wide: too fine to read"
    ys, xs = np.nonzero(mask)
    pad = 8
    x0, y0 = max(0, int(xs.min() / probe) - pad), max(0, int(ys.min() / probe) - pad)
    x1, y1 = min(w0, int((xs.max() + 1) / probe) + pad), min(h0, int((ys.max() + 1) / probe) + pad)
    scale = min(settings.max_upscale, settings.target_width_px / width_full)
    crop = _resize(image[y0:y1, x0:x1], scale)
    alpha = None if photo.alpha is None else crop[..., 3].astype(np.float32) / 255
    mask, labels, _, _, score = _labels(np.ascontiguousarray(crop[..., :3]), alpha, photo.grey,
                                 settings.target_width_px, model, background)
    width = layer_width(labels)
    if not math.isfinite(width):
        return "no stripes at the working scale"
    if settings.use_score:  # the discriminant's means sit at ±d²/2: map them to 0 and 1
        value = np.clip(0.5 + score / np.float32(max(model.d, 1e-3) ** 2), 0, 1)
        value = cv2.GaussianBlur(value, (0, 0), 0.7)
    else:
        value = cv2.GaussianBlur((labels == segment.WHITE).astype(np.float32), (0, 0), 0.7)
    stages.update(scale=round(scale, 3), box=[x0, y0, x1, y1], width=round(width, 2))
    return value, mask, width, scale, stages


def normal_field(value: np.ndarray, mask: np.ndarray, width: float):
    """Stripe normals (nx, ny) and coherence (0–1), float32 H×W, from the structure tensor
    of ``value`` (gradient scale ``width``/3 px, averaging scale 1.5 ``width`` px). The sign
    of a normal is arbitrary."""
    f = np.where(mask, value - 0.5, 0).astype(np.float32)
    f = cv2.GaussianBlur(f, (0, 0), max(0.8, width / 3))
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    rho = max(1.5, 1.5 * width)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), rho)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), rho)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), rho)
    theta = 0.5 * np.arctan2(2 * jxy, jxx - jyy)
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / (jxx + jyy + 1e-12)
    return np.cos(theta).astype(np.float32), np.sin(theta).astype(np.float32), coherence.astype(np.float32)


def seed_points(mask: np.ndarray, count: int, border_px: float = 2.0) -> np.ndarray:
    """About ``count`` seeds (x, y) on a square grid over ``mask`` at least ``border_px`` inside."""
    inner = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3) > border_px
    area = int(inner.sum())
    if area == 0:
        return np.zeros((0, 2), np.float32)
    spacing = max(1, int(math.sqrt(area / count)))
    off = spacing // 2
    ys, xs = np.nonzero(inner[off::spacing, off::spacing])
    return np.stack([xs * spacing + off, ys * spacing + off], 1).astype(np.float32)


def trace_profiles(value, mask, nx, ny, coherence, seeds, step_px: float = 0.75, turn_cos: float = 0.8,
                   min_coherence: float = 0.3, max_steps: int | None = None):
    """Streamlines along the normal from every seed, both ways, all seeds at once.

    Returns (profiles, points): per seed the sampled ``value`` along its line (float32, in
    steps of ``step_px``, from one end to the other) and the (x, y) of every sample. A line
    stops at the mask edge, where the normal turns by more than acos(``turn_cos``) in one
    step or where the stripes lose coherence.
    """
    h, w = value.shape
    s = len(seeds)
    if max_steps is None:
        max_steps = int(math.hypot(h, w) / step_px) + 1
    x = np.concatenate([seeds[:, 0], seeds[:, 0]]).astype(np.float32)
    y = np.concatenate([seeds[:, 1], seeds[:, 1]]).astype(np.float32)
    xi, yi = x.astype(np.int32), y.astype(np.int32)
    dx = nx[yi, xi].copy()
    dy = ny[yi, xi].copy()
    dx[s:] *= -1
    dy[s:] *= -1
    alive = np.ones(2 * s, bool)
    values = np.full((max_steps, 2 * s), np.nan, np.float32)
    xs = np.zeros((max_steps, 2 * s), np.float32)
    ys = np.zeros((max_steps, 2 * s), np.float32)
    # one nearest-neighbour gather of (nx, ny, usable) and one bilinear gather of the value per step
    usable = (mask & (coherence >= min_coherence)).astype(np.float32)
    field = cv2.merge([nx, ny, usable])
    value = value.astype(np.float32)
    last = 0
    for k in range(max_steps):
        got = cv2.remap(field, x[None], y[None], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=(0, 0, 0))[0]
        ex, ey = got[:, 0], got[:, 1]
        dot = ex * dx + ey * dy
        alive &= (got[:, 2] > 0.5) & (np.abs(dot) >= turn_cos)
        if not alive.any():
            break
        sample = cv2.remap(value, x[None], y[None], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
        values[k] = np.where(alive, sample, np.nan)
        xs[k], ys[k] = x, y
        last = k + 1
        flip = np.where(dot < 0, np.float32(-1), np.float32(1))
        dx, dy = ex * flip, ey * flip
        x = x + np.float32(step_px) * dx * alive
        y = y + np.float32(step_px) * dy * alive
    values, xs, ys = values[:last], xs[:last], ys[:last]
    profiles, points = [], []
    for i in range(s):
        fwd = values[:, i]
        bwd = values[1:, s + i]
        nf = int(np.isfinite(fwd).sum())
        nb = int(np.isfinite(bwd).sum())
        profiles.append(np.concatenate([bwd[:nb][::-1], fwd[:nf]]))
        px = np.concatenate([xs[1:, s + i][:nb][::-1], xs[:nf, i]])
        py = np.concatenate([ys[1:, s + i][:nb][::-1], ys[:nf, i]])
        points.append(np.stack([px, py], 1))
    return profiles, points


def run_lengths(profile: np.ndarray, step_px: float = 0.75, min_run_px: float = 1.0):
    """Complete runs of one profile: (lengths px, centre sample index), speckle merged.

    Boundaries are the 0.5 crossings of the interpolated value; the runs before the first
    and after the last boundary are cut by the line's ends and dropped. A run shorter than
    ``min_run_px`` joins its two neighbours into one run.
    """
    b = profile > 0.5
    idx = np.nonzero(b[1:] != b[:-1])[0]
    if len(idx) < 2:
        return np.zeros(0), np.zeros(0)
    v0, v1 = profile[idx], profile[idx + 1]
    t = idx + (0.5 - v0) / (v1 - v0)
    starts, ends = list(t[:-1]), list(t[1:])
    while len(starts):
        lengths = (np.asarray(ends) - np.asarray(starts)) * step_px
        i = int(np.argmin(lengths))
        if lengths[i] >= min_run_px:
            break
        if i == 0 or i == len(starts) - 1:  # at a line end: its merged run would be cut
            j0, j1 = (0, 2) if i == 0 else (i - 1, i + 1)
            del starts[j0:j1], ends[j0:j1]
        else:
            ends[i - 1] = ends[i + 1]
            del starts[i:i + 2], ends[i:i + 2]
    starts, ends = np.asarray(starts), np.asarray(ends)
    return (ends - starts) * step_px, (starts + ends) / 2


def fit_log_m(abs_ratios: np.ndarray, log_n: float, iterations: int = 40) -> float | None:
    """log M from |log ratios| of neighbouring runs: EM of a half-normal at 0 plus a normal
    at log M (one shared spread) plus uniform outliers on [0, 0.85 log N]; several starts,
    no prior M. None with too few values or no second mode."""
    top = 0.85 * log_n
    x = np.asarray(abs_ratios, np.float64)
    x = x[x < top][:: max(1, len(x) // 6000)]
    if len(x) < 30:
        return None
    best = None
    for mu0 in (0.35, 0.6, 0.9, 1.2):
        if mu0 >= top:
            continue
        mu, sd, w = mu0, 0.12, np.array([0.45, 0.45, 0.1])
        for _ in range(iterations):
            p0 = w[0] * 2 * np.exp(-0.5 * (x / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
            p1 = w[1] * np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
            p2 = np.full_like(x, w[2] / top)
            tot = p0 + p1 + p2 + 1e-300
            r0, r1, r2 = p0 / tot, p1 / tot, p2 / tot
            w = np.array([r0.sum(), r1.sum(), r2.sum()]) / len(x)
            w = np.maximum(w, 1e-3)
            w /= w.sum()
            mu = float(np.clip((r1 * x).sum() / (r1.sum() + 1e-12), 0.2, top))
            var = ((r0 * x * x).sum() + (r1 * (x - mu) ** 2).sum()) / (r0.sum() + r1.sum() + 1e-12)
            sd = float(np.clip(math.sqrt(var), 0.03, 0.5))
        loglik = float(np.log(tot).sum())
        if w[1] > 0.1 and mu > 2.0 * sd and (best is None or loglik > best[0]):
            best = (loglik, mu)
    return None if best is None else best[1]


def strings_in_runs(lengths: np.ndarray, log_m: float, log_n: float, margin: float = 0.1,
                    max_ratio: float = 1.6, local_runs: int = 4, alternate: bool = True,
                    data_bits: int | None = None, loose: float = 0.25):
    """The data bit strings (printed order) between consecutive markers of one profile.

    Returns [(data bits, index of the first marker run, |log ratio| of every data bit)].
    A marker is a run thicker than √(M·N) × the local thin-layer level (25th percentile of
    the runs within ± ``local_runs``). With ``data_bits`` (a length hint) the markers are
    instead matched in pairs exactly ``data_bits`` + 4 runs apart, both ends at least
    ``cut − loose·log M`` above the level and no marker between them. A string is dropped
    when a ratio is ambiguous (``margin``) or too large (``max_ratio``), when its thick and
    thin layers do not alternate, when the first switch after the two thin start layers is
    not upwards, or when its guards are wrong.
    """
    n = len(lengths)
    if n < 6:
        return []
    logl = np.log(lengths)
    pad = np.pad(logl, local_runs, mode="reflect")
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * local_runs + 1)
    level = np.partition(windows, local_runs // 2, axis=1)[:, local_runs // 2]  # 25th percentile
    cut = (log_m + log_n) / 2
    marker = logl - level >= cut
    at = np.nonzero(marker)[0]
    if data_bits is None:
        pairs = zip(at[:-1], at[1:])
    else:  # both ends may stand out less, but none between them may stand out at all
        near = np.nonzero(logl - level >= cut - loose * log_m)[0]
        gap = data_bits + 4
        ok = set(near.tolist())
        strong = np.cumsum(marker)
        pairs = [(i, i + gap) for i in near if i + gap in ok and strong[i + gap - 1] == strong[i]]
    out = []
    half = log_m / 2
    for i, j in pairs:
        if j - i < 4:
            continue
        r = np.diff(logl[i + 1:j])
        a = np.abs(r)
        if np.any(np.abs(a - half) < margin * half) or np.any(a > max_ratio * log_m):
            continue
        ones = r[a >= half]
        if alternate and np.any(ones[1:] * ones[:-1] > 0):  # thickness switches h ↔ M·h: signs alternate
            continue
        pair_bits = "".join("1" if v >= half else "0" for v in a)
        data = codec.frame_from_pair_bits(pair_bits)
        # from the two thin layers after the start marker the first switch is up (h → M·h)
        if not data or not len(ones) or (ones[0] < 0 if pair_bits[0] == "0" else ones[-1] > 0):
            continue
        out.append((data, int(i), a[1:-1] if pair_bits[0] == "0" else a[::-1][1:-1]))
    return out


def vote(strings: list[tuple], log_m: float):
    """Bitwise majority of equal-length strings ``(bits, site key, |log ratio| per bit)``,
    each site weighted 1 in all.

    Returns (bits, min agreement, sites, exact sites, min margin): the margin of a bit is
    |median |log ratio| − log M/2| / (log M/2) over the strings — a bit read near the
    threshold everywhere is a systematic error that agreement cannot reveal."""
    weight: dict = {}
    for _, key, _ in strings:
        weight[key] = weight.get(key, 0) + 1
    length = len(strings[0][0])
    ones = np.zeros(length)
    total = 0.0
    for bits, key, _ in strings:
        w = 1.0 / weight[key]
        ones += w * (np.frombuffer(bits.encode(), np.uint8) == ord("1"))
        total += w
    share = ones / total
    bits = "".join("1" if s > 0.5 else "0" for s in share)
    agreement = float(np.min(np.maximum(share, 1 - share)))
    exact = len({key for b, key, _ in strings if b == bits})
    half = log_m / 2
    margin = float(np.min(np.abs(np.median(np.stack([m for _, _, m in strings]), axis=0) - half)) / half)
    return bits, agreement, len(weight), exact, margin


def scan_decode(image: np.ndarray | Photo, alpha: np.ndarray | None = None, *, bits: int | None = None,
                check: str = "crc8", ecc_symbols: int = 0, M: float | None = None, N: float = codec.DEFAULT_N,
                settings: ScanSettings = ScanSettings(), stages: dict | None = None) -> ScanResult | None:
    """Read a tag by tracing profiles across the stripes; None (abstain) when in doubt.

    Inputs as :func:`layercode.decode.decode_image`: ``image`` a Photo or an array
    (``alpha`` optional), ``bits`` the ID length if known, ``check``/``ecc_symbols`` the
    payload format, ``M`` the bit ratio (estimated when None), ``N`` the marker thickness in
    h. ``stages`` (a dict, optional) receives diagnostics, including ``reason`` on refusal.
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
    value, mask, width, _, st = got
    stages.update(st)
    nx, ny, coh = normal_field(value, mask, width)
    seeds = seed_points(mask, settings.seeds, border_px=1.0)
    if len(seeds) < settings.min_sites:
        return refuse("the object is too small")
    profiles, points = trace_profiles(value, mask, nx, ny, coh, seeds, settings.step_px, settings.turn_cos)
    runs = [run_lengths(p, settings.step_px, settings.min_run_px) for p in profiles]
    stages["seeds"] = len(seeds)
    log_n = math.log(N)
    if M is None:
        ratios = [np.abs(np.diff(np.log(r))) for r, _ in runs if len(r) >= 2]
        if not ratios:
            return refuse("no stripes crossed by the profiles")
        log_m = fit_log_m(np.concatenate(ratios), log_n)
        if log_m is None:
            return refuse("no two thickness ratios (0 and log M) in the profiles")
    else:
        codec.check_parameters(M, N)
        log_m = math.log(M)
    stages["M_estimate"] = round(math.exp(log_m), 3)
    if log_m >= log_n - 0.1:
        return refuse(f"M = {math.exp(log_m):.2f} is not below N = {N}")

    cell = settings.cell_widths * width
    want = None
    if bits is not None:
        want = total_bits(PayloadFormat(bits=bits, check=check, ecc_symbols=ecc_symbols))
    groups: dict[int, list] = {}
    for (lengths, centres), pts in zip(runs, points):
        for data, i, mags in strings_in_runs(lengths, log_m, log_n, settings.margin, settings.max_ratio,
                                       settings.local_runs, settings.alternate,
                                       want if bits is not None else None, settings.loose):
            if bits is not None and len(data) != want:
                continue
            x, y = pts[min(len(pts) - 1, int(round(centres[i])))]
            groups.setdefault(len(data), []).append((data, (int(x // cell), int(y // cell)), mags))
    sites = {L: len({k for _, k, _ in g}) for L, g in groups.items()}
    stages["lengths"] = dict(sorted(sites.items(), key=lambda kv: -kv[1])[:5])
    if not groups:
        return refuse("no complete string between two markers")
    all_sites = len({k for g in groups.values() for _, k, _ in g})
    best = None
    for length in sorted(groups, key=lambda L: -sites[L])[:3]:
        fmt = PayloadFormat(bits=bits, check=check, ecc_symbols=ecc_symbols) if bits is not None \
            else formats_for_length(length, check, ecc_symbols)
        if fmt is None:
            continue
        voted, agreement, count, exact, margin = vote(groups[length], log_m)
        payload = decode_payload(voted, fmt)
        cand = (payload.check != "failed", count, length, fmt, voted, agreement, exact, payload, margin)
        if best is None or cand[:2] > best[:2]:
            best = cand
    if best is None:
        return refuse("no string length matches the payload format")
    passed, count, length, fmt, voted, agreement, exact, payload, margin = best
    share = count / all_sites
    stages.update(sites=count, exact=exact, agreement=round(agreement, 3), share=round(share, 3),
                  margin=round(margin, 3))
    open_raw = bits is None and fmt.is_raw
    reasons = []
    if not passed:
        reasons.append("the check bits do not match")
    if count < settings.min_sites:
        reasons.append(f"only {count} sites read {length} bits")
    if exact < settings.min_exact:
        reasons.append(f"only {exact} sites read exactly the voted bits")
    if agreement < settings.min_agreement:
        reasons.append(f"a bit is uncertain (agreement {agreement:.2f})")
    if margin < (settings.min_margin if fmt.is_raw else 0.0):
        reasons.append(f"a bit's thickness ratio is too close to the threshold (margin {margin:.2f})")
    if share < (settings.open_share if bits is None else settings.min_share):
        reasons.append(f"profiles disagree on the length ({share:.0%} read {length} bits)")
    if open_raw and length < settings.open_raw_min_bits:
        reasons.append(f"{length} bits without a check is too short to trust")
    if reasons:
        return refuse("; ".join(reasons))
    confidence = agreement * (1 - 0.5 ** exact) * min(1.0, 1.5 * share)
    seconds = time.perf_counter() - start
    stages["seconds"] = seconds
    return ScanResult(bits=voted, id=payload.id, check=payload.check, confidence=round(confidence, 3),
                      profiles=count, exact=exact, lengths=dict(stages["lengths"]), M=math.exp(log_m),
                      seconds=seconds, stages=stages)
