"""Profile-scan benchmark on the paper authors' images: ``python -m layercode.bench_scan``.

Per set (renders/successful, renders/failed, jpeg): images read right / misread / refused by
:func:`layercode.decode.scan.scan_decode` (``bits=24, check="none"``, the authors' raw
layout; ``--no-hint`` for an open length), median and 95th-percentile seconds (file reading
excluded), and — unless ``--no-main`` — how many images the main decoder refuses but the scan
reads right, and every image where both answer and disagree.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper"
SETS = {"successful": ("renders/successful", "*.png"), "failed": ("renders/failed", "*.png"),
        "jpeg": ("jpeg", "*.jpg")}


def truth_of(path: Path) -> int:
    return int(path.stem.split("_")[0])


def _votes(res) -> str:
    st = res.stages
    return f"sites {res.profiles} exact {res.exact} agree {st.get('agreement')} margin {st.get('margin')}"


def run_set(files: list[Path], hint: bool, main: bool, verbose: bool) -> dict:
    import numpy as np

    from layercode.decode import decode_image
    from layercode.decode.io import read_photo
    from layercode.decode.scan import scan_decode

    counts = dict(images=len(files), correct=0, misread=0, refused=0, rescued=0, conflicts=[])
    seconds = []
    for f in files:
        photo = read_photo(f)
        stages: dict = {}
        t0 = time.perf_counter()
        res = scan_decode(photo, bits=24 if hint else None, check="none", stages=stages)
        seconds.append(time.perf_counter() - t0)
        truth = truth_of(f)
        if res is None:
            counts["refused"] += 1
            verdict = f"refused ({stages.get('reason', '')})"
        elif res.id == truth:
            counts["correct"] += 1
            verdict = f"ok {_votes(res)}"
        else:
            counts["misread"] += 1
            verdict = f"MISREAD {res.id} {_votes(res)}"
        if main:
            other = decode_image(photo, bits=24 if hint else None, check="none")
            if not other.found and res is not None and res.id == truth:
                counts["rescued"] += 1
            if other.found and res is not None and other.id != res.id:
                counts["conflicts"].append(f"{f.name}: main {other.id} scan {res.id} truth {truth}")
            said = "refused" if not other.found else "ok" if other.id == truth else "MISREAD"
            verdict += f" | main {said}"
        if verbose:
            print(f"  {f.name}: {verdict} {seconds[-1]:.3f} s", flush=True)
    s = np.array(seconds) if seconds else np.zeros(1)
    counts.update(median_s=float(np.median(s)), p95_s=float(np.percentile(s, 95)))
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m layercode.bench_scan", description=__doc__.split("\n")[0])
    parser.add_argument("--sets", default="successful,failed,jpeg", help="comma list of: successful, failed, jpeg")
    parser.add_argument("--limit", type=int, default=None, help="at most this many images per set")
    parser.add_argument("--every", type=int, default=1, help="take every k-th image (by name)")
    parser.add_argument("--part", default="0/1", help="K/N: only images K, K+N, K+2N, … (to run in parallel)")
    parser.add_argument("--data", type=Path, default=DATA, help="the paper data folder")
    parser.add_argument("--no-hint", action="store_true", help="do not give the length (24 bits)")
    parser.add_argument("--no-main", action="store_true", help="do not run the main decoder for comparison")
    parser.add_argument("-v", "--verbose", action="store_true", help="one line per image")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"error: the paper data folder {args.data} is absent", file=sys.stderr)
        return 2
    total = dict(images=0, correct=0, misread=0, refused=0, rescued=0)
    for name in args.sets.split(","):
        if name not in SETS:
            print(f"error: unknown set {name!r}; use {', '.join(SETS)}", file=sys.stderr)
            return 2
        folder, pattern = SETS[name]
        k, n = (int(v) for v in args.part.split("/"))
        files = sorted((args.data / folder).glob(pattern))[:: args.every][: args.limit][k::n]
        st = run_set(files, not args.no_hint, not args.no_main, args.verbose)
        for k in total:
            total[k] += st[k]
        extra = "" if args.no_main else \
            f"  main refused/scan right {st['rescued']}  both answer, differ {len(st['conflicts'])}"
        print(f"{name:>10}: {st['images']:5d} images  right {st['correct']:5d}  misread {st['misread']:4d}  "
              f"refused {st['refused']:5d}  median {st['median_s']:.3f} s  p95 {st['p95_s']:.3f} s{extra}",
              flush=True)
        for line in st["conflicts"]:
            print(f"    conflict {line}")
    n = max(total["images"], 1)
    print(f"{'all':>10}: {total['images']:5d} images  right {total['correct']} "
          f"({100 * total['correct'] / n:.1f} %)  misread {total['misread']} "
          f"({100 * total['misread'] / n:.2f} %)  refused {total['refused']}"
          + ("" if args.no_main else f"  main refused/scan right {total['rescued']}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
