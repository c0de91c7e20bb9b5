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
        assert got == want, (trial, got, want)  # (the same bits: min/max pick the values themselves)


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


def reference_walks_from(graph, start, delta=0.35, max_steps=80, budget=None, seed=0):
    """The first walks_from: every step worked out from the links, one at a time."""
    rng = np.random.default_rng(seed + start)
    vx_all, vy_all, usable = graph.lists()
    greedy = True
    while True:
        taken = [start]
        used = {start >> 1}
        while len(taken) <= max_steps:
            if budget is not None:
                if budget[0] <= 0:
                    return
                budget[0] -= 1
            d = taken[-1]
            options, weights = [], []
            for e in graph.links.get(d, ()):
                align = vx_all[d] * vx_all[e] + vy_all[d] * vy_all[e]
                if align < delta or (e >> 1) in used or not usable[e]:
                    continue
                options.append(e)
                weights.append(align)
            if not options:
                break
            if greedy or len(options) == 1:
                e = options[weights.index(max(weights))]
            else:
                total = sum(weights)
                pick, acc = rng.random() * total, 0.0
                e = options[-1]
                for option, weight in zip(options, weights):
                    acc += weight
                    if acc >= pick:
                        e = option
                        break
            taken.append(e)
            used.add(e >> 1)
        yield tuple(taken)
        greedy = False


def random_graph(rng, pieces, fan=3, nan=False):
    """A graph of ``pieces`` pieces with up to ``fan`` random links per crossing, rounded
    normals (tied alignments), some unmeasured crossings."""
    m = 2 * pieces
    v = np.round(rng.normal(0, 1, (m, 2)), 1)
    v /= np.linalg.norm(v, axis=1, keepdims=True) + 1e-12
    if nan:
        v[rng.integers(0, m)] = np.nan
    s = np.where(rng.random(m) < 0.1, np.nan, rng.normal(0, 1, m))
    links = {d: rng.integers(0, m, rng.integers(1, fan + 1)).tolist() for d in range(m) if rng.random() < 0.9}
    return walk.Graph(links, s, s, np.full(m, np.nan), s, v, np.zeros(m, int), np.zeros(m, int))


def test_walks_equal_the_first_version_with_the_greedy_walks_made_at_once():
    """walks_from, with the greedy walks of all starts made beforehand (greedy_walks) or
    not, yields what one step at a time from the links yields, and leaves the same budget:
    walkers taking turns on one budget that runs out part-way through a walk."""
    rng = np.random.default_rng(5)
    for trial in range(60):
        graph = random_graph(rng, int(rng.integers(5, 300)), nan=trial % 10 == 9)
        starts = rng.choice(len(graph.s), size=min(len(graph.s), 40), replace=False).tolist()
        max_steps, delta = int(rng.integers(0, 30)), float(rng.choice([0.35, -1.0, 0.9]))
        size = int(rng.choice([10, 100, 5000]))
        runs = []
        for mode in ("reference", "alone", "made"):
            fresh = walk.Graph(graph.links, graph.s, graph.ly, graph.s_end, graph.s_start, graph.v, graph.x, graph.y)
            if mode == "made":
                walk.greedy_walks(fresh, starts, delta, max_steps)
            walks_from = reference_walks_from if mode == "reference" else walk.walks_from
            budget = [size]
            walkers = [walks_from(fresh, d, delta, max_steps, budget) for d in starts]
            got = [[next(w, None) for w in walkers] for _ in range(4)]
            runs.append((got, budget[0]))
        assert runs[1] == runs[0] and runs[2] == runs[0], trial


def reference_add_slides(links, x, y, v, centres, slide_px, keep=2):
    """The first _add_slides: every pair of a dead end and a crossing out of its region."""
    has_links = np.zeros(len(x), bool)
    has_links[np.fromiter(links.keys(), np.int64, len(links))] = True
    dead = np.nonzero(~has_links)[0]
    if dead.size == 0:
        return
    cx, cy = centres[:, 0], centres[:, 1]
    order = np.argsort(x, kind="stable")
    bounds = np.searchsorted(x[order], np.arange(int(x.max(initial=0)) + 2))
    lo, hi = bounds[y[dead]], bounds[y[dead] + 1]
    count = hi - lo
    d = np.repeat(dead, count)
    first = np.repeat(lo - np.r_[0, np.cumsum(count)[:-1]], count)
    out = order[np.arange(int(count.sum())) + first]
    dx, dy = cx[out >> 1] - cx[d >> 1], cy[out >> 1] - cy[d >> 1]
    near = np.nonzero(dx * dx + dy * dy <= slide_px * slide_px * (1 + 1e-9))[0]
    d, out, dx, dy = d[near], out[near], dx[near], dy[near]
    ahead = dx * v[d, 0] + dy * v[d, 1]
    dist = np.hypot(dx, dy)
    ok = ((out >> 1) != (d >> 1)) & (ahead >= 0) & (dist <= slide_px) & ((v[out] * v[d]).sum(1) >= 0.6)
    d, out, dist = d[ok], out[ok], dist[ok]
    pick = np.lexsort((dist, d))
    d, out = d[pick], out[pick]
    rank = np.arange(len(d)) - np.searchsorted(d, d)
    for a, b in zip(d[rank < keep].tolist(), out[rank < keep].tolist()):
        links.setdefault(a, []).append(b)


def test_slides_equal_the_first_version():
    """The slides from the candidates in a strip round each dead end are those from every
    crossing out of its region (ties in distance, rounded normals, a centre not finite)."""
    rng = np.random.default_rng(8)
    slid = 0
    for trial in range(300):
        m, regions = int(rng.integers(1, 400)), int(rng.integers(2, 30))
        a = rng.integers(1, regions, m)
        b = a + rng.integers(1, 5, m)
        x, y = np.stack([a, b], 1).ravel(), np.stack([b, a], 1).ravel()
        normal = rng.normal(0, 1, (m, 2))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        if trial % 3 == 0:
            normal = np.round(normal * 2) / 2
        v = np.stack([normal, -normal], 1).reshape(-1, 2)
        centres = rng.uniform(0, 100, (m, 2))
        if trial % 5 == 0:
            centres = np.round(centres / 5) * 5
        if trial % 37 == 0:
            centres[rng.integers(0, m)] = np.nan
        linked = rng.choice(2 * m, size=int(rng.integers(0, 2 * m)), replace=False)
        want = {int(k): [int(k) ^ 1] for k in linked}
        got = {k: list(w) for k, w in want.items()}
        slide_px = float(rng.choice([rng.uniform(1, 40), 5.0, 10.0]))
        reference_add_slides(want, x, y, v, centres, slide_px)
        walk._add_slides(got, x, y, v, centres, slide_px)
        assert got == want and list(got) == list(want), trial
        slid += sum(map(len, want.values())) - len(linked)
    assert slid > 1000
