"""Decoding paths through the region graph (§4.2) with voting and early termination (§4.3).

A path starts at a marker region, steps from region to region without turning back along
the print direction (``v_in · v_out ≥ delta``), and ends where the thickness jumps up to a
marker. Each step is read by a small state machine over the two data thicknesses h and M·h:

- from h: ratio ≈ 1 → bit 0, ≈ M → bit 1 (now M·h), ≈ N → end marker;
- from M·h: ≈ 1 → bit 0, ≈ 1/M → bit 1 (now h), ≈ N/M → end marker;

a step that fits none (e.g. thinner than h) cuts the branch.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from layercode import codec
from layercode.decode.ratios import Edges

INVALID, END = -1, 2


@dataclass
class Graph:
    """Adjacency of usable edges: ``nbrs[node]`` = list of (neighbour, log ratio, vx, vy)
    for the directed step node → neighbour."""

    nbrs: dict[int, list[tuple[int, float, float, float]]]


def build_graph(edges: Edges, min_samples: int = 2) -> Graph:
    """Directed adjacency from the edge table; edges without ``min_samples`` uncensored
    samples cannot be read and are left out."""
    nbrs: dict[int, list] = defaultdict(list)
    usable = np.isfinite(edges.r) & (edges.n >= min_samples)
    for a, b, r, (vx, vy) in zip(edges.a[usable].tolist(), edges.b[usable].tolist(), edges.r[usable].tolist(),
                                 edges.v[usable].tolist()):
        nbrs[a].append((b, r, vx, vy))
        nbrs[b].append((a, -r, -vx, -vy))
    return Graph(dict(nbrs))


@dataclass(frozen=True)
class StepRule:
    """Thresholds of the state machine in log units, from log M and log N."""

    log_m: float
    log_n: float

    def start(self, s: float) -> int | None:
        """State (0 = h, 1 = M·h) after leaving a marker with log ratio ``s``, or None."""
        mu, lam = self.log_m, self.log_n
        if s >= -(lam - mu) + mu / 2:
            return None
        return 0 if s < -(lam - mu / 2) else 1

    def step(self, state: int, s: float) -> tuple[int, int]:
        """(bit or END or INVALID, next state) for a step with log ratio ``s``."""
        mu, lam = self.log_m, self.log_n
        if state == 0:
            if s < -mu / 2:
                return INVALID, 0
            if s < mu / 2:
                return 0, 0
            if s < (mu + lam) / 2:
                return 1, 1
            return END, 0
        if s < -1.5 * mu:
            return INVALID, 1
        if s < -mu / 2:
            return 1, 0
        if s < max(mu / 2, (lam - mu) / 2):
            return 0, 1
        return END, 1


@dataclass
class Path:
    """One decoding path: region ids (both markers included) and the pair bits read between
    the markers (printed or reversed order)."""

    nodes: tuple[int, ...]
    pair_bits: str

    @property
    def data_bits(self) -> str | None:
        return codec.frame_from_pair_bits(self.pair_bits)


def paths_from(graph: Graph, start: int, rule: StepRule, delta: float = 0.35,
               max_pairs: int = 130, budget: list[int] | None = None) -> Iterator[Path]:
    """Depth-first paths from marker ``start`` (lazily; most aligned neighbour first).

    ``budget`` is a one-element list of remaining node expansions shared by all walks.
    """
    for first, s1, vx, vy in graph.nbrs.get(start, ()):
        state = rule.start(s1)
        if state is None:
            continue
        # stack entries: (node, state, v_in, nodes so far, bits so far)
        stack = [(first, state, (vx, vy), (start, first), "")]
        while stack:
            if budget is not None:
                if budget[0] <= 0:
                    return
                budget[0] -= 1
            node, state, (ix, iy), nodes, bits = stack.pop()
            children = []
            for nxt, s, ox, oy in graph.nbrs.get(node, ()):
                align = ix * ox + iy * oy
                if align < delta or nxt in nodes:
                    continue
                bit, new_state = rule.step(state, s)
                if bit == INVALID:
                    continue
                if bit == END:
                    yield Path(nodes + (nxt,), bits)
                    continue
                if len(bits) + 1 > max_pairs:
                    continue
                children.append((align, (nxt, new_state, (ox, oy), nodes + (nxt,), bits + str(bit))))
            children.sort(key=lambda c: c[0])
            stack.extend(c[1] for c in children)


@dataclass
class Vote:
    """Bitwise majority over the data strings of one length: ``bits``, per-bit
    ``agreement`` (share of the majority), the supporting ``paths`` and ``count``."""

    bits: str
    agreement: list[float]
    count: int
    paths: list[Path] = field(default_factory=list)

    @property
    def min_agreement(self) -> float:
        return min(self.agreement) if self.agreement else 0.0


def majority(strings: list[str]) -> tuple[str, list[float]]:
    """Bitwise majority of equal-length strings (ties → 0) and each bit's agreement share."""
    arr = np.array([[c == "1" for c in s] for s in strings], bool)
    ones = arr.mean(0)
    bits = "".join("1" if f > 0.5 else "0" for f in ones)
    return bits, [float(max(f, 1 - f)) for f in ones]


def collect_paths(graph: Graph, starts: list[int], rule: StepRule, accept: Callable[[int], bool],
                  delta: float = 0.35, max_pairs: int = 130, min_paths: int = 64, agree: float = 0.8,
                  max_paths: int = 2000, max_expansions: int = 40000) -> tuple[dict[int, list[Path]], int]:
    """Walk from every start marker in turn (round robin) and group the framed paths by data
    length (only lengths ``accept`` allows).

    Early termination: once ``min_paths`` distinct paths of one length are in and every bit
    agrees at ``agree`` or more, stop. Returns (paths by length, paths examined).
    """
    budget = [max_expansions]
    walks = [paths_from(graph, s, rule, delta, max_pairs, budget) for s in starts]
    groups: dict[int, list[Path]] = defaultdict(list)
    seen: set[tuple[int, ...]] = set()
    examined = 0
    next_check = min_paths
    while walks and examined < max_paths:
        alive = []
        for walk in walks:
            path = next(walk, None)
            if path is None:
                continue
            alive.append(walk)
            examined += 1
            key = min(path.nodes, path.nodes[::-1])
            if key in seen:
                continue
            seen.add(key)
            data = path.data_bits
            if data is None or not accept(len(data)):
                continue
            group = groups[len(data)]
            group.append(path)
            if len(group) >= next_check:
                _, agreement = majority([p.data_bits for p in group])
                if min(agreement) >= agree:
                    return dict(groups), examined
                next_check *= 2
        walks = alive
    return dict(groups), examined


def vote(paths: list[Path]) -> Vote:
    """Bitwise majority vote over paths that all give the same data length."""
    strings = [p.data_bits for p in paths]
    bits, agreement = majority(strings)
    return Vote(bits, agreement, len(paths), list(paths))


def length_counts(groups: dict[int, list[Path]]) -> Counter:
    return Counter({k: len(v) for k, v in groups.items()})
