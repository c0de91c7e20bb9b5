"""Decoder stages and end-to-end decoding on synthetic stripe photos drawn with numpy.

The photos are two-colour bands whose thicknesses follow the codec's layout (known bits,
markers, copies), rotated, bent, shaded, noisy and with holes.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from layercode import codec
from layercode.decode import decode_image, ratios, regions, segment, walk

CODE = "100111111010001100111110"


def stripe_units(bits, copies=2, M=2.0, N=4.0):
    units = []
    for _ in range(copies):
        units += codec.encode_units(bits, M, N)[:-1]  # copies share their markers
    return units + [N]


def stripe_photo(bits=CODE, size=480, h_px=4.0, angle_deg=20.0, bend=0.0, holes=0, copies=2, M=2.0, N=4.0,
                 shading=0.4, noise=2.0, seed=0, colours=((205, 95, 95), (95, 105, 150)), shift_px=0.0):
    """RGB uint8 photo of coding layers on a black background, and the object mask.

    Layer boundaries are level lines of u = x·cosθ + y·sinθ (+ a quadratic bend along v);
    layer i spans units[i]·h_px px of u and alternates between the two colours. ``shift_px``
    moves every boundary that far into the odd (darker, "black") layers, as JPEG does.
    """
    rng = np.random.default_rng(seed)
    units = np.asarray(stripe_units(bits, copies, M, N))
    edges = np.concatenate([[0], np.cumsum(units)]) * h_px
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    t = np.deg2rad(angle_deg)
    u = (xx - size / 2) * np.cos(t) + (yy - size / 2) * np.sin(t)
    v = -(xx - size / 2) * np.sin(t) + (yy - size / 2) * np.cos(t)
    u = u + bend * (v / size) ** 2 * size + edges[-1] / 2
    layer = np.searchsorted(edges, u, side="right") - 1
    inside = (layer >= 0) & (layer < len(units)) & (np.abs(v) < size * 0.42)
    if shift_px:
        at = np.clip(layer, 0, len(units) - 1)
        near = np.minimum(u - edges[at], edges[at + 1] - u)
        layer = np.where((layer % 2 == 1) & (near < shift_px), layer + 1, layer)
    for _ in range(holes):
        hx, hy = rng.uniform(0.3, 0.7, 2) * size
        inside &= (xx - hx) ** 2 + (yy - hy) ** 2 > (size * 0.05) ** 2
    img = np.where((layer % 2 == 0)[..., None], np.array(colours[0], float), np.array(colours[1], float))
    shade = 1.0 - shading * (0.5 + 0.5 * np.sin(xx / size * 3.0 + yy / size * 2.0))
    linear = ((img / 255 + 0.055) / 1.055) ** 2.4 * shade[..., None]  # shading acts on linear light
    img = 255 * (1.055 * linear ** (1 / 2.4) - 0.055) + rng.normal(0, noise, (size, size, 3))
    img[~inside] = 0
    return np.clip(img, 0, 255).astype(np.uint8), inside, layer


# --- stages -------------------------------------------------------------------------------------

def test_foreground_mask_without_alpha_finds_the_object():
    img, inside, _ = stripe_photo()
    mask = segment.foreground_mask(img, None, erode_px=0)
    assert (mask == inside).mean() > 0.99


def test_labels_follow_the_layers_under_shading():
    img, inside, layer = stripe_photo(shading=0.5)
    light = segment.lightness(img)
    feats = segment.colour_features(img, light, False, 40, inside)
    model = segment.fit_colour_model(feats[inside], light[inside])
    labels = segment.label_colours(feats, model, inside, smooth=3)
    truth = np.where(layer % 2 == 0, segment.WHITE, segment.BLACK)  # the red layers are lighter
    assert model.d > 3
    assert (labels[inside] == truth[inside]).mean() > 0.97


def test_a_single_colour_object_shows_no_two_colours():
    img, inside, _ = stripe_photo(colours=((150, 110, 100), (150, 110, 100)), noise=6.0)
    light = segment.lightness(img)
    feats = segment.colour_features(img, light, False, 40, inside)
    model = segment.fit_colour_model(feats[inside], light[inside])
    assert model is None or model.d < 2.0


@pytest.mark.parametrize("ratio", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("angle", [0.0, 33.0])
def test_thickness_ratio_of_two_bands(ratio, angle):
    """Bands alternate between 8 px and 8·ratio px; every piece's ratio is ±log(ratio)."""
    size, h = 240, 8.0
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    t = np.deg2rad(angle)
    u = xx * np.cos(t) + yy * np.sin(t)
    period = h * (1 + ratio)
    phase = np.mod(u, period)
    labels = np.where(phase < h, segment.BLACK, segment.WHITE).astype(np.uint8)
    labels[:8], labels[-8:], labels[:, :8], labels[:, -8:] = 0, 0, 0, 0
    reg = regions.label_regions(labels)
    bnd = regions.boundary(reg.ids, labels, sigma=2.0, cell_px=40)
    samples = regions.thickness_samples(reg.ids, bnd, max_len=60)
    edges = ratios.edge_table(samples, bnd.seg_a, bnd.seg_b)
    good = np.isfinite(edges.r) & (edges.n >= 5)
    assert good.sum() > 10
    assert np.median(np.abs(np.abs(edges.r[good]) - math.log(ratio))) < 0.08


def test_mixture_estimates_log_m_without_a_prior():
    rng = np.random.default_rng(3)
    for M in (1.6, 2.0, 3.0):
        values = np.concatenate([rng.normal(0, 0.08, 400), rng.normal(math.log(M), 0.08, 300) * rng.choice([-1, 1], 300),
                                 rng.normal(math.log(4), 0.1, 30)])
        mix = ratios.fit_log_m(values)
        assert abs(mix.log_m - math.log(M)) < 0.05, (M, mix)


def test_strings_are_cut_at_markers_in_a_walk_profile():
    """A hand-made walk: layer thicknesses along it and the ratios between them."""
    units = [1, 1, 2, 2, 1, 4, 1, 1, 1, 2, 4]  # layers entered by the walk (start region: a marker)
    graph = walk.Graph(links={}, s=np.r_[np.log(1 / 4), np.diff(np.log(units))],
                       ly=np.log(np.array(units, float) * 6.0), s_end=np.full(len(units), np.nan),
                       s_start=np.full(len(units), np.nan), v=np.zeros((len(units), 2)),
                       x=np.zeros(len(units), int), y=np.zeros(len(units), int))
    rule = walk.StepRule(math.log(2), math.log(4))
    strings = walk.strings_in_walk(graph, tuple(range(len(units))), rule)
    assert [bits for _, bits, _ in strings] == ["0101", "001"]
    assert [c for c, _, _ in strings] == [(0, 1, 2, 3, 4, 5), (6, 7, 8, 9, 10)]
    # with a length hint only strings of that many pair bits are cut
    hinted = walk.strings_in_walk(graph, tuple(range(len(units))), rule, pair_length=3)
    assert [bits for _, bits, _ in hinted] == ["001"]


def test_majority_vote_weights_each_start_once():
    paths = [walk.Path((1,), "0", start=1)] * 5 + [walk.Path((2,), "1", start=2), walk.Path((3,), "1", start=3)]
    bits, agreement = walk.majority([p.pair_bits for p in paths], walk.start_weights(paths))
    assert bits == "1" and agreement[0] == pytest.approx(2 / 3)


def test_colour_bias_is_the_mode_of_the_bit0_pairs():
    """Thin/thin, thick/thick and bit-1 pairs with boundaries 0.4 px inside the black layers;
    the thick layers are all white (as one code can make them), so the bit-1 ratios are
    lopsided and the plain median of (h_white − h_black)/4 is pulled away from the shift."""
    rng = np.random.default_rng(1)
    delta, h = 0.4, 6.0
    true_white = np.r_[np.full(200, h), np.full(100, 2 * h), np.full(400, 2 * h)]
    true_black = np.r_[np.full(200, h), np.full(100, 2 * h), np.full(400, h)]
    noise = rng.normal(0, 0.3, (2, len(true_white)))
    h_white = (true_white + 2 * delta + noise[0]).astype(np.float32)
    h_black = (true_black - 2 * delta + noise[1]).astype(np.float32)
    n = len(h_white)
    flip = rng.random(n) < 0.5  # the white layer on side a or b
    colour = np.array([0, segment.BLACK, segment.WHITE], np.int8)
    a = np.where(flip, 2, 1)
    b = 3 - a
    samples = regions.Samples(segment=np.zeros(n, np.int64), a=a, b=b, point=np.zeros((n, 2), np.float32),
                              normal=np.zeros((n, 2), np.float32), h_a=np.where(flip, h_white, h_black),
                              h_b=np.where(flip, h_black, h_white), cens_a=np.zeros(n, bool),
                              cens_b=np.zeros(n, bool), far_a=np.full(n, -1), far_b=np.full(n, -1))
    estimate, used = ratios.colour_bias(samples, colour)
    assert abs(estimate - delta) < 0.1
    assert 200 < used <= 400  # the bit-0 pairs, not the bit-1 ones
    median_only, _ = ratios.colour_bias(samples, colour, window=0)
    assert abs(median_only - delta) > 0.3  # what the mode avoids
    fixed = ratios.remove_colour_bias(samples, colour, estimate)
    r = np.log(fixed.h_b / fixed.h_a)
    assert abs(np.median(np.abs(r[:300]))) < 0.05  # bit-0 pairs: equal again
    assert abs(np.median(np.abs(r[300:])) - math.log(2)) < 0.05


def test_colour_features_in_gamma_encoded_values():
    img, inside, _ = stripe_photo(shading=0.0)
    light = segment.lightness(img)
    lin = segment.colour_features(img, light, False, 40, inside)
    gam = segment.colour_features(img, light, False, 40, inside, linear=False)
    assert np.allclose(lin[..., 2], gam[..., 2])  # the lightness detail is the same
    r, g, b = (img[inside].astype(np.float64) / 255).T
    assert np.allclose(gam[inside][:, 0], 100 * r / (r + g + b + 1e-2), atol=1e-3)
    assert not np.allclose(lin[inside][:, 0], gam[inside][:, 0], atol=1.0)


# --- end to end ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kw", [dict(), dict(angle_deg=-50.0), dict(bend=0.3), dict(holes=3),
                                dict(h_px=3.0), dict(h_px=6.0, size=700), dict(M=3.0, N=6.0, h_px=3.0)],
                         ids=["plain", "rotated", "bent", "holes", "thin", "thick", "M3"])
def test_decodes_synthetic_stripes(kw):
    img, _, _ = stripe_photo(**kw)
    result = decode_image(img, bits=24, check="none", N=kw.get("N", 4.0))
    assert result.found, result.reason
    assert result.bits == CODE
    assert result.id == int(CODE, 2)
    assert result.confidence > 0.8
    assert "M_estimate" in result.stages
    assert abs(result.stages["M_estimate"] - kw.get("M", 2.0)) < 0.3 * kw.get("M", 2.0)


def test_boundaries_shifted_into_black_are_measured_back():
    """Every boundary 1.3 px inside the black layers (thin black 1.4 px, thin white 6.6 px):
    read right once the bias is removed, and the bias is measured at the working scale."""
    img, _, _ = stripe_photo(h_px=4.0, shift_px=1.3)
    result = decode_image(img, bits=24, check="none")
    assert result.found and result.bits == CODE, result.reason
    assert abs(result.stages["colour_bias_px"] - 1.3 * result.stages["scale"]) < 0.35 * result.stages["scale"]
    assert abs(result.stages["M_estimate"] - 2.0) < 0.3
    from dataclasses import replace

    from layercode.decode import Settings

    plain = decode_image(img, bits=24, check="none", settings=replace(Settings(), colour_bias=False))
    assert not (plain.found and plain.bits == CODE)  # the shift is large enough to matter


def test_finds_the_length_and_the_crc_format_by_itself():
    from layercode.payload import PayloadFormat, encode_payload

    framed = encode_payload(1234567, PayloadFormat(bits=24, check="crc8"))
    img, _, _ = stripe_photo(framed, size=720, h_px=4.0, angle_deg=10.0)
    result = decode_image(img)  # no length hint; payload defaults (24 bits + crc8)
    assert result.found, result.reason
    assert result.id == 1234567 and result.check == "ok"
    assert result.format == {"bits": 24, "check": "crc8", "ecc_symbols": 0}


def test_a_wrong_length_hint_finds_nothing():
    img, _, _ = stripe_photo()
    result = decode_image(img, bits=20, check="none")
    assert not result.found


def test_alpha_is_used_as_the_object_mask():
    img, inside, _ = stripe_photo()
    img[~inside] = (255, 255, 255)  # a white background that only alpha can tell apart
    rgba = np.dstack([img, (inside * 255).astype(np.uint8)])
    result = decode_image(rgba, bits=24, check="none")
    assert result.found and result.bits == CODE


# --- refusals -----------------------------------------------------------------------------------

def test_refuses_a_plain_single_colour_shape():
    img, _, _ = stripe_photo(colours=((200, 100, 100), (200, 100, 100)))
    result = decode_image(img, bits=24, check="none")
    assert not result.found and result.id is None and result.reason


def test_refuses_noise():
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (300, 300, 3), dtype=np.uint8)
    assert not decode_image(img).found
    assert not decode_image(img, bits=24, check="none").found


def test_refuses_an_empty_transparent_image():
    rgba = np.zeros((200, 200, 4), np.uint8)
    result = decode_image(rgba)
    assert not result.found and "empty" in result.reason


def test_refuses_stripes_without_markers():
    size = 300
    xx = np.mgrid[0:size, 0:size][1]
    img = np.where(((xx // 6) % 2 == 0)[..., None], np.array([205, 95, 95]), np.array([95, 105, 150]))
    img = img.astype(np.uint8)
    img[:20], img[-20:] = 0, 0
    result = decode_image(img, bits=24, check="none")
    assert not result.found


def test_raw_payload_of_unknown_length_is_found():
    img, _, _ = stripe_photo()
    result = decode_image(img, check="none")
    assert result.found and result.bits == CODE and result.format["bits"] == 24


def test_short_raw_payload_needs_a_length_hint():
    img, _, _ = stripe_photo("101100")
    assert not decode_image(img, check="none").found
    result = decode_image(img, bits=6, check="none")
    assert result.found and result.bits == "101100"


# --- the fast stages equal their first, plain versions (kept here as the reference) ----------

def reference_march(ids, start, direction, region, max_len, step=1.0, score=None, sign=None):
    """The first march: one step at a time over the walks still inside."""
    n = len(start)
    length = np.full(n, np.nan, np.float32)
    reached = np.zeros(n, np.int32)
    where = np.zeros((n, 2), np.int64)
    last = np.rint(start[:, ::-1]).astype(np.int64)
    alive = np.arange(n)
    h, w = ids.shape
    t = step / 2
    framed = np.zeros((h + 2, w + 2), np.int32)
    framed[1:-1, 1:-1] = ids
    flat = framed.ravel()
    sx, sy = start[:, 0].astype(np.float32), start[:, 1].astype(np.float32)
    dx, dy = direction[:, 0].astype(np.float32), direction[:, 1].astype(np.float32)
    want = region.astype(np.int32)
    while alive.size and t <= max_len:
        xf = sx[alive] + np.float32(t) * dx[alive]
        yf = sy[alive] + np.float32(t) * dy[alive]
        xi = np.clip(np.rint(xf), -1, w).astype(np.int64)
        yi = np.clip(np.rint(yf), -1, h).astype(np.int64)
        value = flat[(yi + 1) * (w + 2) + xi + 1]
        done = value != want[alive]
        pos = np.stack([xf, yf], 1) if score is not None and done.any() else None
        idx = alive[done]
        est = np.full(idx.size, t - step / 2, np.float32)
        if score is not None and idx.size:
            t0 = max(t - step, 0.0)
            f1 = regions.bilinear(score, start[idx] + t0 * direction[idx]) * sign[idx]
            f2 = regions.bilinear(score, pos[done]) * sign[idx]
            cross = (f1 > 0) & (f2 < 0)
            frac = np.where(cross, f1 / np.where(cross, f1 - f2, 1.0), 0.5)
            est = np.where(cross, t0 + (t - t0) * frac, est).astype(np.float32)
        length[idx] = est
        reached[idx] = value[done]
        where[idx, 0], where[idx, 1] = yi[done], xi[done]
        if t > step:
            back = np.float32(t - step)
            last[idx, 0] = np.clip(np.rint(sy[idx] + back * dy[idx]), -1, h)
            last[idx, 1] = np.clip(np.rint(sx[idx] + back * dx[idx]), -1, w)
        alive = alive[~done]
        t += step
    censored = reached == 0
    length[np.isnan(length)] = max_len
    return length, censored, reached, where, last


def reference_boundary_pairs(ids):
    out_p, out_q = [], []
    for dy, dx in ((0, 1), (1, 0)):
        a = ids[: ids.shape[0] - dy, : ids.shape[1] - dx]
        b = ids[dy:, dx:]
        ys, xs = np.nonzero((a != b) & (a > 0) & (b > 0))
        p = np.stack([ys, xs], 1).astype(np.int32)
        out_p.append(p)
        out_q.append(p + np.array([dy, dx], np.int32))
    return np.concatenate(out_p), np.concatenate(out_q)


def reference_normal_field(labels, sigma):
    f = (labels == segment.BLACK).astype(np.float32) - (labels == segment.WHITE).astype(np.float32)
    f = cv2.GaussianBlur(f, (0, 0), sigma)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    norm = np.sqrt(gx * gx + gy * gy) + 1e-12
    return gx / norm, gy / norm


def reference_boundary(ids, labels, sigma, cell_px=0.0):
    """The first boundary: (y, x) pairs, the normal field over the whole image."""
    p, q = reference_boundary_pairs(ids)
    ia, ib = ids[p[:, 0], p[:, 1]], ids[q[:, 0], q[:, 1]]
    swap = ia > ib
    p[swap], q[swap] = q[swap].copy(), p[swap].copy()
    ia, ib = np.minimum(ia, ib), np.maximum(ia, ib)
    nx, ny = reference_normal_field(labels, sigma)
    g = np.stack([nx[p[:, 0], p[:, 1]] + nx[q[:, 0], q[:, 1]], ny[p[:, 0], p[:, 1]] + ny[q[:, 0], q[:, 1]]], 1)
    g /= np.linalg.norm(g, axis=1, keepdims=True) + 1e-12
    b_black = labels[q[:, 0], q[:, 1]] == segment.BLACK
    normal = np.where(b_black[:, None], g, -g).astype(np.float32)
    ribbon = np.zeros(ids.shape, np.uint8)
    ribbon[p[:, 0], p[:, 1]] = 1
    ribbon[q[:, 0], q[:, 1]] = 1
    _, comp = cv2.connectedComponents(ribbon, connectivity=8)
    quadrant = ((np.arctan2(normal[:, 1], normal[:, 0]) + np.pi) / (np.pi / 2)).astype(np.int64) % 4
    pair = ia.astype(np.int64) * (int(ib.max(initial=0)) + 1) + ib
    key = comp[p[:, 0], p[:, 1]].astype(np.int64) * 4 + quadrant
    if cell_px > 0:
        cols = int(ids.shape[1] // cell_px) + 1
        key = key * ((int(ids.shape[0] // cell_px) + 1) * cols) + (p[:, 0] // cell_px).astype(np.int64) * cols \
            + (p[:, 1] // cell_px).astype(np.int64)
    key = key * (int(pair.max(initial=0)) + 1) + pair
    uniq, seg = np.unique(key, return_inverse=True)
    first = np.zeros(len(uniq), np.int64)
    first[seg[::-1]] = np.arange(len(seg))[::-1]
    seg_map = np.full(ids.shape, -1, np.int32)
    seg_map[p[:, 0], p[:, 1]] = seg
    seg_map[q[:, 0], q[:, 1]] = seg
    return regions.Boundary(p, q, ia, ib, normal, seg.astype(np.int64), ia[first], ib[first], seg_map)


def reference_far_piece(bnd, ids, region, nxt, at, inside, censored):
    """The first far_piece: every try on every march."""
    h, w = ids.shape
    right, down = regions._piece_maps(bnd, (h, w))
    out = np.full(len(region), -1, np.int64)
    at = np.clip(at, 0, [h - 1, w - 1])
    inside = np.clip(inside, 0, [h - 1, w - 1])

    def lookup(a, b, todo):
        lo = np.minimum(a, b)
        dy, dx = np.abs(a[:, 0] - b[:, 0]), np.abs(a[:, 1] - b[:, 1])
        piece = np.where((dy == 0) & (dx == 1), right[lo[:, 0], lo[:, 1]],
                         np.where((dy == 1) & (dx == 0), down[lo[:, 0], lo[:, 1]], -1))
        hit = todo & (piece >= 0)
        out[hit] = piece[hit]

    lookup(inside, at, ~censored)
    for corner in (np.stack([inside[:, 0], at[:, 1]], 1), np.stack([at[:, 0], inside[:, 1]], 1)):
        todo = (out < 0) & ~censored
        in_region = ids[corner[:, 0], corner[:, 1]] == region
        lookup(np.where(in_region[:, None], corner, inside), np.where(in_region[:, None], at, corner), todo)
    todo = (out < 0) & ~censored
    out[todo] = bnd.seg_map[at[:, 0], at[:, 1]][todo]
    pa, pb = bnd.seg_a[np.maximum(out, 0)], bnd.seg_b[np.maximum(out, 0)]
    match = (out >= 0) & (((pa == region) & (pb == nxt)) | ((pb == region) & (pa == nxt)))
    return np.where(match, out, -1)


def reference_fit_log_m(values, weights=None, iterations=30):
    """The first fit_log_m: one start after the other."""
    x = np.abs(np.asarray(values, np.float64))
    w = np.ones_like(x) if weights is None else np.asarray(weights, np.float64)
    keep = np.isfinite(x)
    x, w = x[keep], w[keep]
    if len(x) < 8:
        return None
    top = max(float(x.max()), 1e-3)
    best = None
    for start in (0.4, 0.6, 0.8, 1.1):
        mu, s0, pi = start, start / 4, np.array([0.45, 0.45, 0.1])
        for _ in range(iterations):
            p0 = pi[0] * 2 * np.exp(-0.5 * (x / s0) ** 2) / (s0 * np.sqrt(2 * np.pi))
            p1 = pi[1] * np.exp(-0.5 * ((x - mu) / s0) ** 2) / (s0 * np.sqrt(2 * np.pi))
            p2 = np.full_like(x, pi[2] / top)
            total = p0 + p1 + p2 + 1e-300
            g = np.stack([p0, p1, p2]) / total * w
            nk = g.sum(1) + 1e-12
            pi = np.clip(nk / nk.sum(), 0.01, None)
            pi /= pi.sum()
            mu = float(np.clip((g[1] * x).sum() / nk[1], 0.3, 1.6))
            var = ((g[0] * x * x).sum() + (g[1] * (x - mu) ** 2).sum()) / (nk[0] + nk[1])
            s0 = float(np.clip(np.sqrt(var), 0.02, min(0.3, mu / 2.5)))
        loglik = float((w * np.log(total)).sum())
        if best is None or loglik > best.loglik:
            best = ratios.Mixture(mu, s0, s0, float(pi[1]), float(pi[2]), loglik)
    return best


def reference_fit_two_gaussians(x, iterations=25):
    """The first EM, Mahalanobis distances by einsum."""
    x = np.asarray(x, np.float64)
    n, k = x.shape
    centred = x - x.mean(0)
    _, _, vt = np.linalg.svd(centred[:: max(1, n // 5000)], full_matrices=False)
    proj = centred @ vt[0]
    resp = np.stack([proj <= np.median(proj), proj > np.median(proj)], 1).astype(np.float64)
    eye = np.eye(k) * 1e-3
    for _ in range(iterations):
        nk = resp.sum(0) + 1e-9
        weights = nk / n
        means = (resp.T @ x) / nk[:, None]
        covs = np.empty((2, k, k))
        for j in range(2):
            d = x - means[j]
            covs[j] = (resp[:, j, None] * d).T @ d / nk[j] + eye
        logp = np.empty((n, 2))
        for j in range(2):
            d = x - means[j]
            maha = np.einsum("ni,ij,nj->n", d, np.linalg.inv(covs[j]), d)
            logp[:, j] = np.log(weights[j]) - 0.5 * (maha + np.log(np.linalg.det(covs[j])))
        logp -= logp.max(1, keepdims=True)
        new = np.exp(logp)
        new /= new.sum(1, keepdims=True)
        if np.abs(new - resp).max() < 1e-4:
            resp = new
            break
        resp = new
    return weights, means, covs


def reference_colour_features(rgb, light, shading_px, mask, linear=True):
    size = int(max(3, round(shading_px)) | 1)
    m = mask.astype(np.float32)
    local = cv2.blur(light * m, (size, size)) / np.maximum(cv2.blur(m, (size, size)), np.float32(1e-3))
    detail = (light - local) * m
    values = cv2.LUT(rgb, segment._LINEAR.reshape(1, 256)) if linear else rgb.astype(np.float32) * np.float32(1 / 255)
    r, _, b = cv2.split(values)
    total = cv2.transform(values, np.ones((1, 3), np.float32))
    scale = np.float32(100.0) / (total + np.float32(1e-2))
    return cv2.merge([cv2.multiply(r, scale), cv2.multiply(b, scale), detail.astype(np.float32)])


def reference_reject(lightness, mask, shadow=0.4, highlight=1.6, rgb=None, washed=0.4):
    """The first highlight/shadow test: over the whole image."""
    step = max(1, int(mask.sum()) // 50000)
    median = float(np.median(lightness[mask][::step]))
    keep = (lightness >= shadow * median) & (lightness <= min(97.0, highlight * median))
    if rgb is not None:
        r, g, b = cv2.split(rgb)
        top = cv2.max(cv2.max(r, g), b)
        spread = cv2.subtract(top, cv2.min(cv2.min(r, g), b))
        sat = spread.astype(np.float32) / np.maximum(top, 1).astype(np.float32)
        med_sat = float(np.median(sat[mask][::step]))
        keep &= ~((lightness > median) & (sat < washed * med_sat))
    return mask & keep


def same(a, b):
    """Equal in value, NaN for NaN, and of one dtype and shape."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


_STAGES = {}


def stages_of(**kw):
    """Labels, regions and boundary pieces of a synthetic photo (cached)."""
    key = tuple(sorted(kw.items()))
    if key not in _STAGES:
        img, inside, _ = stripe_photo(**kw)
        light = segment.lightness(img)
        feats = segment.colour_features(img, light, False, 24, inside)
        model = segment.fit_colour_model(feats[inside], light[inside])
        score = segment.colour_score(feats, model)
        labels = segment.label_colours(feats, model, inside, smooth=3, score=score)
        reg = regions.label_regions(labels, min_area=6)
        bnd = regions.boundary(reg.ids, labels, sigma=1.5, cell_px=24)
        _STAGES[key] = img, inside, light, feats, score, labels, reg, bnd
    return _STAGES[key]


PHOTOS = [dict(), dict(holes=3, bend=0.3, angle_deg=-35.0, seed=2), dict(h_px=3.0, size=300, angle_deg=0.0)]


@pytest.mark.parametrize("kw", PHOTOS)
def test_boundary_equals_the_plain_version(kw):
    *_, labels, reg, bnd = stages_of(**kw)
    want = reference_boundary(reg.ids, labels, sigma=1.5, cell_px=24)
    for name in ("p", "q", "a", "b", "normal", "segment", "seg_a", "seg_b", "seg_map"):
        assert same(getattr(bnd, name), getattr(want, name)), name
    assert all(same(got, want) for got, want in zip(regions.boundary_pairs(reg.ids), reference_boundary_pairs(reg.ids)))
    assert same(regions.normal_field(labels, 1.5)[0], reference_normal_field(labels, 1.5)[0])


@pytest.mark.parametrize("kw", PHOTOS)
@pytest.mark.parametrize("max_len", [30.0, 90.0])  # (90 px: too far for the wide frame, steps clipped)
def test_march_and_far_piece_equal_the_plain_versions(kw, max_len):
    img, inside, light, feats, score, labels, reg, bnd = stages_of(**kw)
    keep = regions.pick_per_group(bnd.segment, 8)
    point = ((bnd.p[keep] + bnd.q[keep])[:, ::-1] / 2.0).astype(np.float32)
    sign = np.where(reg.colour[bnd.a[keep]] == segment.WHITE, 1.0, -1.0).astype(np.float32)
    for direction, region, sgn in ((bnd.normal[keep], bnd.b[keep], -sign), (-bnd.normal[keep], bnd.a[keep], sign)):
        for field in (None, score):
            got = regions.march(reg.ids, point, direction, region, max_len, score=field, sign=sgn)
            want = reference_march(reg.ids, point, direction, region, max_len, score=field, sign=sgn)
            assert all(same(g, w) for g, w in zip(got, want))
            lengths_only = regions.march(reg.ids, point, direction, region, max_len, score=field, sign=sgn, pixels=False)
            assert all(same(g, w) for g, w in zip(lengths_only[:3], want[:3]))
        length, cens, nxt, at, last = got
        assert (~cens).sum() > 100
        assert same(regions.far_piece(bnd, reg.ids, region, nxt, at, last, cens),
                    reference_far_piece(bnd, reg.ids, region, nxt, at, last, cens))


def test_march_on_wide_images_and_large_ids_equals_the_plain_version():
    """The other lookups of march: by flat index on images 2**15 px or more wide, int32 ids
    from 2**16 regions on."""
    *_, score, labels, reg, bnd = stages_of(**PHOTOS[0])
    keep = regions.pick_per_group(bnd.segment, 8)
    point = ((bnd.p[keep] + bnd.q[keep])[:, ::-1] / 2.0).astype(np.float32)
    direction, region = bnd.normal[keep], bnd.b[keep]
    wide = np.zeros((reg.ids.shape[0], 2 ** 15 + 7), reg.ids.dtype)
    wide[:, : reg.ids.shape[1]] = reg.ids
    many = np.where(reg.ids > 0, reg.ids + 70000, 0).astype(np.int32)
    for ids, want_region in ((wide, region), (many, region + 70000)):
        got = regions.march(ids, point, direction, want_region, 30.0)
        want = reference_march(ids, point, direction, want_region, 30.0)
        assert all(same(g, w) for g, w in zip(got, want))
        assert (~got[1]).sum() > 100


def test_median_from_one_partition_equals_np_median():
    rng = np.random.default_rng(6)
    for n in list(range(1, 40)) + [999, 1000, 53302]:
        for values in (rng.random(n).astype(np.float32) * 100, np.round(rng.normal(0, 3, n)),
                       rng.integers(0, 256, n).astype(np.float32) * np.float32(100 / 255)):
            assert segment._median(values) == float(np.median(values)), n
    with np.errstate(invalid="ignore"):
        assert np.isnan(segment._median(np.r_[rng.random(9), np.nan]))


def test_fast_sorts_equal_the_stable_sort():
    rng = np.random.default_rng(4)
    for key in (rng.random(500), rng.integers(0, 20, 500).astype(float), np.r_[rng.random(50), np.nan, np.nan]):
        assert same(regions.argsort_stable(key), np.argsort(key, kind="stable"))
        values = np.floor(key * 3) if np.isfinite(key).all() else key  # what the caller reads
        assert same(values[regions.argsort_stable(key, values=values)], values[np.argsort(key, kind="stable")])
    group = rng.integers(0, 40, 3000)
    order = np.argsort(group + np.random.default_rng(0).random(len(group)), kind="stable")
    starts = np.r_[0, np.nonzero(np.diff(group[order]))[0] + 1]
    rank = np.arange(len(group)) - np.repeat(starts, np.diff(np.r_[starts, len(group)]))
    assert same(regions.pick_per_group(group, 16), np.sort(order[rank < 16]))
    # group medians: ties of equal values in any order, different values in the stable one
    for value in (np.round(rng.normal(0, 1, 3000), 1), rng.normal(0, 1, 3000), np.r_[np.full(2999, 0.5), np.nan]):
        med, count = ratios._group_median(group, value, 45)
        lo_v = float(np.nanmin(value))
        span = float(np.nanmax(value) - lo_v) + 1e-9
        v = value[np.argsort(group + (np.nan_to_num(value, nan=lo_v) - lo_v) * (0.5 / span), kind="stable")]
        first = np.r_[0, np.cumsum(count)[:-1]]
        has = count > 0
        want = np.full(45, np.nan)
        want[has] = (v[first[has] + (count[has] - 1) // 2] + v[first[has] + count[has] // 2]) / 2
        assert same(med, want) and count.sum() == 3000


def test_fits_equal_the_plain_versions():
    rng = np.random.default_rng(7)
    for M in (1.6, 2.0, 3.0):
        values = np.concatenate([rng.normal(0, 0.08, 400), rng.normal(math.log(M), 0.08, 300) * rng.choice([-1, 1], 300),
                                 rng.normal(math.log(4), 0.1, 30), [np.nan]])
        weights = rng.integers(1, 20, len(values))
        assert ratios.fit_log_m(values, weights) == reference_fit_log_m(values, weights)
        assert ratios.fit_log_m(values) == reference_fit_log_m(values)
    assert ratios.fit_log_m(values[:7]) is None
    for kw in PHOTOS:
        img, inside, light, feats, *_ = stages_of(**kw)
        x = feats[inside][rng.choice(inside.sum(), 1500, replace=False)]
        for got, want in zip(segment.fit_two_gaussians(x), reference_fit_two_gaussians(x)):
            assert same(got, want)
        got, want = segment.fit_colour_model(feats, light, where=inside), segment.fit_colour_model(feats[inside], light[inside])
        assert same(got.w, want.w) and got.c == want.c and got.d == want.d


@pytest.mark.parametrize("kw", PHOTOS)
def test_colour_stages_equal_the_plain_versions(kw):
    img, inside, light, *_ = stages_of(**kw)
    for linear in (True, False):
        assert same(segment.colour_features(img, light, False, 24, inside, linear=linear),
                    reference_colour_features(img, light, 24, inside, linear=linear))
    rgba = np.dstack([img, np.full(img.shape[:2], 255, np.uint8)])  # (a strided RGB view)
    for rgb in (None, img, rgba[..., :3]):
        assert same(segment.reject_highlights_shadows(light, inside, rgb=rgb), reference_reject(light, inside, rgb=rgb))
    *_, labels, reg, _ = stages_of(**kw)
    ids = np.zeros(labels.shape, np.int32)
    for value in (segment.BLACK, segment.WHITE):
        n, comp, stats, _ = cv2.connectedComponentsWithStats((labels == value).astype(np.uint8), connectivity=4)
        keep = stats[:, cv2.CC_STAT_AREA] >= 6
        keep[0] = False
        new = np.zeros(n, np.int32)
        new[keep] = np.arange(ids.max() + 1, ids.max() + 1 + keep.sum(), dtype=np.int32)
        ids += new[comp]
    assert same(reg.ids, ids)


def test_walks_in_chunks_read_what_one_walk_at_a_time_reads(monkeypatch):
    """collect_paths cuts the walks of a round into strings a chunk at a time; one at a
    time (chunk 1) is the plain order, and the result must not depend on it."""
    calls = []
    collect = walk.collect_paths

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return collect(*args, **kwargs)

    monkeypatch.setattr(walk, "collect_paths", record)
    img, _, _ = stripe_photo(holes=2, bend=0.2)
    assert decode_image(img, bits=24, check="none").found
    assert decode_image(img, check="none").found
    monkeypatch.undo()

    def fresh(graph):  # a graph without the walks' caches
        return walk.Graph(graph.links, graph.s, graph.ly, graph.s_end, graph.s_start, graph.v, graph.x, graph.y)

    def flat(result):
        groups, examined = result
        return examined, {k: [(p.crossings, p.pair_bits, p.start, p.ratios, p.marker, p.forward) for p in v]
                          for k, v in groups.items()}

    for (graph, *rest), kwargs in calls:
        assert graph._step_table(0.35)[1] == fresh(graph)._step_table(0.35)[1]  # (links kept flat by build_graph)
        kwargs = {k: v for k, v in kwargs.items() if k != "taken_out"}
        taken_one, taken_many = [], []
        one = flat(walk.collect_paths(fresh(graph), *rest, chunk=1, taken_out=taken_one, **kwargs))
        for chunk in (5, 64):
            taken = []
            assert flat(walk.collect_paths(fresh(graph), *rest, chunk=chunk, taken_out=taken, **kwargs)) == one
            assert taken == taken_one
        assert one[0] > 10 and sum(map(len, one[1].values())) > 5
