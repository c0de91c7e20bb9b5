"""`layercode gcode splice|merge|verify`: layer-height tags in G-code (standard library only)."""

from __future__ import annotations

import json
import math
import os

from layercode.commands.common import add_payload_args
from layercode.errors import LayerCodeError


def register(sub) -> None:
    p = sub.add_parser("gcode", help="splice, merge and verify layer-height tags in G-code",
                       description="Build and check LayerCode layer-height tags in Cura / PrusaSlicer G-code.")
    gsub = p.add_subparsers(dest="gcode_command", metavar="ACTION")
    p.set_defaults(func=_no_action, _parser=p)

    s = gsub.add_parser("splice", help="fine layers from one slice, coarse from another, along a plan",
                        description="Write one G-code whose black coding layers come from the fine slice (h0) "
                                    "and white ones from the coarse slice (h1 = k·h0).")
    s.add_argument("--fine", required=True, metavar="F.gcode", help="slice at the fine layer height h0")
    s.add_argument("--coarse", required=True, metavar="C.gcode", help="slice at the coarse layer height h1")
    s.add_argument("--plan", required=True, metavar="plan.json", help="layer plan with printing heights")
    s.add_argument("-o", "--output", required=True, metavar="OUT.gcode")
    s.add_argument("--z-offset", type=float, default=0.0, metavar="MM",
                   help="G-code Z of the part's bottom (default 0: mesh sliced standing on the bed)")
    s.add_argument("--json", action="store_true", help="print the report as JSON")
    s.set_defaults(func=run_splice)

    m = gsub.add_parser("merge", help="build the coarse layers from the fine slice alone",
                        description="Rebuild every white coding layer from the fine slice: k fine layers become "
                                    "one coarse layer (the middle one's toolpath, k× extrusion).")
    m.add_argument("input", metavar="IN.gcode", help="slice at the fine layer height h0")
    m.add_argument("--plan", required=True, metavar="plan.json")
    m.add_argument("-o", "--output", required=True, metavar="OUT.gcode")
    m.add_argument("--max-flow", type=float, default=None, metavar="MM3S",
                   help="volumetric flow limit of the hot end in mm³/s (default 12)")
    m.add_argument("--filament-diameter", type=float, default=None, metavar="MM",
                   help="for non-volumetric E when the G-code does not say it (default 1.75)")
    m.add_argument("--z-offset", type=float, default=0.0, metavar="MM")
    m.add_argument("--json", action="store_true", help="print the report as JSON")
    m.set_defaults(func=run_merge)

    v = gsub.add_parser("verify", help="decode the tag a G-code will print",
                        description="Read the printed layer heights back, rebuild the coding layers and decode "
                                    "the tag. Exit 1 when no tag is found.")
    v.add_argument("file", metavar="FILE.gcode")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    add_payload_args(v, with_id=False)
    v.add_argument("-M", type=float, default=2.0, help="thickness ratio of a bit 1 (default 2)")
    v.add_argument("-N", type=float, default=4.0, help="marker thickness in units of h (default 4)")
    v.set_defaults(func=run_verify)


def _no_action(args) -> int:
    args._parser.print_help()
    return 2


def _report_text(report, what: str) -> str:
    change = report.seconds / report.fine_seconds - 1.0 if report.fine_seconds else 0.0
    return (f"{what}: {report.layers} layers ({report.fine_layers} fine, {report.coarse_layers} coarse), "
            f"{report.switches} switches, top at {report.max_z:.3f} mm\n"
            f"print time about {_duration(report.seconds)} ({change * 100:+.1f} % vs the fine-only slice, "
            f"{_duration(report.fine_seconds)})")


def _duration(seconds: float) -> str:
    minutes, s = divmod(int(round(seconds)), 60)
    h, m = divmod(minutes, 60)
    return f"{h}h {m:02d}m {s:02d}s" if h else f"{m}m {s:02d}s"


def _check_number(value, name: str, positive: bool = True) -> None:
    if value is None:
        return
    if not math.isfinite(value) or (positive and value <= 0):
        raise LayerCodeError(f"{name} must be a {'positive ' if positive else ''}finite number (got {value})")


def _check_input_file(path: str) -> None:
    if os.path.isdir(path):
        raise LayerCodeError(f"{path} is a folder, not a G-code file", "give the path of a .gcode file")


def run_splice(args) -> int:
    from layercode.atomic import check_not_input
    from layercode.gcode.splice import splice_files

    _check_number(args.z_offset, "--z-offset", positive=False)
    for path in (args.fine, args.coarse, args.plan):
        _check_input_file(path)
    check_not_input(args.output, args.fine, args.coarse, args.plan)
    report = splice_files(args.fine, args.coarse, args.plan, args.output, z_offset=args.z_offset)
    print(json.dumps(report.to_dict()) if args.json else _report_text(report, f"wrote {args.output}"))
    return 0


def run_merge(args) -> int:
    from layercode.atomic import check_not_input
    from layercode.gcode.merge import DEFAULT_MAX_FLOW, merge_file

    _check_number(args.z_offset, "--z-offset", positive=False)
    _check_number(args.max_flow, "--max-flow")
    _check_number(args.filament_diameter, "--filament-diameter")
    for path in (args.input, args.plan):
        _check_input_file(path)
    check_not_input(args.output, args.input, args.plan)
    flow = args.max_flow if args.max_flow is not None else DEFAULT_MAX_FLOW
    report = merge_file(args.input, args.plan, args.output, z_offset=args.z_offset, max_flow=flow,
                        filament_diameter=args.filament_diameter)
    print(json.dumps(report.to_dict()) if args.json else _report_text(report, f"wrote {args.output}"))
    return 0


def verify_format(args):
    """None (find the length), "raw" (any length, no check) or a PayloadFormat."""
    from layercode.commands.common import payload_format_from_args

    if args.raw and args.bits is None:
        if args.check not in (None, "none") or args.ecc:
            raise LayerCodeError("--raw carries no check bits", "drop --check/--ecc, or drop --raw")
        return "raw"
    if args.bits is None and args.check is None and not args.ecc and not args.raw:
        return None
    if args.bits is None:
        raise LayerCodeError("give --bits with --check/--ecc", "or leave all out to find the format")
    return payload_format_from_args(args)


def run_verify(args) -> int:
    from layercode.gcode.verify import verify_file

    _check_input_file(args.file)
    _check_number(args.M, "-M")
    _check_number(args.N, "-N")
    result = verify_file(args.file, verify_format(args), args.M, args.N)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0 if result.found else 1
    lay = result.layers
    print(f"{args.file}: {lay['total']} layers ({lay['fine']} at {lay['fine_h_mm']} mm, {lay['coarse']} at "
          f"{lay['coarse_h_mm']} mm), first layer {lay['first_layer_mm']} mm, top {lay['height_mm']} mm")
    if result.time_s is not None and result.fine_time_s:
        source = "noted in the header" if result.fine_time_source == "noted" else "estimated"
        print(f"print time {_duration(result.time_s)}; fine-only slice {_duration(result.fine_time_s)} ({source}); "
              f"change {result.time_change * 100:+.1f} %")
    if result.coding_layers:
        print(f"{len(result.coding_layers)} coding layers, h = {result.h:.4g} mm: "
              + " ".join(f"{t:g}{'f' if k == 'fine' else 'c'}" for t, k in result.coding_layers))
    for n, copy in enumerate(result.copies):
        print(f"copy {n + 1}: bits {copy.get('bits')} → ID {copy.get('id')} (check {copy.get('check')})")
    if result.found:
        print(f"tag found: ID {result.id} ({len(result.bits)} bits, check {result.check})")
        return 0
    print(f"no tag found: {result.reason}")
    return 1
