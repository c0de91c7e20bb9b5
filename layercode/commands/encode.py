"""`layercode encode MESH --id N --method …`: the fabrication output of a tag.

- ``--method layer-height --slicer prusa -o part.3mf``: the oriented mesh with the plan as a
  PrusaSlicer variable layer-height profile (black fine h0, white coarse h1 = k·h0).
- ``--method layer-height --slicer cura -o plan.json``: the plan with its printing heights, for the
  Cura plugin and ``layercode gcode splice``.
- ``--method two-color -o part.3mf``: black and white bodies on extruders 1 and 2.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from layercode.commands.common import add_layout_args, add_payload_args, check_layout_args, plan_from_args
from layercode.atomic import check_not_input, check_writable
from layercode.errors import LayerCodeError

METHODS = ("layer-height", "two-color")
SLICERS = ("prusa", "cura")
THICK_LAYER = 0.32  # mm, 80 % of the common 0.4 mm nozzle


def register(sub) -> None:
    p = sub.add_parser(
        "encode", help="write a tagged part for a slicer (3MF) or a printing plan (JSON)",
        description="Embed a LayerCode tag in a mesh: a PrusaSlicer 3MF with a variable layer-height "
                    "profile, a plan JSON for Cura, or a two-colour 3MF (black on extruder 1, white on 2).")
    p.add_argument("mesh", metavar="MESH", help="mesh file (STL, OBJ, PLY, 3MF, .ply.gz) or shape:NAME")
    add_payload_args(p)
    add_layout_args(p)
    p.add_argument("--method", choices=METHODS, default="layer-height",
                   help="layer-height: fine/coarse layers (default); two-color: two extruders")
    p.add_argument("--slicer", choices=SLICERS, default=None,
                   help="layer-height output: prusa = 3MF with a layer-height profile (default), "
                        "cura = plan JSON for the Cura plugin / gcode splice")
    p.add_argument("--h0", type=float, default=0.1, metavar="MM",
                   help="fine printing layer height of black coding layers (default 0.1)")
    p.add_argument("--k", type=int, default=3, metavar="K",
                   help="coarse layer height h1 = K·h0 for white coding layers, K ≥ 2 (default 3)")
    p.add_argument("--first-layer", type=float, default=None, metavar="MM",
                   help="first printing layer height (layer-height: default h1; two-color: default "
                        "--layer-height)")
    p.add_argument("--layer-height", type=float, default=None, metavar="MM",
                   help="two-color only: put coding-layer boundaries on this printing layer grid")
    p.add_argument("--save-plan", metavar="PLAN.json", help="also write the plan JSON here")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="part.3mf, or plan.json with --slicer cura")
    p.set_defaults(func=run)


def check_output(args) -> None:
    if args.method == "two-color" and args.slicer == "cura":
        raise LayerCodeError("--method two-color writes a PrusaSlicer-style 3MF; --slicer cura is for "
                             "--method layer-height", "drop --slicer cura, or use --method layer-height")
    args.slicer = args.slicer or "prusa"
    suffix = Path(args.output).suffix.lower()
    wants_3mf = args.method == "two-color" or args.slicer == "prusa"
    if wants_3mf and suffix != ".3mf":
        raise LayerCodeError(f"output {args.output} must end in .3mf for this method",
                             "name the output part.3mf")
    if not wants_3mf and suffix == ".3mf":
        raise LayerCodeError("--slicer cura writes a plan JSON, not a 3MF",
                             "name the output plan.json (the Cura plugin and `layercode gcode splice` read it)")
    if args.save_plan and Path(args.save_plan).resolve() == Path(args.output).resolve():
        raise LayerCodeError("--save-plan and -o name the same file", "choose two different paths")
    for path in filter(None, (args.output, args.save_plan)):
        if Path(path).resolve() == Path(args.mesh).resolve():
            raise LayerCodeError(f"output {path} is the input mesh", "choose another output path; "
                                 "inputs are never overwritten")
        check_not_input(path, None if str(args.mesh).startswith("shape:") else args.mesh)
        check_writable(path)


def printing_from_args(args):
    """The layer-height method's Printing(h0, k, first layer), checked."""
    from layercode.plan import Printing

    if not 0 < args.h0 < math.inf:
        raise LayerCodeError(f"--h0 must be a positive number of mm (got {args.h0})", "e.g. --h0 0.1")
    if args.k < 2:
        raise LayerCodeError(f"--k must be a whole number ≥ 2 (got {args.k})",
                             "white layers are k times as thick as black ones; e.g. --k 3")
    first = args.first_layer if args.first_layer is not None else args.h0 * args.k
    if not 0 < first < math.inf:
        raise LayerCodeError(f"--first-layer must be a positive number of mm (got {first})", "e.g. --first-layer 0.3")
    for name, value in (("M", args.M), ("N", args.N)):
        if abs(value - round(value)) > 1e-9:
            raise LayerCodeError(f"-{name} {value:g} is not a whole number",
                                 "the layer-height method needs whole-number M and N (layers on both "
                                 "printing grids); e.g. -M 2 -N 4")
    if max(first, args.h0 * args.k) > THICK_LAYER:
        print(f"note: layers of {max(first, args.h0 * args.k):g} mm are thick for a 0.4 mm nozzle; PrusaSlicer "
              "refuses a first layer thicker than the nozzle (set --first-layer)", file=sys.stderr)
    return Printing(h0=args.h0, k=args.k, first_layer=first)


def two_color_plan(args, height: float):
    """Two-colour plan; with --layer-height, boundaries on the grid first layer + n·layer height."""
    import dataclasses

    from layercode.plan import Printing

    if args.layer_height is None:
        if args.first_layer is not None:
            raise LayerCodeError("--first-layer needs --layer-height with --method two-color")
        return plan_from_args(args, height)
    if not 0 < args.layer_height < math.inf:
        raise LayerCodeError(f"--layer-height must be a positive number of mm (got {args.layer_height})",
                             "e.g. --layer-height 0.2")
    first = args.first_layer if args.first_layer is not None else args.layer_height
    if not 0 < first < math.inf:
        raise LayerCodeError(f"--first-layer must be a positive number of mm (got {first})", "e.g. --first-layer 0.3")
    if args.h is not None and abs(args.h / args.layer_height - round(args.h / args.layer_height)) > 1e-6:
        raise LayerCodeError(f"--h {args.h:g} is not a multiple of --layer-height {args.layer_height:g}",
                             f"try --h {max(1, round(args.h / args.layer_height)) * args.layer_height:g}, "
                             "or drop --layer-height")
    # make_plan snaps h to multiples of h1 = k·h0 anchored at the first layer: k = 2 with
    # h0 = layer/2 gives the grid first + n·layer; the two-colour plan carries no printing heights.
    grid = Printing(h0=args.layer_height / 2, k=2, first_layer=first)
    plan = plan_from_args(args, height, printing=grid)
    return dataclasses.replace(plan, printing=None)


def run(args) -> int:
    from layercode.mesh import extent_along, orient_for_print, resolve_mesh

    check_output(args)
    check_layout_args(args)
    if args.method == "layer-height" and args.layer_height is not None:
        raise LayerCodeError("--layer-height is for --method two-color",
                             "the layer-height method uses --h0, --k and --first-layer")
    printing = printing_from_args(args) if args.method == "layer-height" else None
    mesh = resolve_mesh(args.mesh)
    low, high = extent_along(mesh, args.axis)
    height = float(high - low)
    if args.method == "layer-height":
        plan = plan_from_args(args, height, printing=printing)
    else:
        plan = two_color_plan(args, height)
    name = Path(str(args.mesh).split(":")[-1]).name.split(".")[0] or "layercode"

    if args.method == "layer-height" and args.slicer == "cura":
        plan.save(args.output)
    elif args.method == "layer-height":
        from layercode.fabricate.prusa3mf import write_prusa_3mf

        write_prusa_3mf(args.output, orient_for_print(mesh, args.axis), plan, name=name)
    else:
        from layercode.fabricate.two_color import split_two_color, write_two_color_3mf

        bodies = split_two_color(orient_for_print(mesh, args.axis), plan)
        write_two_color_3mf(args.output, bodies, name=name, layer_height=args.layer_height,
                            first_layer=args.first_layer or args.layer_height)
    if args.save_plan:
        plan.save(args.save_plan)
    print(summary(plan, args))
    return 0


def summary(plan, args) -> str:
    text = (f"wrote {args.output}: ID {plan.payload['id']}, {len(plan.code_bits)} code bits, "
            f"{plan.copies} cop{'y' if plan.copies == 1 else 'ies'}, h = {plan.h_mm:.4g} mm, "
            f"{len(plan.layers)} coding layers over {plan.height_mm:.3f} mm along {plan.axis}")
    if plan.printing:
        p = plan.printing
        text += (f"; print with first layer {p.first_layer:g} mm, black {p.h0:g} mm, white {p.h1:g} mm"
                 f" (e.g. prusa-slicer --export-gcode --first-layer-height {p.first_layer:g} "
                 f"--layer-height {p.h0:g} --max-layer-height {max(p.h1, p.first_layer):g})"
                 if args.slicer == "prusa" else
                 f"; Cura: first layer {p.first_layer:g} mm, black {p.h0:g} mm, white {p.h1:g} mm")
    elif args.method == "two-color":
        text += "; black on extruder 1, white on extruder 2"
    return text
