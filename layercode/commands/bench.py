"""`layercode bench`: every benchmark, each printing its figures."""

from __future__ import annotations

import importlib
import time

BENCHMARKS = (
    ("decoding the paper authors' images", "layercode.bench_decode", []),
    ("the authors' renders under imperceptible noise (sigma 1, 10 seeds)", "layercode.bench_decode",
     ["--sets", "successful,failed", "--seeds", "10", "-v"]),
    ("where the authors' renders are lost: the right string in each reader's measurements",
     "layercode.bench_truth", []),
    ("held-out check of the abstention limits on the authors' images", "layercode.bench_calibration", []),
    ("decoding renders of real meshes", "layercode.bench_meshes", []),
    ("large phone-like photos, read whole and at the size the readers need", "layercode.bench_photos", []),
    ("false accepts on striped meshes without our tag", "layercode.bench_untagged", []),
    ("G-code throughput", "layercode.bench_gcode", []),
    ("Ember job builder", "layercode.bench_ember", []),
)


def register(sub) -> None:
    p = sub.add_parser("bench", help="run the benchmarks and print their figures")
    p.add_argument("--only", choices=list(dict.fromkeys(m.split(".")[-1] for _, m, _ in BENCHMARKS)), action="append",
                   help="run only these (repeatable)")
    p.set_defaults(func=run)


def run(args) -> int:
    status = 0
    for title, module_name, argv in BENCHMARKS:
        if args.only and module_name.split(".")[-1] not in args.only:
            continue
        print(f"== {title} ({module_name})", flush=True)
        started = time.perf_counter()
        module = importlib.import_module(module_name)
        status |= module.main(argv) or 0
        print(f"   ({time.perf_counter() - started:.0f} s)", flush=True)
    return status
