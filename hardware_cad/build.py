"""Build, check and export the plate: ``python -m hardware_cad.build --out build/cad [--set name=value ...]``.

Writes plate.step, plate.stl, plate.dxf, plate-drawing.svg, assembly.step and report.json.
The checks run before anything is written; a plate that fails one is refused with a
LayerCodeError and no file is written.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from layercode.errors import LayerCodeError

OUTPUTS = ("plate.step", "plate.stl", "plate.dxf", "plate-drawing.svg", "assembly.step", "report.json")


def analyse(p, tp=None, hp=None):
    """Build the plate and assembly, run every check; return (plate, parts, report) or raise LayerCodeError."""
    from hardware_cad import checks
    from hardware_cad.assembly import make_parts
    from hardware_cad.bending import bending_report
    from hardware_cad.params import HubParams, TrayParams, validate
    from hardware_cad.plate import make_plate, seat_points
    from hardware_cad.trays import footprint_reach

    tp = tp or TrayParams()
    hp = hp or HubParams()
    validate(p)
    plate = make_plate(p)
    summary = checks.solid_summary(plate)
    mesh = checks.mesh_of(plate)
    levels = [p.thickness / 2] + ([p.flag_depth / 2] if sum(p.flag_counts) else [])
    wall = checks.min_wall(mesh, levels)
    corners = checks.inside_corners(plate)
    bad_corners = checks.corner_violations(plate, p.tool_radius, [p.bolt_hole_diameter])
    parts = make_parts(p, tp, hp, plate=plate)
    shared = checks.interference(parts)
    seats = {k: checks.seat_heights(plate, seat_points(p, k)) for k in (0, 1)}
    bending = bending_report(p, tp, plate_volume=summary["volume"])
    report = {
        "parameters": dataclasses.asdict(p), "trays": dataclasses.asdict(tp), "hub": dataclasses.asdict(hp),
        "solid": summary, "min_wall": wall, "interference_mm3": shared,
        "inside_radii": sorted({round(c["radius"], 3) for c in corners if not c["full_circle"]}),
        "corner_violations": bad_corners, "seat_heights": seats, "bending": bending,
        "tray_reach": footprint_reach(p, tp),
    }
    problems = []
    if not (summary["valid"] and summary["bodies"] == 1 and summary["watertight"]):
        problems.append(f"the solid is not one valid watertight body ({summary})")
    if bad_corners:
        problems.append(f"{len(bad_corners)} inside corners are tighter than the tool radius {p.tool_radius:g} mm")
    if wall["wall"] < p.min_wall - 0.01:
        problems.append(f"a wall is {wall['wall']:.2f} mm thin near {wall['between']} (min_wall {p.min_wall:g} mm)")
    clashes = {k: v for k, v in shared.items() if v > 1e-3}
    if clashes:
        problems.append(f"parts interfere: {clashes}")
    if report["tray_reach"] > p.radius + 1e-6:
        problems.append(f"the trays overhang the rim (reach {report['tray_reach']:.2f} mm > {p.radius:g} mm)")
    heights = [z for zs in seats.values() for z in zs]
    if max(heights) - min(heights) > 1e-6:
        problems.append(f"the tray seats are not coplanar: heights {heights}")
    if not bending["within_limit"] or bending["seat_height_difference_mm"] > p.deflection_limit:
        problems.append(f"the plate deflects {bending['deflection_tray0_mm'] * 1000:.1f} µm under load "
                        f"(limit {p.deflection_limit * 1000:.0f} µm)")
    if problems:
        raise LayerCodeError("plate refused: " + "; ".join(problems),
                             "change the parameters named above (thicker plate, stiffer material, smaller features)")
    return plate, parts, report


def build(out_dir, p=None, tp=None, hp=None) -> dict:
    """Check the plate and write all outputs into ``out_dir``; return the report."""
    from hardware_cad.assembly import make_assembly
    from hardware_cad.drawing import drawing_svg
    from hardware_cad.exports import export_assembly_step, export_dxf, export_step, export_stl
    from hardware_cad.params import PlateParams
    from hardware_cad.plate import operations

    p = p or PlateParams()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise LayerCodeError(f"--out {out} is a file, not a folder", "give a folder (it is created if missing)")
    plate, parts, report = analyse(p, tp, hp)
    ops = operations(p)
    facts = {"inside_radii": report["inside_radii"], "min_wall": report["min_wall"]["wall"],
             "mass_kg": report["bending"]["plate_mass_kg"], "deflection_mm": report["bending"]["deflection_tray0_mm"]}
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LayerCodeError(f"cannot create the folder {out}: {exc.strerror}", "give another --out folder") from None
    staging = Path(tempfile.mkdtemp(prefix=".cad-build.", dir=out))
    try:
        export_step(plate, staging / "plate.step")
        export_stl(plate, staging / "plate.stl")
        export_dxf(ops, staging / "plate.dxf")
        (staging / "plate-drawing.svg").write_text(drawing_svg(p, ops, facts), encoding="utf-8")
        export_assembly_step(make_assembly(parts), staging / "assembly.step")
        (staging / "report.json").write_text(json.dumps(report, indent=1, default=str) + "\n", encoding="utf-8")
        for name in OUTPUTS:
            os.replace(staging / name, out / name)
    finally:
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(staging)
    return report


def parse_setting(text: str) -> tuple[str, object]:
    """``name=value`` for a PlateParams field, the value converted to the field's type."""
    from hardware_cad.params import PlateParams

    if "=" not in text:
        raise LayerCodeError(f"--set expects name=value, got {text!r}", "e.g. --set window_width=80")
    name, value = text.split("=", 1)
    defaults = {f.name: getattr(PlateParams(), f.name) for f in dataclasses.fields(PlateParams)}
    if name not in defaults:
        raise LayerCodeError(f"unknown plate parameter {name!r}", f"choose one of: {', '.join(defaults)}")
    current = defaults[name]
    try:
        if isinstance(current, bool):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return name, value.lower() in ("true", "1")
        if isinstance(current, tuple):
            return name, tuple(int(v) for v in value.split(","))
        if isinstance(current, int):
            return name, int(value)
        if isinstance(current, str):
            return name, value
        return name, float(value)
    except ValueError:
        raise LayerCodeError(f"parameter {name} cannot be {value!r}", f"give a value like {current!r}") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hardware_cad.build", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/cad", help="output folder (default build/cad)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override a plate parameter (repeatable), e.g. --set thickness=6")
    args = parser.parse_args(argv)
    try:
        from hardware_cad.params import PlateParams

        p = PlateParams(**dict(parse_setting(s) for s in args.set))
        report = build(args.out, p)
    except LayerCodeError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        if exc.hint:
            print(f"hint: {exc.hint}", file=sys.stderr)
        return 2
    b = report["bending"]
    print(f"wrote {', '.join(OUTPUTS)} to {args.out}")
    print(f"plate mass {b['plate_mass_kg'] * 1000:.0f} g, deflection {b['deflection_tray0_mm'] * 1000:.1f} µm "
          f"(limit {b['deflection_limit_mm'] * 1000:.0f} µm), thinnest wall {report['min_wall']['wall']:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
