"""Throughput and memory of the G-code engine on a large generated G-code.

``python -m layercode.bench_gcode [--mb 200] [--keep DIR]``: slices a 40 mm cylinder with the real
CuraEngine at 0.1 mm and 0.3 mm, repeats its layers with rising Z until the fine file is at least
``--mb`` megabytes (the coarse file follows the same part), plans a tag over the whole height and
times reading (also with move timing, as for PrusaSlicer files, which have no ``;TIME_ELAPSED``),
splice, verify and merge, each in a fresh interpreter: wall and CPU time (other
processes share the machine, so CPU time is the steadier figure) and that process's peak
resident set size (``VmHWM``, else ``resource.getrusage``), which must stay flat, i.e. far below the file size.
A summary line per stage compares them with the targets (``--target`` MB/s of CPU time, the
issue's 20 MB/s wall, flat memory). The files are written to a temporary folder and removed afterwards.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path


def peak_mb() -> float:
    """This process's peak resident set size (MB): VmHWM on Linux (ru_maxrss survives exec)."""
    try:
        with open("/proc/self/status") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _layers(path: Path):
    """(preamble, [layer chunks as line lists], epilogue) of a small real slice."""
    text = path.read_text()
    lines = text.splitlines(True)
    starts = [i for i, line in enumerate(lines) if line.startswith(";LAYER:")]
    last_time = max(i for i, line in enumerate(lines) if line.startswith(";TIME_ELAPSED:"))
    chunks = [lines[a:b] for a, b in zip(starts, starts[1:] + [last_time + 1])]
    return lines[: starts[0]], chunks, lines[last_time + 1:]


def _z_shift(line: str, dz: float) -> str:
    words = line.rstrip("\n").split(" ")
    for i, w in enumerate(words):
        if w.startswith("Z"):
            words[i] = f"Z{float(w[1:]) + dz:.3f}".rstrip("0").rstrip(".")
    return " ".join(words) + "\n"


def generate(source: Path, target: Path, height: float, h: float, first: float) -> int:
    """Write a tall G-code from ``source``: its first layer, then a middle layer repeated with
    rising Z up to ``height`` (E re-based with one G92 per layer), then its end. Returns layers."""
    preamble, chunks, epilogue = _layers(source)
    template = chunks[len(chunks) // 2]
    t_z = first + (len(chunks) // 2) * h
    t_e = None
    for line in chunks[len(chunks) // 2 - 1]:
        if line.startswith("G1") and " E" in line:
            t_e = float(line.split(" E")[1].split()[0])
    count = 1 + int(round((height - first) / h))
    z_lines = [i for i, line in enumerate(template) if " Z" in line]
    times = [float(c[-1][14:]) for c in chunks if c[-1].startswith(";TIME_ELAPSED:")]
    layer_seconds = (times[len(chunks) // 2] - times[len(chunks) // 2 - 1]) if len(times) == len(chunks) else 0.0
    written = 0
    with open(target, "w", newline="\n", buffering=1 << 20) as out:
        for line in preamble:
            out.write(f";LAYER_COUNT:{count}\n" if line.startswith(";LAYER_COUNT:") else line)
        out.writelines(chunks[0])
        elapsed = times[0] if times else 0.0
        for n in range(1, count):
            z = first + n * h
            body = list(template)
            body[0] = f";LAYER:{n}\n"
            for i in z_lines:
                body[i] = _z_shift(template[i], z - t_z)
            if n + 1 == count:  # no Z move above the top
                body = [line for line in body if " Z" not in line]
            elapsed += layer_seconds
            if body[-1].startswith(";TIME_ELAPSED:"):
                body[-1] = f";TIME_ELAPSED:{elapsed:.6f}\n"
            if t_e is not None:
                body.insert(1, f"G92 E{t_e:.5f}\n")
            text = "".join(body)
            out.write(text)
            written += len(text)
        out.writelines(epilogue)
    return count


STAGES = ("read", "read-timed", "splice", "verify", "merge")
ISSUE_TARGET = 20.0   # MB/s, wall clock: the issue's figure for a >= 200 MB G-code
FLAT_MB = 64.0        # "memory stays flat": a stage may grow its process by at most this much


def run_stage(name: str, paths: list) -> dict:
    """One stage in this process; returns seconds (wall, CPU) and the peak RSS."""
    from layercode.gcode import merge_file, open_gcode, splice_files, verify_file
    from layercode.plan import LayerPlan

    rss_before = peak_mb()
    wall, cpu = time.perf_counter(), time.process_time()
    extra = {}
    if name == "read":
        extra["layers"] = sum(1 for _ in open_gcode(paths[0]).layers())
    elif name == "read-timed":  # how files without ;TIME_ELAPSED (PrusaSlicer's) are read
        extra["layers"] = sum(1 for _ in open_gcode(paths[0], timing=True).layers())
    elif name == "splice":
        extra.update(splice_files(paths[0], paths[1], LayerPlan.load(paths[2]), paths[3]).to_dict())
    elif name == "verify":
        result = verify_file(paths[0])
        extra.update(found=result.found, id=result.id, check=result.check)
    elif name == "merge":
        extra.update(merge_file(paths[0], LayerPlan.load(paths[1]), paths[2]).to_dict())
    return {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu, "rss_before": rss_before,
            "rss_peak": peak_mb(), **extra}


def stage(name: str, paths: list, megabytes: float, label: str | None = None) -> dict:
    """Run a stage in a fresh interpreter (so its peak memory is its own) and print its figures."""
    import json
    import subprocess

    done = subprocess.run([sys.executable, "-m", "layercode.bench_gcode", "--stage", name, *map(str, paths)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"stage {name} failed:\n{done.stderr}")
    r = json.loads(done.stdout.strip().splitlines()[-1])
    r.update(label=label or name, mb=megabytes)
    print(f"{name:<10} {megabytes:7.1f} MB: wall {r['wall']:6.2f} s = {megabytes / r['wall']:5.1f} MB/s, "
          f"CPU {r['cpu']:6.2f} s = {megabytes / r['cpu']:5.1f} MB/s; peak RSS {r['rss_peak']:5.1f} MB "
          f"(after imports {r['rss_before']:5.1f} MB)")
    return r


def summary(results: list, target: float, issue_target: float, flat_mb: float) -> bool:
    """Print one line per stage against the targets; True when every stage meets them."""
    print(f"\nsummary: target >= {target:g} MB/s CPU per stage (issue: >= {issue_target:g} MB/s), "
          f"memory flat (peak RSS at most {flat_mb:g} MB above the interpreter after imports)")
    print(f"{'stage':<16} {'input MB':>8} {'wall MB/s':>9} {'CPU MB/s':>9} {'peak RSS MB':>11} {'growth MB':>9}  verdict")
    ok = True
    for r in results:
        wall, cpu = r["mb"] / r["wall"], r["mb"] / r["cpu"]
        growth = r["rss_peak"] - r["rss_before"]
        misses = ([f"CPU < {target:g}"] if cpu < target else []) + \
                 ([f"wall < {issue_target:g}"] if wall < issue_target else []) + \
                 ([f"memory +{growth:.0f} MB"] if growth > flat_mb else [])
        ok = ok and not misses
        print(f"{r['label']:<16} {r['mb']:8.1f} {wall:9.1f} {cpu:9.1f} {r['rss_peak']:11.1f} {growth:9.1f}  "
              f"{'ok' if not misses else 'BELOW TARGET: ' + ', '.join(misses)}")
    return ok


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m layercode.bench_gcode", description=__doc__.split("\n")[0])
    parser.add_argument("--mb", type=float, default=200.0, help="size of the fine G-code (default 200 MB)")
    parser.add_argument("--keep", metavar="DIR", help="keep the generated files in DIR")
    parser.add_argument("--target", type=float, default=30.0, metavar="MBS",
                        help="throughput target per stage, MB/s of CPU time (default 30)")
    parser.add_argument("--stage", choices=STAGES, help=argparse.SUPPRESS)
    parser.add_argument("paths", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.stage:
        import json

        from layercode.gcode import open_gcode  # noqa: F401  (imports counted before the stage)

        print(json.dumps(run_stage(args.stage, args.paths)))
        return 0

    import trimesh

    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan
    from layercode.slicers import slice_mesh

    tmp = Path(args.keep or tempfile.mkdtemp(prefix="layercode-bench-gcode-"))
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        part = trimesh.creation.cylinder(radius=20.0, height=40.0, sections=128)
        settings = {"machine_gcode_flavor": "RepRap (Marlin/Sprinter)", "infill_sparse_density": 20,
                    "adhesion_type": "skirt", "machine_width": 200, "machine_depth": 200, "machine_height": 10000}
        fine_small, coarse_small = tmp / "fine-small.gcode", tmp / "coarse-small.gcode"
        slice_mesh(part, fine_small, layer_height=0.1, first_layer=0.3, machine="fdmprinter", settings=settings)
        slice_mesh(part, coarse_small, layer_height=0.3, first_layer=0.3, machine="fdmprinter", settings=settings)
        per_layer = fine_small.stat().st_size / sum(1 for line in open(fine_small) if line.startswith(";LAYER:"))
        height = round((args.mb * 1e6 / per_layer) * 0.1 / 0.3 + 1) * 0.3 + 0.3
        fine, coarse = tmp / "fine.gcode", tmp / "coarse.gcode"
        started = time.perf_counter()
        n_fine = generate(fine_small, fine, height, 0.1, 0.3)
        if fine.stat().st_size < args.mb * 1e6:  # the repeated layer is smaller than the average one
            height = round(height * args.mb * 1e6 / fine.stat().st_size * 1.01 / 0.3 + 1) * 0.3 + 0.3
            n_fine = generate(fine_small, fine, height, 0.1, 0.3)
        n_coarse = generate(coarse_small, coarse, height, 0.3, 0.3)
        fine_mb, coarse_mb = fine.stat().st_size / 1e6, coarse.stat().st_size / 1e6
        print(f"generated {fine_mb:.1f} MB fine ({n_fine} layers) + {coarse_mb:.1f} MB coarse ({n_coarse} layers), "
              f"a {height:.1f} mm part, in {time.perf_counter() - started:.1f} s")
        plan = make_plan(height, 0xBEEF, PayloadFormat(bits=16, check="crc8"), copies=3,
                         printing=Printing(0.1, 3, 0.3))
        plan_path = tmp / "plan.json"
        plan.save(plan_path)
        print(f"plan: {len(plan.layers)} coding layers, h = {plan.h_mm:.4g} mm, {plan.copies} copies; "
              f"python {sys.version.split()[0]}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
        results = [stage("read", [fine], fine_mb), stage("read-timed", [fine], fine_mb, "read, timed")]
        out = tmp / "spliced.gcode"
        r = stage("splice", [fine, coarse, plan_path, out], fine_mb + coarse_mb)
        results.append(r)
        out_mb = out.stat().st_size / 1e6
        print(f"        wrote {out_mb:.1f} MB, {r['layers']} layers, {r['switches']} switches, "
              f"print time {r['seconds'] / 3600:.1f} h vs fine-only {r['fine_seconds'] / 3600:.1f} h")
        r = stage("verify", [out], out_mb, "verify (spliced)")
        results.append(r)
        print(f"        found={r['found']} id={r['id']:#x} check={r['check']}")
        found = r["found"]
        merged = tmp / "merged.gcode"
        results.append(stage("merge", [fine, plan_path, merged], fine_mb))
        r = stage("verify", [merged], merged.stat().st_size / 1e6, "verify (merged)")
        results.append(r)
        print(f"        found={r['found']} id={r['id']:#x} check={r['check']}")
        found = found and r["found"]
        met = summary(results, args.target, ISSUE_TARGET, FLAT_MB)
        print("all stages meet the targets" if met else "some stages miss the targets")
        if not found:
            print("the tag was NOT found in an output")
            return 1
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
