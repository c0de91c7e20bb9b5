"""Render-time benchmark: ``python -m layercode.render.bench [MESH ...]`` prints seconds per image.

Renders the generated vase and (by default) one real mesh from ../shared/data/meshes with a
3-copy 24-bit plan at 512², 1024² and 2048², from a fixed view. "cold" includes building the Embree
scene and normals for the mesh; "warm" reuses them (the cache of layercode.render.trace), best of 3
wall-clock times, with the CPU time of the process (both threads) beside it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

DEFAULT_REAL = "AngelLM__Thor__stl__Art1Body.ply.gz"
SIZES = (512, 1024, 2048)


def main(argv: list[str] | None = None) -> int:
    from layercode.mesh import height_along, resolve_mesh
    from layercode.payload import PayloadFormat
    from layercode.plan import make_plan
    from layercode.render import render_plan
    from layercode.render import trace

    specs = list(argv if argv is not None else sys.argv[1:])
    repeats = 3
    if not specs:
        specs = ["shape:vase"]
        real = Path(__file__).resolve().parents[3] / "shared" / "data" / "meshes" / DEFAULT_REAL
        if real.is_file():
            specs.append(str(real))
        else:
            print(f"(real mesh {DEFAULT_REAL} absent, vase only)")
    for spec in specs:
        mesh = resolve_mesh(spec)
        plan = make_plan(height_along(mesh, "z"), 1234, PayloadFormat(), copies=3, axis="z")
        print(f"{Path(spec).name}: {len(mesh.faces)} faces, h = {plan.h_mm:.3f} mm")
        for size in SIZES:
            trace._CACHE.clear()
            start = time.perf_counter()
            render_plan(mesh, plan, (30, 15), size)
            cold = time.perf_counter() - start
            warm, cpu = [], []
            for _ in range(repeats):
                start, start_cpu = time.perf_counter(), time.process_time()
                render_plan(mesh, plan, (30, 15), size)
                warm.append(time.perf_counter() - start)
                cpu.append(time.process_time() - start_cpu)
            print(f"  {size:>4}²  cold {cold:6.2f} s   warm best of {repeats} {min(warm):6.2f} s "
                  f"(CPU {min(cpu):5.2f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
