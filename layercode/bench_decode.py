"""Decoder benchmark on the paper authors' images: ``python -m layercode.bench_decode``.

For renders/successful, renders/failed and jpeg (all 1,500 unless ``--limit``), prints the
images read correctly, misread (a tag reported, wrong code), refused (no tag reported), and
the median and 95th-percentile decode seconds per image (file reading excluded), and how
often the best candidate string was right, reported or not (what reading alone achieves). The truth
is the file name ``<code>_<view>``: the code in decimal, 24 bits, most significant bit first;
images are decoded with ``--raw --bits 24`` (``--no-hint`` lets the decoder find the length).

``--seeds K [--noise SIGMA]`` reads every image K times instead, each with Gaussian noise of
SIGMA levels (default 1, which cannot be seen) added to its RGB, seeds 0 … K−1: a read that
holds on the image but not under such noise is luck of the exact pixels, and a change is then
judged on the K reads per image rather than on one (each noisy read counts as an image in
the tallies).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper"
SETS = {"successful": ("renders/successful", "*.png"), "failed": ("renders/failed", "*.png"),
        "jpeg": ("jpeg", "*.jpg")}


def truth_of(path: Path) -> int:
    return int(path.stem.split("_")[0])


def set_files(data: Path, name: str, step: int = 1, limit: int | None = None) -> list[Path]:
    """The images of set ``name`` under ``data``, by name: every ``step``-th of the JPEGs
    (the renders all), at most ``limit``."""
    folder, pattern = SETS[name]
    return sorted((data / folder).glob(pattern))[:: max(1, step) if name == "jpeg" else 1][:limit]


def with_noise(photo, sigma: float, seed: int):
    """``photo`` with Gaussian noise of ``sigma`` levels (0–255) added to its RGB, rounded
    and clipped (alpha, greyness and chroma spacing kept: a grey photo gets the same noise in
    every channel); ``seed`` fixes the noise."""
    import numpy as np

    shape = photo.rgb.shape[:2] + (1,) if photo.grey else photo.rgb.shape
    noise = np.random.default_rng(seed).normal(0.0, sigma, shape).astype(np.float32)
    rgb = np.clip(np.rint(photo.rgb + noise), 0, 255).astype(np.uint8)
    return photo.with_rgb(rgb)


def run_set(name: str, files: list[Path], hint: bool, verbose: bool, reader: str = "both",
            noise: float = 0.0, seeds: int = 0):
    """A :class:`~layercode.benchstats.Tally` of ``reader`` on ``files``; with ``seeds`` > 0
    each file is read that many times with noise of ``noise`` levels instead of once as it is."""
    from layercode.benchstats import Tally
    from layercode.decode import read_photo
    from layercode.decode.readers import read_tag

    tally = Tally(name)
    for f in files:
        photo = read_photo(f)
        expected = truth_of(f)
        marks = []
        for seed in range(seeds) if seeds > 0 else [None]:
            taken = photo if seed is None else with_noise(photo, noise, seed)
            result = read_tag(taken, reader, bits=24 if hint else None, check="none")
            tally.add(result.found, result.id == expected, result.seconds,
                      candidate_right=bool(result.bits) and result.bits == format(expected, "024b"))
            marks.append("." if not result.found else "R" if result.id == expected else "X")
        if verbose and seeds > 0:
            print(f"  {f.name}: {''.join(marks)}  (R read, X misread, . refused; seeds 0-{seeds - 1})", flush=True)
        elif verbose:
            verdict = "refused" if not result.found else "ok" if result.id == expected else f"MISREAD {result.id}"
            print(f"  {f.name}: {verdict} conf {result.confidence:.2f} {result.seconds:.3f} s {result.reason}",
                  flush=True)
    return tally


def _s(seconds: float | None) -> str:
    return "–" if seconds is None else f"{seconds:.3f} s"


def _line(name: str, stats: dict) -> str:
    return (f"{name:>10}: {stats['images']:5d} images  correct {stats['correct']:5d}  "
            f"misread {stats['misread']:4d}  refused {stats['refused']:5d}  "
            f"best-candidate right {stats['candidate_right']:4d}  "
            f"median {_s(stats['median_s'])}  p95 {_s(stats['p95_s'])}  "
            f"(found {_s(stats['median_found_s'])}, refused {_s(stats['median_refused_s'])})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m layercode.bench_decode", description=__doc__.split("\n")[0])
    parser.add_argument("--sets", default="successful,failed,jpeg", help="comma list of: successful, failed, jpeg")
    parser.add_argument("--limit", type=int, default=None, help="at most this many images per set (first by name)")
    parser.add_argument("--step", type=int, default=1, help="every STEP-th JPEG (by name)")
    parser.add_argument("--data", type=Path, default=DATA, help="the paper data folder")
    parser.add_argument("--no-hint", action="store_true", help="do not tell the decoder the length (24 bits)")
    parser.add_argument("--reader", choices=("both", "scan", "graph"), default="both",
                        help="both (default): the profile reader, then the graph decoder where it abstains")
    parser.add_argument("--noise", type=float, default=1.0, metavar="SIGMA",
                        help="with --seeds: noise of SIGMA levels (0-255) added to the RGB (default 1)")
    parser.add_argument("--seeds", type=int, default=0, metavar="K",
                        help="read each image K times with noise (seeds 0..K-1) instead of once as it is")
    parser.add_argument("--json", action="store_true", help="print one JSON object per set")
    parser.add_argument("-v", "--verbose", action="store_true", help="one line per image")
    args = parser.parse_args(argv)
    if args.seeds < 0 or not args.noise >= 0:
        print("error: --seeds and --noise must not be negative", file=sys.stderr)
        return 2
    if not args.data.is_dir():
        print(f"error: the paper data folder {args.data} is absent", file=sys.stderr)
        return 2
    from layercode.benchstats import Tally

    total, renders = Tally("all"), Tally("renders")  # the renders: all 2048²
    started = time.perf_counter()
    for name in args.sets.split(","):
        if name not in SETS:
            print(f"error: unknown set {name!r}; use {', '.join(SETS)}", file=sys.stderr)
            return 2
        files = set_files(args.data, name, args.step, args.limit)
        tally = run_set(name, files, not args.no_hint, args.verbose, args.reader, args.noise, args.seeds)
        total.merge(tally)
        if name != "jpeg":
            renders.merge(tally)
        print(json.dumps(tally.to_dict()) if args.json else _line(name, tally.to_dict()), flush=True)
    for tally in ([renders] if renders.total else []) + [total]:
        stats = tally.to_dict()
        if args.json:
            print(json.dumps(stats))
        else:
            n = max(stats["images"], 1)
            print(f"{tally.name:>10}: {stats['images']:5d} images  correct {stats['correct']:5d} "
                  f"({100 * stats['correct'] / n:.1f} %)  misread {stats['misread']} "
                  f"({100 * stats['misread'] / n:.2f} %)  refused {stats['refused']}  "
                  f"median {_s(stats['median_s'])}  (found {_s(stats['median_found_s'])}, "
                  f"refused {_s(stats['median_refused_s'])})")
    if not args.json:
        print(f"[{time.perf_counter() - started:.0f} s wall]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
