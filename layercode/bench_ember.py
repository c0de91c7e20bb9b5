"""Benchmark: build an Ember job of 2,680 layers (134 mm at 50 µm; target under 30 s)."""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def run(height_mm: float = 134.0, layer_um: int = 50) -> dict:
    import manifold3d
    import trimesh

    from layercode.ember.inspect import inspect_job
    from layercode.ember.job import build_job, ember_plan
    from layercode.payload import PayloadFormat

    # A holed, twisted column that fills much of the build area: 134 mm tall.
    outer = manifold3d.Manifold.cylinder(height_mm, 18.0, 14.0, 96)
    hole = manifold3d.Manifold.cylinder(height_mm + 2, 6.0, 6.0, 48).translate((0, 0, -1))
    solid = (outer - hole).to_mesh()
    mesh = trimesh.Trimesh(solid.vert_properties[:, :3], solid.tri_verts)
    plan = ember_plan(height_mm, 4021, PayloadFormat(bits=12, check="crc8"), layer_um)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "job.tar.gz"
        started = time.perf_counter()
        summary = build_job(mesh, plan, out, layer_um)
        build_s = time.perf_counter() - started
        started = time.perf_counter()
        report = inspect_job(out)
        inspect_s = time.perf_counter() - started
        size = out.stat().st_size
    return {"layers": summary.layers, "build_s": build_s, "inspect_s": inspect_s, "swaps": summary.swaps,
            "job_mb": size / 1e6, "ok": report.ok}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--height", type=float, default=134.0)
    args = parser.parse_args(argv)
    r = run(args.height)
    print(f"ember job: {r['layers']} layers built in {r['build_s']:.1f} s (target < 30 s), "
          f"inspected in {r['inspect_s']:.1f} s; {r['swaps']} swaps; {r['job_mb']:.1f} MB; inspect ok = {r['ok']}")
    return 0 if r["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
