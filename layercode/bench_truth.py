"""Where a right reading is lost: ``python -m layercode.bench_truth``.

For each of the authors' renders (or ``--sets``/``--step`` as in :mod:`layercode.bench_decode`),
a search told the true code looks for it in what each reader measured, before any vote or
limit:

- graph decoder: from each start crossing, a depth-first search through the crossing graph
  under the walks' own rules (links, ``v_in · v_out ≥ Δ``, no piece twice) for a path whose
  layers follow the true code's thicknesses (each layer's log thickness within
  ``tolerance`` × log M of the last four layers' level, the end a marker). Printed: start
  crossings with a complete right path, and the deepest right prefix (layers of the copy);
- profile reader: every window of as many runs as a copy has, in every profile, fitted to
  the true log thicknesses with a linear trend. Printed: profiles holding a window whose
  worst residual is below ``tolerance`` × log M, and the smallest worst residual (× log M).

An image whose reader refuses although the right string is in its measurements is lost to
the abstention or the vote; one without it is lost to the picture (segmentation, links,
profiles). The searches are diagnostics, slow by design (seconds per render).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from layercode import codec
from layercode.bench_decode import DATA, set_files, truth_of
from layercode.decode import decode_image, read_photo
from layercode.decode.profiles import Runs
from layercode.decode.readers import read_tag
from layercode.decode.scan import scan_decode
from layercode.decode.walk import Graph

TOLERANCE = 0.5      # × log M: a layer's level may stray this far (half the step between levels)
MAX_VISITS = 100_000  # search steps per start crossing and direction


@dataclass(frozen=True)
class GraphTruth:
    """``starts``: start crossings with a complete right path (either reading direction);
    ``deepest``: most layers of the copy (markers included) matched from any start;
    ``layers``: layers in a copy."""

    starts: int
    deepest: int
    layers: int


@dataclass(frozen=True)
class RunsTruth:
    """``rows``: profiles (run rows) holding a right window; ``best``: the smallest worst
    residual of any window (× log M; inf without a window that long); ``layers``: as above."""

    rows: int
    best: float
    layers: int


def right_paths(graph: Graph, starts, log_m: float, units: list[float], delta: float = 0.35,
                tolerance: float = TOLERANCE, max_visits: int = MAX_VISITS) -> GraphTruth:
    """Search ``graph`` from each of ``starts`` ((crossing, state) pairs, as
    :func:`~layercode.decode.walk.start_crossings` gives) for the layers of ``units`` (one
    copy, markers at both ends, in units of h) in either direction."""
    found, deepest = 0, 1
    for pattern in (units, units[::-1]):
        logs = [math.log(u) for u in pattern]
        end_step = logs[-1] - logs[-2]
        for d0, _ in starts:
            if not np.isfinite(graph.ly[d0]):
                continue
            state = {"visits": 0, "deep": 1, "complete": False}

            def search(d: int, j: int, used: set, levels: list) -> None:
                # j: the layer entered by crossing d (0 is the start marker)
                state["visits"] += 1
                state["deep"] = max(state["deep"], j + 1)
                if state["complete"] or state["visits"] > max_visits:
                    return
                options, pieces, _, _ = graph.steps(d, delta)
                for e, piece in zip(options, pieces):
                    if piece in used:
                        continue
                    if j + 1 == len(logs) - 1:  # into the end marker: thicker by the marker step
                        s = graph.s_end[e] if np.isfinite(graph.s_end[e]) else graph.s[e]
                        if np.isfinite(s) and s > end_step - tolerance * log_m:
                            state["complete"] = True
                            state["deep"] = len(logs)
                            return
                        continue
                    if not np.isfinite(graph.ly[e]):
                        continue
                    level = graph.ly[e] - logs[j + 1]
                    if abs(level - sum(levels[-4:]) / len(levels[-4:])) < tolerance * log_m:
                        used.add(piece)
                        search(e, j + 1, used, levels + [level])
                        used.discard(piece)

            search(d0, 1, {d0 >> 1}, [graph.ly[d0] - logs[1]])
            found += state["complete"]
            deepest = max(deepest, state["deep"])
    return GraphTruth(found, deepest, len(units))


def _trend_projections(n: int, min_part: int) -> list[np.ndarray]:
    """n×n least-squares projections onto one linear trend, and onto two (one each side of a
    crease after layer k, each part ≥ ``min_part`` layers), as the profile reader fits them."""
    def onto(t: np.ndarray) -> np.ndarray:
        design = np.c_[t, np.ones(len(t))]
        return design @ np.linalg.pinv(design)

    t = np.arange(n, dtype=float)
    out = [onto(t)]
    for k in range(min_part, n - min_part + 1):
        hat = np.zeros((n, n))
        hat[:k, :k], hat[k:, k:] = onto(t[:k]), onto(t[k:])
        out.append(hat)
    return out


def right_windows(runs: Runs, log_m: float, units: list[float], tolerance: float = TOLERANCE,
                  min_part: int = 6) -> RunsTruth:
    """Fit every window of ``len(units)`` consecutive runs of every row of ``runs`` to the log
    of ``units`` (either direction) plus a linear trend, or two trends split at a crease (as
    :func:`~layercode.decode.levels.split_at_jumps` allows), by least squares."""
    n = len(units)
    target = np.log(np.asarray(units, float))
    hats = _trend_projections(n, min_part)
    rows, best = 0, math.inf
    logs = np.log(np.maximum(runs.lengths, 1e-6))
    for r in range(len(runs)):
        x = logs[runs.offsets[r]:runs.offsets[r + 1]]
        if len(x) < n:
            continue
        windows = np.lib.stride_tricks.sliding_window_view(x, n)
        worst = math.inf
        for pattern in (target, target[::-1]):
            d = windows - pattern
            for hat in hats:
                worst = min(worst, float(np.abs(d - d @ hat.T).max(1).min()) / log_m)
        best = min(best, worst)
        rows += worst < tolerance
    return RunsTruth(rows, best, n)


def measure(path, tolerance: float = TOLERANCE) -> tuple[str, GraphTruth | None, RunsTruth | None]:
    """What the default reader made of one image of the authors (``"right"``, ``"misread"``
    or ``"refused"``; raw 24 bits, the truth from its name) and both searches (None where a
    reader stopped before it measured anything)."""
    truth = format(truth_of(path), "024b")
    units = codec.encode_units(truth)
    photo = read_photo(path)
    got = read_tag(photo, "both", bits=24, check="none")
    outcome = "refused" if not got.found else "right" if got.bits == truth else "misread"
    graph_detail = decode_image(photo, bits=24, check="none", keep_detail=True).detail or {}
    scan_detail: dict = {}
    scan_decode(photo, bits=24, check="none", detail=scan_detail)
    in_graph = None
    if "graph" in graph_detail:
        rule = graph_detail["rule"]
        in_graph = right_paths(graph_detail["graph"], graph_detail["starts"], rule.log_m, units,
                               tolerance=tolerance)
    in_runs = None
    if "runs" in scan_detail:
        in_runs = right_windows(scan_detail["runs"], scan_detail["log_m"], units, tolerance)
    return outcome, in_graph, in_runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m layercode.bench_truth", description=__doc__.split("\n")[0])
    parser.add_argument("--sets", default="successful,failed", help="comma list of: successful, failed, jpeg")
    parser.add_argument("--step", type=int, default=1, help="every STEP-th JPEG (by name)")
    parser.add_argument("--data", default=str(DATA), help="the paper data folder")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE, help="× log M a layer's level may stray")
    args = parser.parse_args(argv)
    data = Path(args.data)
    if not data.is_dir():
        print(f"skipped: {data} is absent (the authors' images are read from ../shared/data/paper)")
        return 0
    for name in args.sets.split(","):
        files = set_files(data, name.strip(), args.step)
        print(f"{name}: the default reader's outcome; graph: start crossings with a right path, the deepest "
              f"right layer of the copy; profiles: rows holding it, the smallest worst residual × log M", flush=True)
        tally: Counter = Counter()
        for f in files:
            outcome, g, r = measure(f, args.tolerance)
            gs = "graph —" if g is None else f"graph {g.starts:3d} starts, deepest {g.deepest:2d}/{g.layers}"
            rs = "profiles —" if r is None else f"profiles {r.rows:3d} rows, best {r.best:5.2f}"
            held = bool((g and g.starts) or (r and r.rows))
            tally[outcome, held] += 1
            print(f"  {f.name}: {outcome:8s} {gs}; {rs}", flush=True)
        print(f"{name}: {len(files)} images; " + "; ".join(
            f"{outcome} {tally[outcome, True]} with the right string measured, {tally[outcome, False]} without"
            for outcome in ("right", "misread", "refused")), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
