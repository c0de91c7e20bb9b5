"""Decoder stages and end-to-end decoding on synthetic stripe photos drawn with numpy.

The photos are two-colour bands whose thicknesses follow the codec's layout (known bits,
markers, copies), rotated, bent, shaded, noisy and with holes.
"""

from __future__ import annotations

import math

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
