"""The walk module's numeric helpers: local marker scores, the start-weighted median and margin,
and the slides at dead ends."""

from __future__ import annotations

import math

import numpy as np

from layercode.decode import walk


def reference_scores(thick, median, first_cut, window):
    """The plain-Python definition: layer minus the 25th percentile (index count // 4 of the
    sorted values) of the usable layers within ``window``; −inf with < 3 usable."""
    n = len(thick)
    good = [math.isfinite(v) for v in thick]
    usable = [g and v - median < first_cut for v, g in zip(thick, good)]
    out = []
    for i in range(n):
        near = sorted(thick[j] for j in range(max(0, i - window), min(n, i + window + 1)) if usable[j])
        out.append(thick[i] - near[len(near) // 4] if good[i] and len(near) >= 3 else -math.inf)
    return out


def test_marker_scores_match_the_definition():
    rng = np.random.default_rng(3)
    for trial in range(200):
        n = int(rng.integers(1, 40))
        thick = rng.normal(1.0, 0.4, n)
        thick[rng.random(n) < 0.15] = np.nan
        thick[rng.random(n) < 0.1] += 1.4  # marker-like layers
        window = int(rng.integers(1, 6))
        got = walk._marker_scores(thick, 1.0, 0.9, window)
        want = reference_scores(thick.tolist(), 1.0, 0.9, window)
        assert np.allclose(got, want, equal_nan=False), (trial, got, want)


def test_weighted_median():
    values = np.array([[1.0, 5.0], [2.0, 4.0], [3.0, 3.0], [10.0, 0.0]])
    assert walk.weighted_median(values, [1, 1, 1, 1]).tolist() == [2.0, 3.0]  # the lower median
    assert walk.weighted_median(values[:3], [1, 1, 1]).tolist() == np.median(values[:3], axis=0).tolist()
    assert walk.weighted_median(values, [0.1, 0.1, 0.1, 5.0]).tolist() == [10.0, 0.0]


def test_margin_weights_each_start_once():
    log_m = math.log(2.0)
    clear = (0.02,) + (0.7,) * 3 + (0.7,)   # guard, three bits 1, guard
    # start 1: one clear string; start 2: one clear string; start 3: many strings whose
    # second bit sits on the threshold — unweighted they would be the median
    paths = [walk.Path((i,), "01111", start=1, ratios=clear) for i in range(1)]
    paths += [walk.Path((10,), "01111", start=2, ratios=clear)]
    near = (0.02, 0.7, log_m / 2 + 0.001, 0.7, 0.7)
    paths += [walk.Path((20 + i,), "01111", start=3, ratios=near) for i in range(6)]
    v = walk.vote(paths, log_m)
    assert v.bits == "111" and v.starts == 3
    assert v.min_margin > 0.9  # two of three starts read the bit clearly
    unweighted = np.median(np.array([p.data_ratios for p in paths]), axis=0)
    assert abs(unweighted[1] - log_m / 2) / (log_m / 2) < 0.01


def test_slides_link_dead_ends_to_the_nearest_crossings_ahead():
    # piece k joins regions (a, b): crossing 2k goes a → b, 2k + 1 goes b → a. Out of
    # region 2: piece 1 near and ahead of piece 0, piece 2 too far, piece 3 behind.
    pairs = [(1, 2), (2, 3), (2, 4), (2, 5)]
    x = np.array([r for a, b in pairs for r in (a, b)], np.int64)
    y = np.array([r for a, b in pairs for r in (b, a)], np.int64)
    v = np.tile([[1.0, 0.0], [-1.0, 0.0]], (4, 1))
    centres = np.array([[0.0, 0.0], [3.0, 0.5], [30.0, 0.0], [-3.0, 0.0]])
    links = {}
    walk._add_slides(links, x, y, v, centres, slide_px=10.0)
    assert links[0] == [2]  # 1 → 2, slides to 2 → 3
    assert links[3] == [1]  # 3 → 2, slides back out to 2 → 1 (piece 3 faces the other way)
    assert 1 not in links or all(d >> 1 != 0 for d in links[1])


def test_orientation_share_counts_strings_read_backwards():
    bits = "110100"
    back = bits[::-1]
    assert walk.orientation_share([bits, bits, bits], bits, [1, 1, 1]) == 1.0
    assert walk.orientation_share([bits, back, "110101"], bits, [1, 1, 1]) == 2 / 3
    assert walk.orientation_share([bits, back, back], bits, [1.0, 0.25, 0.25]) == 2 / 3
    assert walk.orientation_share(["0110", "0110"], "0110", [1, 1]) == 1.0  # a palindrome reads both ways


def test_orientation_share_leaves_out_strings_near_neither_reading():
    bits = "110100"  # its reverse differs in all 6 bits: strings within 2 errors are near
    misread = "011110"  # 3 bits from either reading
    assert walk.orientation_share([bits, bits, misread], bits, [1, 1, 1]) == 1.0
    assert walk.orientation_share([misread], bits, [1]) == 1.0
    # a near palindrome (2 bits from its reverse): only exact readings tell the direction
    near = "110100011"
    back = near[::-1]
    one_off = near[:-1] + ("0" if near[-1] == "1" else "1")
    assert walk.orientation_share([near, near, back, one_off], near, [1, 1, 1, 1]) == 2 / 3


def test_vote_reports_mixed_directions():
    log_m = math.log(2.0)
    forward = [walk.Path((i,), "01101", start=i, ratios=(0.0, 0.7, 0.7, 0.0, 0.7)) for i in (1, 2)]
    # a string whose guards were both misread: "1 110 0" is taken as reversed → "011"
    turned = walk.Path((3,), "11100", start=3, ratios=(0.7, 0.7, 0.7, 0.0, 0.0))
    assert forward[0].data_bits == "110" and turned.data_bits == "011"
    v = walk.vote(forward + [turned], log_m)
    assert v.bits == "110" and abs(v.orientation - 2 / 3) < 1e-9
    assert walk.vote(forward, log_m).orientation == 1.0


def profile_graph(units):
    """A walk entering layers of ``units`` × h (the walk's start region: a marker)."""
    n = len(units)
    return walk.Graph(links={}, s=np.r_[np.log(1 / 4), np.diff(np.log(units))],
                      ly=np.log(np.array(units, float) * 6.0), s_end=np.full(n, np.nan),
                      s_start=np.full(n, np.nan), v=np.zeros((n, 2)), x=np.zeros(n, int), y=np.zeros(n, int))


def test_direction_from_guards_and_layer_levels():
    log_m = math.log(2.0)
    rule = walk.StepRule(log_m, math.log(4))
    # a copy of data "110": h h | 2h h h | 2h (guard), then the end marker; read forwards
    units = [1, 1, 2, 1, 1, 2, 4, 1, 1]  # (two layers of the next copy: the marker has neighbours)
    graph = profile_graph(units)
    ((crossings, bits, values),) = walk.strings_in_walk(graph, tuple(range(len(units))), rule)
    path = walk.make_path(graph, crossings, bits, values, 0)
    assert bits == "01101" and path.forward and path.data_bits == "110"
    assert walk.direction_evidence(np.log(units[:6]), values) > 0
    # the same walk backwards: the h h end comes last
    back = [2, 1, 1, 2, 1, 1, 4, 1, 1]
    graph = profile_graph(back)
    ((crossings, bits, values),) = walk.strings_in_walk(graph, tuple(range(len(back))), rule)
    path = walk.make_path(graph, crossings, bits, values, 0)
    assert bits == "10110" and not path.forward and path.data_bits == "110"
    # both guards misread ("1 … 0"), the layer levels still show the thin pair at the start
    thick = np.log([1.0, 1.6, 2.0, 1.0, 1.0, 2.0])
    steps = (0.5, 0.2, -0.7, 0.0, 0.7)
    assert walk.direction_evidence(thick, steps) > 0
    turned = walk.Path((1,), "11100", ratios=steps, forward=True)
    assert turned.data_bits == "110" and turned.data_ratios == (0.2, 0.7, 0.0)
    assert walk.Path((1,), "11100", ratios=steps).data_bits == "011"  # guards alone: reversed
    # unframed strings stay out whatever the direction
    assert walk.Path((1,), "01100", forward=True).data_bits is None


def reference_strings_in_walk(graph, taken, rule, window=4, pair_length=None):
    """The first, one-walk-at-a-time strings_in_walk (its level fit: two_levels on each string)."""
    from layercode.decode.levels import two_levels

    n = len(taken)
    if n < 4 or (pair_length is not None and n < pair_length + 2):
        return []
    thick, s = walk.layer_profile(graph, taken)
    mu, cut = rule.log_m, rule.marker_cut
    vals = sorted(float(v) for v in thick if math.isfinite(v))
    if not vals:
        return []
    score = reference_scores(thick.tolist(), vals[len(vals) // 2], cut - mu / 2, window)
    out = []

    def emit(i, j):
        steps = s[i + 2: j]
        if len(steps) < 2 or not np.isfinite(steps).all():
            return
        if not rule.levels:
            out.append((taken[i + 1: j + 1], "".join("1" if abs(v) >= mu / 2 else "0" for v in steps),
                        tuple(float(v) for v in steps)))
            return
        layers = np.asarray(thick[i + 1: j], float)
        if not np.isfinite(layers).all():
            return
        z, margin, contrast = two_levels(layers, 1)
        if not np.isfinite(contrast):
            return
        change = z[1:] != z[:-1]
        m = np.minimum(np.minimum(margin[:-1], margin[1:]), 1.0)
        pseudo = (mu / 2) * (1 + np.where(change, m, -m)) * np.where(np.asarray(steps) < 0, -1.0, 1.0)
        out.append((taken[i + 1: j + 1], "".join("1" if ch else "0" for ch in change), tuple(float(v) for v in pseudo)))

    if pair_length is None:
        prev = -1
        for i in range(n):
            if score[i] >= cut:
                emit(prev, i)
                prev = i
        return out
    gap = pair_length + 2
    for i in range(-1, n - gap):
        j = i + gap
        if i >= 0 and score[i] < cut - mu / 2:
            continue
        if score[j] < cut - mu / 2 or any(score[k] >= cut for k in range(i + 1, j)):
            continue
        emit(i, j)
    return out


def test_strings_of_many_walks_equal_one_walk_at_a_time():
    """Walks over noisy copies of a code (markers, holes, censored ends): all at once, the
    strings and every ratio are those read walk by walk."""
    from layercode import codec

    rng = np.random.default_rng(11)
    units = []
    for bits in ("1011", "100110", "101100111010", "110010011101", "101100111010", "0111"):
        units += codec.encode_units(bits, 2.0, 4.0)[:-1]
    units = np.array(units + [4.0] * 3)
    n = len(units)
    ly = np.log(units * 5.0) + rng.normal(0, 0.15, n)
    s = np.r_[np.nan, np.diff(ly)] + rng.normal(0, 0.05, n)
    ly[rng.random(n) < 0.04] = np.nan  # unmeasured layers
    s[rng.random(n) < 0.03] = np.nan
    s_end = np.where(rng.random(n) < 0.5, s + 0.3, np.nan)
    graph = walk.Graph(links={}, s=s, ly=ly, s_end=s_end, s_start=np.full(n, np.nan), v=np.zeros((n, 2)),
                       x=np.zeros(n, int), y=np.zeros(n, int))
    walks = [tuple(range(a, min(n, a + length))) for a, length in
             zip(rng.integers(0, n - 4, 400), rng.integers(2, 60, 400))]
    walks += [(0, 1, 2), tuple(range(n))]
    found = 0
    for levels in (True, False):
        rule = walk.StepRule(math.log(2.0), math.log(4.0), levels=levels)
        for pair_length in (None, 6, 14, 200):
            got = walk.strings_in_walks(graph, walks, rule, pair_length=pair_length)
            want = [reference_strings_in_walk(graph, w, rule, pair_length=pair_length) for w in walks]
            assert got == want, (levels, pair_length)
            assert walk.strings_in_walk(graph, walks[-1], rule, pair_length=pair_length) == want[-1]
            found += sum(map(len, want))
    assert found > 200
