"""Decoding LayerCode tags from one photo (paper §4, Appendix A).

Stages, each a plain function in its own module:

- :mod:`~layercode.decode.io` — safe reading → RGB uint8 + alpha;
- :mod:`~layercode.decode.segment` — object mask, highlight/shadow rejection, black/white labels;
- :mod:`~layercode.decode.regions` — regions, adjacency, normals, thickness samples;
- :mod:`~layercode.decode.ratios` — per-edge log ratios, the log M mixture, markers;
- :mod:`~layercode.decode.walk` — decoding paths, voting, early termination;
- :mod:`~layercode.decode.overlay` — a picture of what was read.

:func:`decode_image` runs them all at a working scale chosen from the estimated layer width.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace

import numpy as np

from layercode import codec
from layercode.decode import ratios, regions, segment, walk
from layercode.decode.io import MAX_PIXELS, REDUCTIONS, Photo, photo_from_array, read_photo, rgb_part
from layercode.decode.result import BLANK_REASON, DecodeResult, vote_confidence
from layercode.payload import PayloadFormat, decode_payload, format_for, total_bits

__all__ = ["decode_image", "decode_file", "DecodeResult", "Settings", "read_photo", "read_for_decoding",
           "photo_from_array"]


@dataclass(frozen=True)
class Settings:
    """Tunable constants of the decoder (units in the names; ``_px`` at the working scale)."""

    probe_side_px: int = 512          # long side of the first, coarse look
    target_width_px: float = 9.0     # mean stripe width wanted at the working scale
    max_upscale: float = 4.0
    min_stripe_px: float = 2.0        # narrower stripes at full resolution: refuse
    min_separation: float = 0.8       # colour clusters closer than this (pooled σ): no two colours
    slide_widths: float = 4.0         # dead ends may slide this far along the layer (0 = off)
    cell_widths: float = 4.0          # boundary pieces are cut into squares of this many stripe widths
    subpixel: bool = False            # place boundaries at the colour score's zero crossings
    gamma_photos: bool = True         # colour features of photos without alpha from gamma-encoded values
    colour_bias: bool = True          # measure and remove the per-image black/white boundary shift
    bias_window: float = 0.3          # the shift is the mode of the bit-0 signed ratios within this (0: median)
    bias_levels: float = 0.2          # the mode search starts at this quantile's difference between the colours
    bias_threshold: bool = True       # remove the shift by moving the label threshold (else the thicknesses)
    per_edge: int = 16                # thickness samples per boundary piece
    delta: float = 0.35               # direction agreement of consecutive steps (paper's Δ)
    level_bits: bool = True           # bits from thin/thick layer levels (False: each ratio, the paper's rule)
    min_paths: int = 64               # early termination: paths before the agreement check (K)
    agree: float = 0.8                # early termination: per-bit agreement
    max_paths: int = 400 
    max_expansions: int = 20000
    # Abstention (calibrated on the authors' images, raw 24-bit payloads, see docs/decoder.md):
    accept_exact: int = 4             # start crossings whose string equals the voted bits
    accept_agreement: float = 0.55    # weighted share of the majority, for every bit
    accept_margin: float = 0.25       # |weighted median |log ratio| − log M/2| / (log M/2), every bit
    accept_orientation: float = 0.9   # weighted share of the strings read in the voted direction
    accept_share: float = 0.34        # share of the starts that read the chosen length
    open_raw_share: float = 0.5       # the same for a raw payload of unknown length
    checked_share: float = 0.1        # the same with check bits (below accept_share: the raw agreement and margin)
    thin_share: float = 0.2           # with check bits below this share, the raw exact starts as well
    open_raw_min_bits: int = 8        # shortest raw payload accepted without a length hint
    # With check bits (CRC or Reed–Solomon) a wrong read is caught anyway: looser limits.
    checked_exact: int = 2
    checked_agreement: float = 0.6
    checked_margin: float = 0.0
    # A refused vote looked at again (layercode.decode.readers): at this × the working scale,
    # where at least closer_exact start crossings read it exactly
    closer: float = 1.5
    closer_exact: int = 2

    def looking_closer(self) -> "Settings":
        """These settings at ``closer`` × the working scale: every stripe that many times wider."""
        return replace(self, target_width_px=self.target_width_px * self.closer, closer=1.0)


class _Laps:
    """Stage timings (ms) collected into ``stages["ms"]``."""

    def __init__(self, stages: dict):
        self.times = stages.setdefault("ms", {})
        self.last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = round(1000 * (now - self.last), 1)
        self.last = now


def _no_tag(reason: str, start: float, stages: dict, detail=None) -> DecodeResult:
    return DecodeResult(False, reason=reason, seconds=time.perf_counter() - start, stages=stages, detail=detail)


def _labels_at(photo: Photo, scale: float, model, background, width_px: float | None, box=None,
               linear: bool = True):
    """(mask, colour model, background, labels) of the photo (cropped to ``box`` = (x0, y0,
    x1, y1) full-resolution px) resized by ``scale``."""
    if box is None:
        image = photo.shrunk(scale)
    else:
        image = photo.resized(box, scale)
    rgb = rgb_part(image)
    alpha = None if photo.alpha is None else image[..., 3].astype(np.float32) * np.float32(1 / 255)
    light = segment.lightness(rgb)

    def find():
        return segment.object_mask(rgb, alpha, photo.grey, background, scale, (0, 0) if box is None else box[:2],
                                   light=light)

    # the first look is the profile reader's: its mask is kept on the photo
    mask, background = photo.kept(("object", scale), find) if box is None and background is None else find()
    feats = segment.colour_features(rgb, light, photo.grey, 4 * (width_px or 8.0), mask, linear=linear)
    if model is None:
        if mask.sum() < 50:
            return mask, None, background, None, None
        model = segment.fit_colour_model(feats, light, where=mask)
        if model is None:
            return mask, None, background, None, None
    score = segment.colour_score(feats, model)
    labels = segment.label_colours(feats, model, mask, smooth=3, score=score)
    return mask, model, background, labels, score


def _object_box(mask: np.ndarray, probe: float, shape: tuple[int, int], margin_px: int = 8):
    """Bounding box (x0, y0, x1, y1) at full resolution of the probe ``mask``."""
    ys, xs = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))  # (the rows and columns used)
    h, w = shape
    x0 = max(0, int(xs.min() / probe) - margin_px)
    y0 = max(0, int(ys.min() / probe) - margin_px)
    x1 = min(w, int((xs.max() + 1) / probe) + margin_px)
    y1 = min(h, int((ys.max() + 1) / probe) + margin_px)
    return x0, y0, x1, y1


def _formats(bits: int | None, check: str, ecc_symbols: int):
    """(accept(length) predicate, format for a length) for a hint or an open length."""
    def fmt_for(L: int):
        return None if L < 4 and bits is None else format_for(L, bits, check, ecc_symbols)

    return (lambda L: fmt_for(L) is not None), fmt_for


def decode_image(image: np.ndarray | Photo, alpha: np.ndarray | None = None, *, bits: int | None = None,
                 check: str = "crc8", ecc_symbols: int = 0, M: float | None = None, N: float = codec.DEFAULT_N,
                 settings: Settings = Settings(), keep_detail: bool = False) -> DecodeResult:
    """Decode the LayerCode tag in one photo.

    ``image``: H×W×3 RGB (or grey, RGBA; uint8/uint16/float) or a :class:`Photo`; ``alpha``
    optional H×W object mask. ``bits``: number of ID bits if known (a hint; without it the
    string length is found between markers and the format with ``check``/``ecc_symbols``
    that matches is used; ``check="none"`` and no ECC is the authors' raw layout). ``M``:
    bit-1 ratio if known (default: estimated from the photo); ``N``: marker thickness in h.
    The result abstains (``found`` False, with a ``reason``) rather than guess.
    """
    photo = image if isinstance(image, Photo) else photo_from_array(image, alpha)
    start = time.perf_counter()
    stages: dict = {}
    clock = _Laps(stages)
    accept, fmt_for = _formats(bits, check, ecc_symbols)
    h0, w0 = photo.rgb.shape[:2]

    # 1. A coarse look: colours, object, stripe width.
    probe, linear, (mask, model, background, labels, _) = _first_look(photo, settings)
    if labels is None:
        return _no_tag("no object in the photo (empty scene)", start, stages)
    stages["colour_separation"] = round(model.d, 2)
    if model.d < settings.min_separation:
        return _no_tag("the object does not show two distinct colours", start, stages)
    width_probe = regions.layer_width(labels)
    if not math.isfinite(width_probe):
        return _no_tag("no stripes: the object shows no layer boundaries", start, stages)
    width_full = width_probe / probe
    stages["layer_width_px"] = round(width_full, 2)
    if width_full < settings.min_stripe_px:
        return _no_tag(f"stripes are {width_full:.1f} px wide: too fine to read", start, stages)

    clock.lap('probe')
    # 2. The working scale.
    scale = min(settings.max_upscale, settings.target_width_px / width_full)
    stages["scale"] = round(scale, 3)
    box = _object_box(mask, probe, (h0, w0))
    stages["box"] = list(box)
    mask, model, background, labels, score = _labels_at(photo, scale, model, background, settings.target_width_px, box,
                                                        linear=linear)
    width = regions.layer_width(labels)
    if not math.isfinite(width):
        return _no_tag("no stripes at the working scale", start, stages)

    clock.lap('labels')

    # 3. Regions, edges, thickness ratios.
    def layer_pieces(labels, score, far: bool = True):
        """(regions, boundary pieces, thickness samples) of ``labels``; None without a boundary."""
        reg = regions.label_regions(labels, min_area=max(4, int(0.15 * width * width)))
        bnd = regions.boundary(reg.ids, labels, sigma=max(1.0, width / 4), cell_px=settings.cell_widths * width)
        if bnd.segments == 0:
            return None
        samples = regions.thickness_samples(reg.ids, bnd, max_len=5 * width, per_segment=settings.per_edge,
                                            score=score if settings.subpixel else None, colour=reg.colour, far=far)
        return reg, bnd, samples

    relabel = settings.colour_bias and settings.bias_threshold  # the first samples only measure the bias
    pieces = layer_pieces(labels, score, far=not relabel)
    clock.lap('pieces')
    if pieces is None:
        return _no_tag("no boundaries between black and white regions", start, stages)
    reg, bnd, samples = pieces
    if settings.colour_bias:
        delta, _ = ratios.colour_bias(samples, reg.colour, window=settings.bias_window,
                                      levels=settings.bias_levels)
        stages["colour_bias_px"] = round(delta, 3)
        clock.lap('bias')
        if relabel:
            wanted, shift = ratios.threshold_shift(score, samples, delta, cap=0.25 * model.d ** 2)
            stages["colour_bias_score"] = round(shift, 3)
            score = score - np.float32(shift)
            labels = segment.label_colours(None, model, mask, smooth=3, score=score)
            pieces = layer_pieces(labels, score)
            if pieces is None:
                return _no_tag("no boundaries between black and white regions", start, stages)
            reg, bnd, samples = pieces
            if shift != wanted:
                # the threshold could not move far enough: take the rest off the thicknesses
                # (only then: re-measuring after every move gained 5 reads and 4 misreads)
                delta, _ = ratios.colour_bias(samples, reg.colour, window=settings.bias_window,
                                              levels=settings.bias_levels)
                stages["colour_bias_left_px"] = round(delta, 3)
            else:
                delta = 0.0
            clock.lap('relabel')
        samples = ratios.remove_colour_bias(samples, reg.colour, delta)
    clock.lap('samples')
    edges = ratios.edge_table(samples, bnd.seg_a, bnd.seg_b)
    stages.update(regions=reg.count, pieces=len(edges))
    good = np.isfinite(edges.r) & (edges.n >= 3)
    if M is None:
        mix = ratios.fit_log_m(edges.r[good], np.minimum(edges.n[good], 20))
        if mix is None:
            return _no_tag("too few layer boundaries to measure thickness ratios", start, stages)
        log_m = mix.log_m
        stages["M_estimate"] = round(mix.M, 3)
    else:
        log_m = math.log(M)
    log_n = math.log(N)
    if log_m >= log_n - 0.1:
        return _no_tag(f"estimated M = {math.exp(log_m):.2f} is not below the marker ratio N = {N}", start, stages)
    markers = ratios.find_markers(edges, reg.count, log_m, log_n)
    stages["markers"] = int(len(markers))
    detail = dict(scale=scale, box=box, regions=reg, labels=labels, boundary=bnd) if keep_detail else None
    if len(markers) == 0:
        return _no_tag("no marker layer found", start, stages, detail)

    clock.lap('ratios')
    # 4. Paths, votes.
    centres = np.stack([np.bincount(bnd.segment, bnd.p[:, 1], bnd.segments),
                        np.bincount(bnd.segment, bnd.p[:, 0], bnd.segments)], 1) \
        / np.maximum(np.bincount(bnd.segment, minlength=bnd.segments), 1)[:, None]
    graph = walk.build_graph(edges, samples, centres=centres, slide_px=settings.slide_widths * width)
    rule = walk.StepRule(log_m, log_n, levels=settings.level_bits)
    starts = walk.start_crossings(graph, rule)
    stages["starts"] = len(starts)
    if detail is not None:
        detail.update(graph=graph, starts=starts, rule=rule)
    max_pairs = total_bits(PayloadFormat(bits, check, ecc_symbols)) + 2 if bits is not None else 130
    clock.lap('graph')
    taken: list = []
    groups, examined = walk.collect_paths(
        graph, starts, rule, accept, delta=settings.delta, max_pairs=max_pairs,
        min_paths=settings.min_paths, agree=settings.agree, max_paths=settings.max_paths,
        max_expansions=settings.max_expansions, pair_length=max_pairs if bits is not None else None,
        taken_out=taken)
    if bits is None:
        # the open search proposes lengths; re-read the walks with matched markers for them
        for length in sorted(groups, key=lambda L: -len({p.start for p in groups[L]}))[:2]:
            again = walk.strings_of_length(graph, taken, rule, length)
            if len({p.start for p in again}) > len({p.start for p in groups[length]}):
                groups[length] = again
    total = sum(len(v) for v in groups.values())
    stages.update(paths_examined=examined, paths_framed=total,
                  lengths={int(k): len(v) for k, v in sorted(groups.items(), key=lambda kv: -len(kv[1]))[:5]})
    if total == 0:
        return _no_tag("no complete path between two markers", start, stages, detail)

    clock.lap('walks')
    best = None
    total_starts = sum(len({p.start for p in g}) for g in groups.values())
    for length in sorted(groups, key=lambda L: -len({p.start for p in groups[L]}))[:3]:
        fmt = fmt_for(length)
        v = walk.vote(groups[length], log_m)
        payload = decode_payload(v.bits, fmt)
        share = v.starts / total_starts
        conf = vote_confidence(v.min_agreement, v.min_margin, v.exact, share)
        cand = (payload.check != "failed", conf, length, fmt, v, payload, share)
        if best is None or cand[:2] > best[:2]:
            best = cand
    passed, conf, length, fmt, v, payload, share = best
    if detail is not None:
        detail["paths"] = v.paths
    result = DecodeResult(False, bits=v.bits, id=payload.id, check=payload.check, confidence=conf,
                          paths=v.count, format=fmt.to_dict(), stages=stages, detail=detail)
    stages.update(min_agreement=v.min_agreement, share=share, vote_starts=v.starts,  # (unrounded: bench_calibration)
                  exact_starts=v.exact, exact_markers=v.exact_markers,
                  min_margin=v.min_margin, orientation=v.orientation)
    # check bits vouch for the bits; but on a length most starts did not read, a misframed
    # string passes a CRC-8 one time in 256: there the vote must also hold as a raw one, and
    # so where another length is read at more starts (a string cut short by a false marker)
    most = max(len({p.start for p in g}) for g in groups.values())
    vouched = not fmt.is_raw and share >= settings.accept_share and v.starts >= most
    need_exact = settings.accept_exact if fmt.is_raw or share < settings.thin_share else settings.checked_exact
    need_agree = settings.checked_agreement if vouched else settings.accept_agreement
    need_margin = settings.checked_margin if vouched else settings.accept_margin
    reasons = []
    if payload.blank:
        reasons.append(BLANK_REASON)
    elif payload.check == "failed":
        reasons.append("the check bits do not match")
    if v.exact < need_exact:
        reasons.append(f"only {v.exact} independent start(s) read exactly these bits")
    if v.min_agreement < need_agree:
        reasons.append(f"a bit is uncertain (agreement {v.min_agreement:.2f})")
    if v.min_margin < need_margin:
        reasons.append(f"a bit's thickness ratio is too close to the threshold (margin {v.min_margin:.2f})")
    if fmt.is_raw and v.orientation < settings.accept_orientation:
        reasons.append(f"paths disagree on the reading direction ({v.orientation:.0%} agree)")
    open_raw = bits is None and fmt.is_raw  # nothing but agreement vouches for the length
    if open_raw and length < settings.open_raw_min_bits:
        reasons.append(f"{length} bits without a check is too short to trust; give --bits")
    if share < (settings.open_raw_share if open_raw else settings.accept_share if fmt.is_raw else settings.checked_share):
        reasons.append(f"paths disagree on the length ({share:.0%} read {length} bits)")
    result.found = not reasons
    result.reason = "; ".join(reasons)
    if not result.found:
        result.id = None
    result.seconds = time.perf_counter() - start
    return result


def _first_look(photo: Photo, settings: Settings):
    """The coarse look that starts :func:`decode_image`, with the photo's long side at
    ``settings.probe_side_px``: (probe scale, linear colour features?, :func:`_labels_at`'s
    (mask, model, background, labels, score))."""
    probe = min(1.0, settings.probe_side_px / max(photo.rgb.shape[:2]))
    linear = photo.alpha is not None or not settings.gamma_photos
    return probe, linear, _labels_at(photo, probe, None, None, None, linear=linear)


def stripe_width_px(photo: Photo, settings: Settings = Settings()) -> float:
    """Median stripe width (px of ``photo``) seen by the graph decoder's first look; NaN
    where it sees no object or no stripes."""
    probe, _, (_, _, _, labels, _) = _first_look(photo, settings)
    return math.nan if labels is None else regions.layer_width(labels) / probe


LARGE_JPEG_PX = 24_000_000
"""JPEGs of this many pixels or more (a phone's 48 Mpx mode, a camera's 24–45 Mpx) may be
decoded at a reduced size. Whole, a 38 Mpx JPEG takes 0.40 s to decode on this machine; the
look at 1/8 that decides costs about 0.05 s, so smaller photos are always read whole."""


def read_for_decoding(path: str | os.PathLike, max_pixels: int = MAX_PIXELS,
                      settings: Settings = Settings()) -> Photo:
    """Read ``path`` safely (:func:`read_photo`) at the size the readers need: a large JPEG
    (:data:`LARGE_JPEG_PX`) whose stripes are wide is decoded at 1/2, 1/4 or 1/8 of its size,
    keeping its stripes at least twice as wide as the widest any reader works at (the graph
    decoder's closer look); anything else is read whole. The stripes are measured on a
    first copy decoded at 1/8 or 1/4 (long side ≥ the first look's)."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            jpeg, (width, height) = img.format == "JPEG", img.size
    except Exception:  # (read_photo says what is wrong with the file)
        jpeg, width, height = False, 0, 0
    first = max((r for r in REDUCTIONS if max(width, height) // r >= settings.probe_side_px), default=1)
    if not jpeg or width * height < LARGE_JPEG_PX or first == 1:
        return read_photo(path, max_pixels=max_pixels)
    glance = read_photo(path, max_pixels=max_pixels, reduce=first)
    stripes = stripe_width_px(glance, settings) / glance.file_scale  # (px of the file)
    wanted = 2 * settings.target_width_px * settings.closer
    reduce = max((r for r in REDUCTIONS if stripes / r >= wanted), default=1) if math.isfinite(stripes) else 1
    return glance if reduce == first else read_photo(path, max_pixels=max_pixels, reduce=reduce)


def decode_file(path: str | os.PathLike, *, max_pixels: int = MAX_PIXELS, **kwargs) -> DecodeResult:
    """Read ``path`` safely at the size the readers need (:func:`read_for_decoding`) and
    decode it (see :func:`decode_image`); ``seconds`` excludes reading."""
    photo = read_for_decoding(path, max_pixels=max_pixels)
    result = decode_image(photo, **kwargs)
    result.file = os.fspath(path)
    return result
