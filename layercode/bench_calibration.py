"""Held-out check of the abstention limits on the paper authors' images:
``python -m layercode.bench_calibration``.

The limits that decide when a reader abstains (independent strings reading the vote exactly,
every bit's agreement and level margin) were chosen on all 1,517 of the authors' images. To
see how much of their balance of reads and misreads is fitted to this set, each image is read
once by each reader (raw 24 bits with the length hint, as :mod:`layercode.bench_decode`
reads), every vote kept with its statistics (and each reader's second, closer look where its
first voted); the chain of :func:`layercode.decode.readers.read_tag` is then replayed under other limits without decoding again. Limits are chosen on a random half
(most reads with misreads under ``--budget`` there) and scored on the other half; the current
limits are scored on the same halves.

The replay copies the accept rules for a raw payload with a known length. It first replays the
current limits and counts the images where the replay and the readers' own decisions differ:
a non-zero count means a rule changed and this module must follow (exit status 1).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

from layercode.bench_decode import DATA, SETS, set_files, truth_of

BITS = 24
SCAN_GRID = dict(exact=(1, 2, 3, 4, 5, 6), agreement=(0.5, 0.55, 0.6, 0.65, 0.7, 0.75),
                 margin=(0.0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5))
GRAPH_GRID = dict(exact=(2, 3, 4, 5, 6), agreement=(0.5, 0.55, 0.6, 0.65),
                  margin=(0.1, 0.15, 0.2, 0.25, 0.3, 0.35))


@dataclass(frozen=True)
class Vote:
    """One image's readings: ``truth`` the code's 24 bits; ``scan_*`` the profile reader's vote
    (None where it stopped before voting; ``scan_found`` its own decision), ``graph_*`` the
    graph decoder's; ``graph_exact_of_scan``: the graph's start crossings that read the profile
    reader's vote exactly (the agreeing rule); ``closer_*`` the profile reader's vote at its
    closer working scale (read where its first look voted), ``graph_closer_*`` the graph
    decoder's (read where ``Settings.closer_exact`` of its starts read its first vote)."""

    name: str
    truth: str
    scan_found: bool
    untagged: bool
    scan_bits: str | None
    scan_sites: int
    scan_exact: int
    scan_agreement: float
    scan_margin: float
    scan_share: float
    graph_found: bool
    graph_bits: str | None
    graph_exact: int
    graph_agreement: float
    graph_margin: float
    graph_orientation: float
    graph_share: float
    graph_exact_of_scan: int
    closer_found: bool
    closer_bits: str | None
    closer_sites: int
    closer_exact: int
    closer_agreement: float
    closer_margin: float
    closer_share: float
    graph_closer_found: bool
    graph_closer_bits: str | None
    graph_closer_exact: int
    graph_closer_agreement: float
    graph_closer_margin: float
    graph_closer_orientation: float
    graph_closer_share: float


@dataclass(frozen=True)
class Limits:
    """The limits swept: the profile reader's (sites reading the vote exactly, every bit's
    agreement, margin in half level steps) and the graph decoder's (start crossings, agreement,
    margin in half log M)."""

    scan_exact: int
    scan_agreement: float
    scan_margin: float
    graph_exact: int
    graph_agreement: float
    graph_margin: float

    def short(self) -> str:
        return (f"profile {self.scan_exact} / {self.scan_agreement:.2f} / {self.scan_margin:.2f}, "
                f"graph {self.graph_exact} / {self.graph_agreement:.2f} / {self.graph_margin:.2f}")


def current_limits() -> Limits:
    from layercode.decode import Settings
    from layercode.decode.scan import ScanSettings

    s, g = ScanSettings(), Settings()
    return Limits(s.min_exact, s.min_agreement, s.min_margin, g.accept_exact, g.accept_agreement, g.accept_margin)


def read_votes(photo, name: str, truth: str) -> Vote:
    """Both readers' votes on ``photo`` (raw ``BITS`` bits, length hint), and their closer
    looks where their first voted."""
    from layercode.decode import Settings, decode_image
    from layercode.decode.readers import graph_looks_closer
    from layercode.decode.scan import ScanSettings, scan_decode

    st: dict = {}
    scanned = scan_decode(photo, bits=BITS, check="none", stages=st)
    graph = decode_image(photo, bits=BITS, check="none", keep_detail=True)
    g = graph.stages
    voted = st.get("voted")
    paths = (graph.detail or {}).get("paths") or []
    closer: dict = {}
    closer_found = voted and scan_decode(photo, bits=BITS, check="none", stages=closer,
                                         settings=ScanSettings().looking_closer()) is not None
    again = None
    if graph_looks_closer(graph):
        again = decode_image(photo, bits=BITS, check="none", settings=Settings().looking_closer())
    a = again.stages if again is not None else {}
    return Vote(name, truth, scanned is not None, bool(st.get("untagged")), voted,
                st.get("sites", 0), st.get("exact", 0), st.get("agreement", 0.0), st.get("margin", -1.0),
                st.get("share", 0.0), graph.found, graph.bits or None, g.get("exact_starts", 0),
                g.get("min_agreement", 0.0), g.get("min_margin", -1.0), g.get("orientation", 0.0),
                g.get("share", 0.0), len({p.start for p in paths if voted and p.data_bits == voted}),
                bool(closer_found), closer.get("voted"), closer.get("sites", 0), closer.get("exact", 0),
                closer.get("agreement", 0.0), closer.get("margin", -1.0), closer.get("share", 0.0),
                bool(again and again.found), again.bits or None if again else None, a.get("exact_starts", 0),
                a.get("min_agreement", 0.0), a.get("min_margin", -1.0), a.get("orientation", 0.0), a.get("share", 0.0))


def load_votes(path: Path) -> list[Vote]:
    """Votes written by ``--save``; a file that is not one says so."""
    from layercode.errors import LayerCodeError

    try:
        with open(path) as handle:
            return [Vote(**json.loads(line)) for line in handle if line.strip()]
    except (OSError, ValueError, TypeError) as exc:
        raise LayerCodeError(f"{path} holds no votes saved by --save of this version ({exc}): "
                             f"record them again") from None


def _blank(bits: str | None) -> bool:
    """No vote, or one without a 1: no ID (:func:`layercode.payload.decode_payload`)."""
    return not bits or "1" not in bits


def vote_arrays(votes: list[Vote]) -> dict:
    """The votes' fields as arrays (one entry per image) and what follows from them."""
    import numpy as np

    from layercode.decode import Settings

    a = {k: np.array([getattr(v, k) for v in votes]) for k in Vote.__dataclass_fields__
         if k not in ("name", "truth", "scan_bits", "graph_bits", "closer_bits", "graph_closer_bits")}
    a["scan_right"] = np.array([v.scan_bits == v.truth for v in votes])
    a["graph_right"] = np.array([v.graph_bits == v.truth for v in votes])
    a["closer_right"] = np.array([v.closer_bits == v.truth for v in votes])
    a["scan_looks_closer"] = np.array([bool(v.scan_bits) for v in votes])  # (a blank vote too)
    a["scan_voted"] = np.array([not _blank(v.scan_bits) for v in votes])
    a["closer_voted"] = np.array([not _blank(v.closer_bits) for v in votes])
    a["graph_closer_voted"] = np.array([not _blank(v.graph_closer_bits) for v in votes])
    a["graph_closer_right"] = np.array([v.graph_closer_bits == v.truth for v in votes])
    a["graph_closer_same"] = np.array([bool(v.graph_bits) and v.graph_closer_bits == v.graph_bits for v in votes])
    a["graph_voted"] = np.array([not _blank(v.graph_bits) for v in votes])
    a["graph_looks_closer"] = a["graph_voted"] & (a["graph_exact"] >= Settings().closer_exact)
    a["agree_bits"] = np.array([bool(v.scan_bits) and v.graph_bits == v.scan_bits for v in votes])
    return a


def scan_accepts(a: dict, exact, agreement, margin, look: str = "scan"):
    """:func:`layercode.decode.scan.scan_decode`'s rule for a raw payload of known length,
    over the images (limits may be column arrays: one row per setting), on its first look
    (``look`` "scan") or its closer one ("closer")."""
    from layercode.decode.scan import ScanSettings

    s = ScanSettings()
    return (a[f"{look}_voted"] & (a[f"{look}_sites"] >= s.min_sites) & (a[f"{look}_share"] >= s.min_share)
            & (a[f"{look}_exact"] >= exact) & (a[f"{look}_agreement"] >= agreement)
            & (a[f"{look}_margin"] >= margin))


def graph_accepts(a: dict, exact, agreement, margin, look: str = "graph"):
    """:func:`layercode.decode.decode_image`'s rule for a raw payload of known length, on its
    first look (``look`` "graph") or its closer one ("graph_closer")."""
    from layercode.decode import Settings

    g = Settings()
    return (a[f"{look}_voted"] & (a[f"{look}_orientation"] >= g.accept_orientation)
            & (a[f"{look}_share"] >= g.accept_share) & (a[f"{look}_exact"] >= exact)
            & (a[f"{look}_agreement"] >= agreement) & (a[f"{look}_margin"] >= margin))


def replay(a: dict, scan_ok, graph_ok, closer_ok, graph_closer_ok):
    """Where :func:`~layercode.decode.readers.read_tag`'s chain answers with the profile
    reader's vote, the graph decoder's, the profile reader's closer look and the graph
    decoder's, given that they accept ``scan_ok``, ``graph_ok``, ``closer_ok`` and
    ``graph_closer_ok``: the profile reader; where it refuses (and saw stripes with bit
    ratios) the graph decoder; where both refuse, the agreeing rule; where that fails too,
    the profile reader's closer look at its vote, then the graph decoder's at its own (which
    must read the same bits)."""
    from layercode.decode.readers import AGREEING_MARGIN, AGREEING_STARTS

    agree = a["scan_voted"] & (a["scan_margin"] >= AGREEING_MARGIN) & (
        a["agree_bits"] | (a["graph_exact_of_scan"] >= AGREEING_STARTS))
    rest = ~scan_ok & ~a["untagged"]
    by_scan = scan_ok | rest & ~graph_ok & agree
    by_graph = rest & graph_ok
    left = rest & ~graph_ok & ~agree
    by_closer = left & a["scan_looks_closer"] & closer_ok
    by_graph_closer = left & ~by_closer & a["graph_looks_closer"] & a["graph_closer_same"] & graph_closer_ok
    return by_scan, by_graph, by_closer, by_graph_closer


def _accepted(a: dict, limits: Limits):
    return (scan_accepts(a, limits.scan_exact, limits.scan_agreement, limits.scan_margin),
            graph_accepts(a, limits.graph_exact, limits.graph_agreement, limits.graph_margin),
            scan_accepts(a, limits.scan_exact, limits.scan_agreement, limits.scan_margin, "closer"),
            graph_accepts(a, limits.graph_exact, limits.graph_agreement, limits.graph_margin, "graph_closer"))


def answers(votes: list[Vote], limits: Limits) -> list[str | None]:
    """The bits the chain reports on each image under ``limits`` (None: refused)."""
    a = vote_arrays(votes)
    by_scan, by_graph, by_closer, by_graph_closer = replay(a, *_accepted(a, limits))
    return [v.scan_bits if s else v.graph_bits if g else v.closer_bits if c else v.graph_closer_bits if gc else None
            for v, s, g, c, gc in zip(votes, by_scan, by_graph, by_closer, by_graph_closer)]


def replay_differences(votes: list[Vote], limits: Limits) -> list[str]:
    """Images where the replayed rules at ``limits`` (the current ones) disagree with what the
    readers decided themselves."""
    a = vote_arrays(votes)
    scan, graph, closer, graph_closer = _accepted(a, limits)
    differ = ((scan != a["scan_found"]) | (~a["scan_found"] & ~a["untagged"] & (graph != a["graph_found"]))
              | (a["scan_looks_closer"] & (closer != a["closer_found"]))
              | (a["graph_looks_closer"] & (graph_closer != a["graph_closer_found"])))
    return [v.name for v, d in zip(votes, differ) if d]


def grid_of(current: Limits) -> list[Limits]:
    scan = list(itertools.product(*SCAN_GRID.values()))
    graph = list(itertools.product(*GRAPH_GRID.values()))
    grid = [Limits(*s, *g) for s in scan for g in graph]
    return grid if current in grid else grid + [current]


def outcomes(votes: list[Vote], grid: list[Limits]):
    """(right, wrong): boolean arrays (limits × images) of the replayed answers."""
    import numpy as np

    a = vote_arrays(votes)
    column = lambda values: np.array(values)[:, None]
    scan_ok = scan_accepts(a, column([g.scan_exact for g in grid]), column([g.scan_agreement for g in grid]),
                           column([g.scan_margin for g in grid]))
    graph_ok = graph_accepts(a, column([g.graph_exact for g in grid]), column([g.graph_agreement for g in grid]),
                             column([g.graph_margin for g in grid]))
    closer_ok = scan_accepts(a, column([g.scan_exact for g in grid]), column([g.scan_agreement for g in grid]),
                             column([g.scan_margin for g in grid]), "closer")
    graph_closer_ok = graph_accepts(a, column([g.graph_exact for g in grid]), column([g.graph_agreement for g in grid]),
                                    column([g.graph_margin for g in grid]), "graph_closer")
    by_scan, by_graph, by_closer, by_graph_closer = replay(a, scan_ok, graph_ok, closer_ok, graph_closer_ok)
    right = (by_scan & a["scan_right"] | by_graph & a["graph_right"] | by_closer & a["closer_right"]
             | by_graph_closer & a["graph_closer_right"])
    return right, (by_scan | by_graph | by_closer | by_graph_closer) & ~right


def best_limits(right, wrong, budget: float) -> int:
    """The grid index with most reads among the limits misreading at most ``budget`` of the
    images, then fewest misreads; where none is under the budget, the fewest misreads."""
    import numpy as np

    r, w = right.sum(1), wrong.sum(1)
    allowed = w <= budget * right.shape[1]
    return int(np.lexsort((r, -w, np.where(allowed, r, -w), allowed))[-1])


def held_out(right, wrong, splits: int, budget: float, seed: int = 0) -> list[dict]:
    """For ``splits`` random halves: the limits (grid index) with most reads on one half among
    those misreading at most ``budget`` of it, and their reads and misreads on the other half."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n = right.shape[1]
    out = []
    for _ in range(splits):
        fit = rng.random(n) < 0.5
        test = ~fit
        best = best_limits(right[:, fit], wrong[:, fit], budget)
        out.append(dict(chosen=best, fit_images=int(fit.sum()), images=int(test.sum()),
                        fit_right=int(right[best, fit].sum()), fit_wrong=int(wrong[best, fit].sum()),
                        right=int(right[best, test].sum()), wrong=int(wrong[best, test].sum()), test=test))
    return out


def _pct(values) -> str:
    import numpy as np

    values = np.asarray(values, float) * 100
    return f"{values.mean():.2f} % ({values.min():.2f}–{values.max():.2f})"


def main(argv: list[str] | None = None) -> int:
    from layercode.decode import read_photo
    from layercode.errors import LayerCodeError

    ap = argparse.ArgumentParser(prog="python -m layercode.bench_calibration", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DATA, help="the paper data folder")
    ap.add_argument("--step", type=int, default=1, help="every STEP-th JPEG (by name), as bench_decode")
    ap.add_argument("--splits", type=int, default=100, help="random halves to choose and score on")
    ap.add_argument("--budget", type=float, default=0.005, help="misreads allowed on the half limits are chosen on")
    ap.add_argument("--save", type=Path, metavar="FILE", help="write the recorded votes to FILE (JSON lines)")
    ap.add_argument("--load", type=Path, metavar="FILE", help="replay the votes saved in FILE instead of reading images")
    args = ap.parse_args(argv)
    if args.load:
        try:
            votes = load_votes(args.load)
        except LayerCodeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"loaded the votes on {len(votes)} images from {args.load}")
    elif not args.data.is_dir():
        print(f"skipped: {args.data} is absent (the authors' images are not on this machine)")
        return 0
    else:
        files = [f for name in SETS for f in set_files(args.data, name, args.step)]
        started = time.perf_counter()
        votes = [read_votes(read_photo(f), f.name, format(truth_of(f), f"0{BITS}b")) for f in files]
        print(f"recorded both readers' votes on {len(votes)} images in {time.perf_counter() - started:.0f} s")
    if args.save:
        from layercode.atomic import write_text

        write_text(args.save, "".join(json.dumps(asdict(v)) + "\n" for v in votes))
    current = current_limits()
    differ = replay_differences(votes, current)
    print(f"replay of the current limits: {len(differ)} of {len(votes)} decisions differ from the readers'"
          + (f" ({', '.join(differ[:5])}): the rules changed, update this module" if differ else ""))
    grid = grid_of(current)
    right, wrong = outcomes(votes, grid)
    now = grid.index(current)
    n = len(votes)
    print(f"current limits ({current.short()}): {right[now].sum()} right ({right[now].sum() / n:.1%}), "
          f"{wrong[now].sum()} misread ({wrong[now].sum() / n:.2%})")
    best = best_limits(right, wrong, args.budget)
    print(f"best of {len(grid)} on all with misreads <= {args.budget:.1%}: {grid[best].short()}: "
          f"{right[best].sum()} right, {wrong[best].sum()} misread")
    runs = held_out(right, wrong, args.splits, args.budget)
    print(f"held out, {args.splits} random halves (limits chosen on one half, misreads <= {args.budget:.1%} there; "
          f"scored on the other):")
    print(f"  chosen limits, on their half:   right {_pct([r['fit_right'] / r['fit_images'] for r in runs])}, "
          f"misread {_pct([r['fit_wrong'] / r['fit_images'] for r in runs])}")
    print(f"  chosen limits, on the other:    right {_pct([r['right'] / r['images'] for r in runs])}, "
          f"misread {_pct([r['wrong'] / r['images'] for r in runs])}")
    print(f"  current limits, on the other:   right {_pct([right[now, r['test']].sum() / r['images'] for r in runs])}, "
          f"misread {_pct([wrong[now, r['test']].sum() / r['images'] for r in runs])}")
    picked = [grid[r["chosen"]] for r in runs]
    print(f"  the current limits were chosen on {sum(p == current for p in picked)} of {len(runs)} halves; "
          f"commonest choices: " + "; ".join(f"{p.short()} ×{c}" for p, c in Counter(picked).most_common(3)))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
