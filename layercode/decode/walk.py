"""Decoding paths through the boundary-crossing graph (§4.2), voting and early termination (§4.3).

A walk starts where a marker meets a thin layer, crosses boundary pieces one after the other
without turning back along the print direction (``v_in · v_out ≥ delta``) and is cut into
the strings between the markers it passes (layers thicker than √(M·N) × the local thin
layer). A string's bits are the paper's rule on each neighbour ratio: |log ratio| ≥ log M/2
→ 1, else 0; its reading direction weighs the guard ratios together with the thickness
levels of its end layers (:func:`direction_evidence`). Strings of one length are merged by a
start-weighted bitwise majority.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from itertools import chain
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from layercode import codec
from layercode.decode.levels import two_levels
from layercode.decode.ratios import Edges



@dataclass
class Graph:
    """The decoding graph over *directed boundary crossings*.

    Crossing ``d = 2·piece + side`` steps over boundary piece ``piece`` from region X into
    region Y (side 0: from the piece's region a into b; side 1: from b into a). ``links[d]``
    are the crossings reached by marching on across Y along the normal (so a walk can never
    turn back); ``s[d]`` is the log thickness ratio log h_Y − log h_X there (NaN when not
    measured), ``s_end[d]`` the same with Y's censored thickness as a lower bound (for end
    markers cut by the silhouette), ``s_start[d]`` with X's as a lower bound (start markers);
    ``v[d]`` the mean normal; ``x[d]``/``y[d]`` the regions.
    """

    links: dict[int, list[int]]
    s: np.ndarray
    ly: np.ndarray
    s_end: np.ndarray
    s_start: np.ndarray
    v: np.ndarray
    x: np.ndarray
    y: np.ndarray
    _lists: tuple | None = None
    _steps: dict = field(default_factory=dict, repr=False)
    _greedy: dict = field(default_factory=dict, repr=False)
    _flat: tuple | None = field(default=None, repr=False)  # (every link's from and to, in link order)

    def lists(self) -> tuple[list[float], list[float], list[bool]]:
        """(vx, vy, steppable) as Python lists, for the walks' inner loop."""
        if self._lists is None:
            usable = np.isfinite(self.s) | np.isfinite(self.s_end)
            self._lists = (self.v[:, 0].tolist(), self.v[:, 1].tolist(), usable.tolist())
        return self._lists

    def steps(self, d: int, delta: float) -> tuple[list[int], list[int], list[float], int]:
        """The steps a walk may take from crossing ``d`` (kept): the linked crossings that are
        measured and aligned (``v_d · v_e ≥ delta``) in link order, their pieces, their
        alignments and the best aligned of them (−1 when none)."""
        known, (first, options, pieces, weights, best), _ = self._step_table(delta)
        got = known.get(d)
        if got is None:
            i, j = first[d], first[d + 1]
            out, align = options[i:j], weights[i:j]
            top = best[d] if best is not None else out[align.index(max(align))] if out else -1
            got = known[d] = (out, pieces[i:j], align, top)
        return got

    def _step_table(self, delta: float):
        """({crossing: steps, as made so far}, lists: (each crossing's first step in the steps
        of all crossings in crossing order, those steps, their pieces, their alignments, each
        crossing's best step (−1: none) or None where an alignment is NaN), the best steps as
        an array (or None)), worked out for all links at once."""
        if delta not in self._steps:
            if self._flat is None:
                sizes = np.fromiter(map(len, self.links.values()), np.int64, len(self.links))
                src = np.repeat(np.fromiter(self.links.keys(), np.int64, len(self.links)), sizes)
                self._flat = src, np.fromiter(chain.from_iterable(self.links.values()), np.int64, len(src))
            src, dst = self._flat
            align = self.v[src, 0] * self.v[dst, 0] + self.v[src, 1] * self.v[dst, 1]
            keep = ~(align < delta) & (np.isfinite(self.s) | np.isfinite(self.s_end))[dst]
            order = np.argsort(src[keep], kind="stable")  # (each crossing's steps in link order)
            src, dst, align = src[keep][order], dst[keep][order], align[keep][order]
            first = np.r_[0, np.cumsum(np.bincount(src, minlength=len(self.s)))]
            best = None
            if not np.isnan(align).any():  # the first of the most aligned, as max() and index() find it
                best = np.full(len(self.s), -1, np.int64)
                has = np.flatnonzero(first[1:] > first[:-1])
                if len(has):
                    top = np.repeat(np.maximum.reduceat(align, first[has]), (first[1:] - first[:-1])[has])
                    at = np.where(align == top, np.arange(len(align)), len(align))
                    best[has] = dst[np.minimum.reduceat(at, first[has])]
            lists = (first.tolist(), dst.tolist(), (dst >> 1).tolist(), align.tolist(),
                     None if best is None else best.tolist())
            self._steps[delta] = ({}, lists, best)
        return self._steps[delta]


def build_graph(edges: Edges, samples, min_share: float = 0.2, min_count: int = 2,
                centres: np.ndarray | None = None, slide_px: float = 0.0) -> Graph:
    """Crossings and their links from the per-piece table and the marches of ``samples``
    (a link needs ``min_count`` marches, one for a piece of < 4 samples, and ``min_share``
    of the piece's samples).

    With piece ``centres`` (x, y px) and ``slide_px`` > 0, a crossing whose marches found no
    way on (a hole, the silhouette) may *slide* along the region it entered: it links to the
    two nearest crossings out of that region whose centre lies ahead of it, within
    ``slide_px``, with normals agreeing (cos ≥ 0.6) — the paper's region graph, kept local.
    """
    m = len(edges)
    s = np.empty(2 * m)
    s[0::2], s[1::2] = edges.r, -edges.r
    ly = np.empty(2 * m)
    ly[0::2], ly[1::2] = edges.log_hb, edges.log_ha
    s_end = np.empty(2 * m)
    s_end[0::2], s_end[1::2] = edges.b_thicker, edges.a_thicker
    s_start = np.empty(2 * m)
    s_start[0::2], s_start[1::2] = -edges.a_thicker, -edges.b_thicker
    v = np.empty((2 * m, 2))
    v[0::2], v[1::2] = edges.v, -edges.v
    x = np.empty(2 * m, np.int64)
    y = np.empty(2 * m, np.int64)
    x[0::2], x[1::2] = edges.a, edges.b
    y[0::2], y[1::2] = edges.b, edges.a
    links: dict[int, list[int]] = defaultdict(list)
    flat: list = []  # (the links' from and to arrays as they are added)
    for side, far, region in ((0, samples.far_b, samples.b), (1, samples.far_a, samples.a)):
        ok = far >= 0
        src = 2 * samples.segment[ok] + side
        dst_piece = far[ok]
        dst = 2 * dst_piece + (edges.a[dst_piece] != region[ok]).astype(np.int64)
        pair, count = np.unique(src * (2 * m) + dst, return_counts=True)
        src_u, dst_u = pair // (2 * m), pair % (2 * m)
        length = edges.length[src_u // 2]
        need = np.maximum(np.where(length < 4, 1, min_count), min_share * length)
        _add_runs(links, src_u[count >= need], dst_u[count >= need], flat)
    if centres is not None and slide_px > 0:
        _add_slides(links, x, y, v, centres, slide_px, flat=flat)
    src, dst = (np.concatenate(part) for part in zip(*flat)) if flat else (np.zeros(0, np.int64),) * 2
    return Graph(dict(links), s, ly, s_end, s_start, v, x, y, _flat=(src, dst))


def _add_slides(links, x, y, v, centres, slide_px: float, keep: int = 2, flat: list | None = None) -> None:
    has_links = np.zeros(len(x), bool)
    has_links[np.fromiter(links.keys(), np.int64, len(links))] = True
    dead = np.nonzero(~has_links)[0]
    if dead.size == 0:
        return
    cx, cy = centres[:, 0], centres[:, 1]
    # the crossings out of each region, in the order of their centres' x; a dead end's
    # candidates: those out of the region it entered within a strip a little wider than
    # ±slide_px around its centre (all of them where a centre is not finite)
    at = cx[np.arange(len(x)) >> 1]
    order = np.lexsort((at, x))
    bounds = np.searchsorted(x[order], np.arange(int(x.max(initial=0)) + 2))
    lo, hi = bounds[y[dead]], bounds[y[dead] + 1]
    if np.isfinite(cx).all() and np.isfinite(cy).all():
        strip = 1.001 * slide_px + 1.0
        span = float(np.ptp(cx)) + 2 * strip + 4.0
        key = x[order] * span + (at[order] - cx.min())
        start = y[dead] * span + (cx[dead >> 1] - cx.min())
        lo = np.maximum(lo, np.searchsorted(key, start - strip))
        hi = np.maximum(lo, np.minimum(hi, np.searchsorted(key, start + strip, side="right")))
    count = hi - lo
    d = np.repeat(dead, count)
    first = np.repeat(lo - np.r_[0, np.cumsum(count)[:-1]], count)
    out = order[np.arange(int(count.sum())) + first]
    # the distance first (it rules out most pairs), on the few left the rest
    dx, dy = cx[out >> 1] - cx[d >> 1], cy[out >> 1] - cy[d >> 1]
    near = np.nonzero(dx * dx + dy * dy <= slide_px * slide_px * (1 + 1e-9))[0]
    d, out, dx, dy = d[near], out[near], dx[near], dy[near]
    vx, vy = v[:, 0], v[:, 1]
    ok = (dx * vx[d] + dy * vy[d] >= 0) & ((out >> 1) != (d >> 1)) & (vx[out] * vx[d] + vy[out] * vy[d] >= 0.6)
    d, out, dist = d[ok], out[ok], np.hypot(dx[ok], dy[ok])
    d, out, dist = d[dist <= slide_px], out[dist <= slide_px], dist[dist <= slide_px]
    pick = np.lexsort((out, dist, d))  # per dead end, nearest first (ties: crossing order)
    d, out = d[pick], out[pick]
    rank = np.arange(len(d)) - np.searchsorted(d, d)
    _add_runs(links, d[rank < keep], out[rank < keep], flat)


def _add_runs(links: dict, src: np.ndarray, dst: np.ndarray, flat: list | None = None) -> None:
    """links[a] = the ``dst`` of each run of one ``a`` in ``src`` (sorted; none of them in
    ``links`` yet), the dict made in C; (src, dst) appended to ``flat`` when given."""
    if flat is not None:
        flat.append((src, dst))
    first = np.flatnonzero(np.diff(src, prepend=-1)).tolist()
    runs = map(slice, first, first[1:] + [len(src)])
    links.update(zip(src[first].tolist(), map(dst.tolist().__getitem__, runs)))


@dataclass(frozen=True)
class StepRule:
    """The ratios a walk is read with, in natural-log units: log M (bit 1) and log N (marker);
    ``levels``: read the bits from thin/thick levels of the layers (True) or from each
    neighbour ratio, the paper's rule (False)."""

    log_m: float
    log_n: float
    levels: bool = False

    @property
    def marker_cut(self) -> float:
        """A marker stands out from a thin layer by more than this: log √(M·N)."""
        return (self.log_m + self.log_n) / 2


@dataclass
class Path:
    """One decoding path: the crossings taken (first from the start marker, last into the end
    marker), the pair bits read between the markers (printed or reversed order), the start
    crossing of its walk, the log ratio behind each pair bit, the start marker's region and
    the reading direction (True: printed order; None: from the guard bits alone)."""

    crossings: tuple[int, ...]
    pair_bits: str
    start: int = -1
    ratios: tuple[float, ...] = ()
    marker: int = -1
    forward: bool | None = None

    def _printed(self) -> bool:
        return self.pair_bits[:1] == "0" if self.forward is None else self.forward

    @property
    def data_bits(self) -> str | None:
        """The data bits in printed order; None unless the guard bits frame the string."""
        if codec.frame_from_pair_bits(self.pair_bits) is None:
            return None
        inner = self.pair_bits[1:-1]
        return inner if self._printed() else inner[::-1]

    @property
    def data_ratios(self) -> tuple[float, ...]:
        """|log ratio| of each data bit, in the order of :attr:`data_bits`."""
        values = tuple(abs(v) for v in self.ratios[1:-1])
        return values if self._printed() else values[::-1]


def direction_evidence(thick: np.ndarray, steps) -> float:
    """How strongly a string's layers read in printed order (log units; > 0: printed order).

    A copy runs marker, h, h, data, guard, marker: its first two layers are both thin and
    its last two differ by M. Two independent measures of that: the guard ratios (|last
    log ratio| − |first|) and the thickness levels (thicker of the last two layers − thicker
    of the first two). ``thick``: log thickness of the layers between the markers; ``steps``:
    the log ratios between them. Guard layers misread together by a marker's blur flip the
    first measure; the second compares whole layers, both next to a marker alike.
    """
    guard = abs(steps[-1]) - abs(steps[0])
    ends = (thick[0], thick[1], thick[-2], thick[-1])
    if not all(math.isfinite(v) for v in ends):
        return guard
    return guard + max(ends[2:]) - max(ends[:2])


def make_path(graph: Graph, crossings: tuple[int, ...], bits: str, values, start: int) -> Path:
    """A :class:`Path` for one string of a walk, its reading direction from
    :func:`direction_evidence` on the layers between its markers."""
    return make_paths(graph, [(crossings, bits, values, start)])[0]


def make_paths(graph: Graph, strings: list[tuple]) -> list[Path]:
    """:func:`make_path` of each (crossings, bits, values, start) of ``strings``, their layer
    profiles all at once (:func:`layer_profiles`)."""
    if not strings:
        return []
    sizes = [len(crossings) for crossings, *_ in strings]
    ends = np.cumsum(sizes)
    thick, _ = layer_profiles(graph, np.fromiter(chain.from_iterable(c for c, *_ in strings), np.int64, int(ends[-1])),
                              ends)
    thick = thick.tolist()
    paths = []
    for (crossings, bits, values, start), end, size in zip(strings, ends.tolist(), sizes):
        evidence = direction_evidence(thick[end - size: end - 1], values)
        forward = (bits[:1] == "0") if evidence == 0 else evidence > 0
        paths.append(Path(crossings, bits, start, values, int(graph.x[start]), forward))
    return paths


def start_crossings(graph: Graph, rule: "StepRule") -> list[tuple[int, int]]:
    """(crossing, state) pairs leaving a marker: X thicker than Y by more than the marker
    threshold (Y is then a thin layer h). Most reliable first."""
    thr = -rule.marker_cut
    ok = np.nonzero(np.isfinite(graph.s_start) & (graph.s_start < thr))[0]
    ok = ok[np.argsort(np.abs(graph.s_start[ok] + rule.log_n))]
    return [(int(d), 0) for d in ok.tolist() if int(d) in graph.links]


def walks_from(graph: Graph, start: int, delta: float = 0.35, max_steps: int = 80,
               budget: list[int] | None = None, seed: int = 0) -> Iterator[tuple[int, ...]]:
    """Walks (tuples of crossings) from crossing ``start``, lazily: first the greedy walk
    (best aligned step each time), then randomised ones (a step drawn with weight ∝ its
    alignment). A step needs ``v_in · v_out ≥ delta`` and a measured ratio and never reuses a
    piece; a walk ends where no step is possible or after ``max_steps``. ``budget`` is a
    one-element list of remaining steps shared by all walks (a step tried and not possible
    counts too). The greedy walk may have been made already (:func:`greedy_walks`)."""
    rng, draws = None, []  # (made at the first random step: most walkers never take one)
    known = graph._step_table(delta)[0]  # (graph.steps, without a call where it is known)
    budget = [math.inf] if budget is None else budget
    made = graph._greedy.get((delta, max_steps), {}).get(start)
    greedy = True
    while True:
        taken, done = [start], 0
        if greedy and made is not None:
            prefix, cost, ended = made
            if budget[0] < cost:  # (the steps one at a time would have used it up)
                budget[0] = 0
                return
            budget[0] -= cost
            if ended:
                yield prefix
                greedy = False
                continue
            taken, done = list(prefix), cost  # (on from where a piece would be reused)
        used = {e >> 1 for e in taken}
        d = taken[-1]
        room, tried = max_steps - done, 0
        for tried in range(1, min(room, budget[0]) + 1):  # (a step tried costs one of the budget)
            options, pieces, weights, d = known.get(d) or graph.steps(d, delta)
            if not used.isdisjoint(pieces):
                keep = [i for i, piece in enumerate(pieces) if piece not in used]
                options, weights = [options[i] for i in keep], [weights[i] for i in keep]
                if options:
                    d = options[weights.index(max(weights))]
            if not options:
                break
            if not greedy and len(options) > 1:
                if not draws:  # (the generator's numbers in order, drawn 64 at a time: faster)
                    rng = rng or np.random.default_rng(seed + start)
                    draws = rng.random(64).tolist()[::-1]
                total = sum(weights)
                pick, acc = draws.pop() * total, 0.0
                d = options[-1]
                for option, weight in zip(options, weights):
                    acc += weight
                    if acc >= pick:
                        d = option
                        break
            taken.append(d)
            used.add(d >> 1)
        else:
            if tried < room:  # the budget ran out before the walk's end
                budget[0] = 0
                return
        budget[0] -= tried
        yield tuple(taken)
        greedy = False


def greedy_walks(graph: Graph, starts, delta: float = 0.35, max_steps: int = 80) -> None:
    """The greedy walks of :func:`walks_from` from all ``starts`` at once, kept in the graph
    for it: each as far as the best step of every crossing takes it, with the budget steps it
    costs and whether it is complete (else it goes on one step at a time from where the best
    step's piece was taken before)."""
    best = graph._step_table(delta)[2]
    if best is None or (delta, max_steps) in graph._greedy:
        return
    starts = np.unique(np.asarray(starts, np.int64))
    rows = np.full((len(starts), max_steps + 1), -1, np.int64)
    rows[:, 0] = starts
    live, at = np.arange(len(starts)), starts
    for k in range(max_steps):  # every best step, pieces taken before or not
        if not live.size:
            break
        step = best[at]
        live, at = live[step >= 0], step[step >= 0]
        rows[live, k + 1] = at
    # then each walk up to the first crossing on a piece taken before (stable sort: the
    # later of two equal pieces second; the unused places each a different negative)
    pieces = np.where(rows >= 0, rows >> 1, -1 - np.arange(max_steps + 1))
    order = np.argsort(pieces, axis=1, kind="stable")
    ordered = np.take_along_axis(pieces, order, 1)
    again = np.where(ordered[:, 1:] == ordered[:, :-1], order[:, 1:], max_steps + 1).min(1, initial=max_steps + 1)
    size = np.count_nonzero(rows >= 0, axis=1)
    stuck = again < size  # the best step's piece was taken before
    size = np.minimum(size, again)
    made = {}
    for d, row, n, open_ in zip(starts.tolist(), rows.tolist(), size.tolist(), stuck.tolist()):
        # cost: one budget step per step taken, and one for the step tried at a dead end
        made[d] = (row[:n], n - 1, False) if open_ else (tuple(row[:n]), n - 1 + (n - 1 < max_steps), True)
    graph._greedy[(delta, max_steps)] = made


def layer_profile(graph: Graph, walk: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(log thickness of each layer entered, log ratio of each step) along a walk.

    Layer i is the region entered by crossing i; its thickness is measured where the walk
    enters it and where it leaves it (averaged). The last crossing may only have the lower
    bound of a censored march. One walk of :func:`layer_profiles`.
    """
    return layer_profiles(graph, np.asarray(walk, np.int64), np.array([len(walk)]))


def layer_profiles(graph: Graph, crossings: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`layer_profile` of several walks stored end to end (``crossings``; walk r ends
    before ``ends[r]``): (log thickness, log ratio), end to end alike."""
    enter = graph.ly[crossings]
    s = graph.s[crossings].copy()
    leave = np.full(len(crossings), np.nan)
    leave[:-1] = enter[1:] - s[1:]
    leave[ends - 1] = np.nan
    thick = np.where(np.isfinite(enter) & np.isfinite(leave), (enter + leave) / 2,
                     np.where(np.isfinite(enter), enter, leave))
    last = crossings[ends - 1]
    sizes = ends - np.concatenate([[0], ends[:-1]])
    before = np.where(sizes > 1, ends - 2, 0)
    fix = (sizes > 1) & ~np.isfinite(s[ends - 1]) & np.isfinite(graph.s_end[last]) & np.isfinite(thick[before])
    thick[ends[fix] - 1] = thick[ends[fix] - 2] + graph.s_end[last[fix]]
    s[ends[fix] - 1] = graph.s_end[last[fix]]
    return thick, s


def _marker_scores_rows(thick: np.ndarray, median: np.ndarray, first_cut: float, window: int) -> np.ndarray:
    """:func:`_marker_scores` of each row of ``thick`` (K×n, NaN past a row's end) with its
    ``median`` (K,): float K×n."""
    k, n = thick.shape
    good = np.isfinite(thick)
    usable = good & (np.where(good, thick, np.inf) - median[:, None] < first_cut)
    padded = np.full((k, n + 2 * window), np.inf)
    padded[:, window: window + n] = np.where(usable, thick, np.inf)
    cum = np.zeros((k, n + 1), np.int64)
    np.cumsum(usable, axis=1, out=cum[:, 1:])
    at = np.arange(n)
    count = cum[:, np.minimum(n, at + window + 1)] - cum[:, np.maximum(0, at - window)]
    # the smallest values of each window in order, as many as count // 4 can ask for: each
    # layer of the window put in turn into the sorted few (min/max, so the values themselves)
    low = [np.full((k, n), np.inf) for _ in range((2 * window + 1) // 4 + 1)]
    for i in range(2 * window + 1):
        x = padded[:, i: i + n]
        for j in range(len(low) - 1, 0, -1):
            low[j] = np.minimum(low[j], np.maximum(low[j - 1], x))
        low[0] = np.minimum(low[0], x)
    level = np.take_along_axis(np.stack(low, 2), (count // 4)[..., None], 2)[..., 0]
    return np.where(good & (count >= 3), thick - level, -np.inf)


def _marker_scores(thick: np.ndarray, median: float, first_cut: float, window: int) -> list[float]:
    """Each layer's log thickness above its local thin-layer level: the 25th percentile
    (lower of the sorted values at index count // 4) of the layers within ``window`` that are
    not marker-like on the raw profile (``thick − median < first_cut``); −inf where the
    layer is unmeasured or fewer than 3 neighbours are usable."""
    thick = np.asarray(thick, float)
    return _marker_scores_rows(thick[None], np.array([median], float), first_cut, window)[0].tolist()


def strings_in_walk(graph: Graph, walk: tuple[int, ...], rule: "StepRule", window: int = 4,
                    pair_length: int | None = None):
    """The framed strings of one walk: [(crossings from marker to marker, pair bits, ratios)].

    Markers are layers thicker than √(M·N)·h, h being the local thin-layer level (the 25th
    percentile of the layer thicknesses within ``window`` layers, markers left out); the
    walk's start region counts as a marker. Bits are the paper's rule, |log ratio| ≥ log M / 2,
    or with ``rule.levels`` the level changes of the layers between the markers split into
    thin and thick on a linear trend (:func:`layercode.decode.levels.two_levels`); the values
    returned then carry each bit's level margin m as a ratio of (1 ± m)·log M/2.

    With ``pair_length`` (pair bits per string, known from a length hint) the markers are
    found as a matched pair instead: two layers exactly ``pair_length + 2`` layers apart that
    both stand out by at least (cut − log M / 2), with no layer between them standing out
    by more than the cut — a single noisy marker then does not lose the string.
    """
    return strings_in_walks(graph, [walk], rule, window, pair_length)[0]


def strings_in_walks(graph: Graph, walks: list[tuple[int, ...]], rule: "StepRule", window: int = 4,
                     pair_length: int | None = None) -> list[list]:
    """:func:`strings_in_walk` of each of ``walks``, all at once: their layer profiles side
    by side (one row each), the level fits of all strings of one length together
    (:func:`layercode.decode.levels.two_levels`, row for row the same numbers)."""
    out: list[list] = [[] for _ in walks]
    need = 4 if pair_length is None else max(4, pair_length + 2)
    rows = [r for r, w in enumerate(walks) if len(w) >= need]  # shorter: no string (of that length)
    if not rows:
        return out
    mu, cut = rule.log_m, rule.marker_cut
    sizes = np.array([len(walks[r]) for r in rows])
    ends = np.cumsum(sizes)
    starts = ends - sizes
    idx = np.fromiter(chain.from_iterable(walks[r] for r in rows), np.int64, int(ends[-1]))
    thick, s = layer_profiles(graph, idx, ends)
    # one row per walk, NaN past its end
    k, n = len(rows), int(sizes.max())
    col = np.arange(len(idx)) - np.repeat(starts, sizes)
    row = np.repeat(np.arange(k), sizes)
    table = np.full((k, n), np.nan)
    table[row, col] = thick
    good = np.isfinite(table)
    count = good.sum(1)
    ordered = np.sort(np.where(good, table, np.inf), axis=1)
    median = np.where(count > 0, ordered[np.arange(k), np.minimum(count // 2, n - 1)], 0.0)
    # first guess of markers from the raw profile, then a local baseline without them
    score = _marker_scores_rows(table, median, cut - mu / 2, window)
    # the candidate strings (walk, i, j) between markers i and j (−1: the start region)
    cand: list[tuple[int, int, int]] = []
    if pair_length is None:
        for r, marks in enumerate((score >= cut).tolist()):
            prev = -1
            for i, marked in enumerate(marks):
                if marked:
                    cand.append((r, prev, i))
                    prev = i
    else:
        gap = pair_length + 2
        strong = np.zeros((k, n + 1), np.int64)
        np.cumsum(score >= cut, axis=1, out=strong[:, 1:])
        i = np.arange(-1, n - gap)
        j = i + gap
        ends_ok = (score[:, j] >= cut - mu / 2) & ((i < 0) | (score[:, np.maximum(i, 0)] >= cut - mu / 2))
        clear = strong[:, j] - strong[:, i + 1] == 0  # no layer between stands out by the cut
        ok = ends_ok & clear & (j[None, :] < sizes[:, None])
        cand = [(r, int(i[c]), int(j[c])) for r, c in zip(*np.nonzero(ok))]
    found: list = [None] * len(cand)
    by_length: dict[int, list[int]] = defaultdict(list)
    for c, (r, i, j) in enumerate(cand):
        if j - i - 2 >= 2:  # at least two ratios between the non-marker layers
            by_length[j - i].append(c)
    fits = []  # (length, group, its steps, the rows with every layer measured, their layers)
    for length, group in by_length.items():
        base = np.array([starts[cand[c][0]] + cand[c][1] for c in group])
        steps = s[base[:, None] + 2 + np.arange(length - 2)]  # ratios between layers i+1 … j-1
        ok = np.isfinite(steps).all(1)
        if not rule.levels:
            strong_bits = np.abs(steps) >= mu / 2
            for c, keep, b, v in zip(group, ok.tolist(), strong_bits.tolist(), steps.tolist()):
                if keep:
                    found[c] = ("".join("1" if x else "0" for x in b), tuple(v))
            continue
        layers = thick[base[:, None] + 1 + np.arange(length - 1)]
        ok &= np.isfinite(layers).all(1)
        at = np.nonzero(ok)[0]
        fits.append((length, group, steps, at, layers[at]))
    if fits:  # the level fits of every length at once (each row as alone)
        widest = max(length for length, *_ in fits) - 1
        fit_sizes = np.concatenate([np.full(len(at), length - 1) for length, _, _, at, _ in fits])
        padded = np.concatenate([np.pad(layers, ((0, 0), (0, widest - layers.shape[1]))) for *_, layers in fits])
        levels = two_levels(padded, 1, sizes=fit_sizes)
        done = 0
    for length, group, steps, at, layers in fits:
        z, margin, contrast = (part[done: done + len(at)] for part in levels)
        done += len(at)
        z, margin = z[:, :length - 1], margin[:, :length - 1]
        # the bits' margins are handed on as ratios of the same margin: |v| = (1 ± m)·log M/2
        change = z[:, 1:] != z[:, :-1]
        m = np.minimum(np.minimum(margin[:, :-1], margin[:, 1:]), 1.0)
        pseudo = (mu / 2) * (1 + np.where(change, m, -m)) * np.where(steps[at] < 0, -1.0, 1.0)
        for a, fine, b, v in zip(at.tolist(), np.isfinite(contrast).tolist(), change.tolist(), pseudo.tolist()):
            if fine:
                found[group[a]] = ("".join("1" if x else "0" for x in b), tuple(v))
    for (r, i, j), got in zip(cand, found):
        if got is not None:
            walk = walks[rows[r]]
            out[rows[r]].append((walk[i + 1: j + 1], got[0], got[1]))
    return out


@dataclass
class Vote:
    """Bitwise majority over the data strings of one length: ``bits``, per-bit
    ``agreement`` (weighted share of the majority), ``count`` (paths), ``starts`` (distinct
    start crossings: the independent evidence), ``exact`` (starts with a string equal to
    the voted bits), ``exact_markers`` (distinct start marker regions among those),
    ``orientation`` (see :func:`orientation_share`), ``margin`` (per bit: how far the
    start-weighted median |log ratio| lies from the bit
    threshold log M / 2, in units of that threshold) and the ``paths``.

    Each start crossing carries weight 1 shared by its paths, so one well-connected start
    cannot outvote the others.
    """

    bits: str
    agreement: list[float]
    count: int
    starts: int
    exact: int = 0
    exact_markers: int = 0
    margin: list[float] = field(default_factory=list)
    paths: list[Path] = field(default_factory=list)
    orientation: float = 1.0

    @property
    def min_margin(self) -> float:
        return min(self.margin) if self.margin else 0.0

    @property
    def min_agreement(self) -> float:
        return min(self.agreement) if self.agreement else 0.0


def majority(strings: list[str], weights: list[float] | None = None) -> tuple[str, list[float]]:
    """Weighted bitwise majority of equal-length strings (ties → 0) and each bit's share."""
    arr = np.array([[c == "1" for c in s] for s in strings], float)
    w = np.ones(len(strings)) if weights is None else np.asarray(weights, float)
    ones = (w @ arr) / w.sum()
    bits = "".join("1" if f > 0.5 else "0" for f in ones)
    return bits, [float(max(f, 1 - f)) for f in ones]


def start_weights(paths: list[Path]) -> list[float]:
    counts = Counter(p.start for p in paths)
    return [1.0 / counts[p.start] for p in paths]


def collect_paths(graph: Graph, starts: list[tuple[int, int]], rule: StepRule, accept: Callable[[int], bool],
                  delta: float = 0.35, max_pairs: int = 130, min_paths: int = 64, agree: float = 0.8,
                  min_starts: int = 3, max_paths: int = 2000, max_tries: int = 8,
                  max_expansions: int = 40000, pair_length: int | None = None,
                  taken_out: list | None = None, chunk: int = 256) -> tuple[dict[int, list[Path]], int]:
    """Walk from every start crossing in turn (round robin), cut each walk into the strings
    between its markers and group the framed strings by data length (only lengths
    ``accept`` allows; ``pair_length`` when the length is known, see :func:`strings_in_walk`).
    A string seen before (same crossings) is not counted again; each start gets at most
    ``max_tries`` walks. The distinct walks are appended to ``taken_out`` when given.

    Early termination: once ``min_paths`` strings of one length from ``min_starts`` distinct
    starts are in and every bit agrees at ``agree`` or more, stop. Returns (paths by length,
    walks examined). The walks of a round are cut into strings ``chunk`` at a time
    (:func:`strings_in_walks`); the result does not depend on ``chunk``.
    """
    budget = [max_expansions]
    greedy_walks(graph, [d for d, _ in starts], delta, 2 * max_pairs + 8)
    walks = [walks_from(graph, d, delta, 2 * max_pairs + 8, budget) for d, _ in starts]
    tries = {id(w): 0 for w in walks}
    groups: dict[int, list[Path]] = defaultdict(list)
    seen: set[tuple[int, ...]] = set()
    walked: set[tuple[int, ...]] = set()
    examined = 0
    next_check = min_paths
    kept = 0  # strings grouped so far
    while walks and examined < max_paths:
        alive = []
        first = 0
        while first < len(walks):
            # the next walks of the round, then their strings all at once: the walks do not
            # depend on the strings (a stop part-way through a chunk leaves the rest unused,
            # so the chunks shrink as the next agreement check comes near)
            to_check = next_check - max(map(len, groups.values()), default=0)
            per_walk = (kept + 1) / (examined + 4)
            size = int(min(chunk, max(4, 0.5 * to_check / per_walk)))
            got = []
            for w in walks[first: first + size]:
                taken = next(w, None)
                if taken is None:
                    continue
                tries[id(w)] += 1
                if tries[id(w)] < max_tries:
                    alive.append(w)
                got.append(taken)
            fresh = list(dict.fromkeys(t for t in got if t not in walked))
            strings = dict(zip(fresh, strings_in_walks(graph, fresh, rule, pair_length=pair_length)))
            new = {}  # the paths of the strings not seen before, all at once (with the walk met first)
            for taken in fresh:
                for crossings, bits, values in strings[taken]:
                    if crossings not in seen and crossings not in new:
                        new[crossings] = (crossings, bits, values, taken[0])
            paths = dict(zip(new, make_paths(graph, list(new.values()))))
            for taken in got:
                examined += 1
                if taken in walked:
                    continue  # a random walk that repeats an earlier one holds no new string
                walked.add(taken)
                if taken_out is not None:
                    taken_out.append(taken)
                for crossings, bits, values in strings[taken]:
                    if crossings in seen:
                        continue
                    seen.add(crossings)
                    path = paths[crossings]
                    data = path.data_bits
                    if data is None or not accept(len(data)):
                        continue
                    group = groups[len(data)]
                    group.append(path)
                    kept += 1
                    if len(group) >= next_check:
                        if len({p.start for p in group}) >= min_starts:
                            _, agreement = majority([p.data_bits for p in group], start_weights(group))
                            if min(agreement) >= agree:
                                return dict(groups), examined
                        next_check *= 2
            first += size
        walks = alive
    return dict(groups), examined


def strings_of_length(graph: Graph, walks: list[tuple[int, ...]], rule: StepRule, data_bits: int) -> list[Path]:
    """Re-read ``walks`` for strings of exactly ``data_bits`` data bits with matched markers
    (see :func:`strings_in_walk`); used once the open search has proposed a length."""
    seen: set[tuple[int, ...]] = set()
    out = []
    for taken, strings in zip(walks, strings_in_walks(graph, walks, rule, pair_length=data_bits + 2)):
        for crossings, bits, values in strings:
            if crossings in seen:
                continue
            seen.add(crossings)
            path = make_path(graph, crossings, bits, values, taken[0])
            if path.data_bits is not None and len(path.data_bits) == data_bits:
                out.append(path)
    return out


def weighted_median(values: np.ndarray, weights: list[float]) -> np.ndarray:
    """Per column of ``values`` (n×k) the weighted median (the lowest value whose cumulative
    weight reaches half the total)."""
    w = np.asarray(weights, float)
    order = np.argsort(values, axis=0, kind="stable")
    cum = np.cumsum(w[order], axis=0)
    at = (cum >= cum[-1] / 2 - 1e-12).argmax(axis=0)
    cols = np.arange(values.shape[1])
    return values[order[at, cols], cols]


def vote(paths: list[Path], log_m: float | None = None) -> Vote:
    """Start-weighted bitwise majority vote over paths that all give the same data length;
    with ``log_m`` also each bit's margin."""
    strings = [p.data_bits for p in paths]
    bits, agreement = majority(strings, start_weights(paths))
    exact = len({p.start for p, data in zip(paths, strings) if data == bits})
    exact_markers = len({p.marker for p, data in zip(paths, strings) if data == bits})
    margin = []
    if log_m is not None and all(len(p.data_ratios) == len(bits) for p in paths):
        values = np.array([p.data_ratios for p in paths], float)
        half = log_m / 2
        margin = (np.abs(weighted_median(values, start_weights(paths)) - half) / half).tolist()
    return Vote(bits, agreement, len(paths), len({p.start for p in paths}), exact, exact_markers, margin,
                list(paths), orientation_share(strings, bits, start_weights(paths)))


def orientation_share(strings: list[str], bits: str, weights: list[float], max_errors: int = 3) -> float:
    """Weighted share, among the data strings that are a near reading of ``bits`` one way or
    the other, of those that read it in its own direction. A string is a near reading of
    ``bits`` (or of ``bits`` reversed) within ``max_errors`` bits and fewer than half the
    distance between the two, so no string is near both. Guard bits misread at both ends turn
    a string round; a vote mixing both directions may have settled on the wrong one. Strings
    near neither (misread walks) say nothing about the direction: counted, they pulled the
    share of clean renders down to 0.8. 1.0 when no string is near either."""
    back = bits[::-1]
    if back == bits:
        return 1.0
    w = np.asarray(weights, float)
    arr = np.array([[c == "1" for c in s] for s in strings], bool)
    fwd = np.array([c == "1" for c in bits], bool)
    apart = int((fwd != fwd[::-1]).sum())
    limit = min(max_errors, (apart - 1) // 2)
    to_fwd, to_back = (arr != fwd).sum(1), (arr != fwd[::-1]).sum(1)
    near_fwd, near_back = w[to_fwd <= limit].sum(), w[to_back <= limit].sum()
    total = near_fwd + near_back
    return float(near_fwd / total) if total > 0 else 1.0


def length_counts(groups: dict[int, list[Path]]) -> Counter:
    return Counter({k: len(v) for k, v in groups.items()})
