"""`layercode ember build|inspect` and the printer link commands."""

from __future__ import annotations

import json

from layercode.commands.common import add_payload_args, check_layout_args, payload_format_from_args
from layercode.errors import LayerCodeError


def register(sub) -> None:
    ember = sub.add_parser("ember", help="Autodesk Ember: NIR print jobs with a tray schedule, printer link",
                           description="Print jobs for an Ember with the two-tray plate and our firmware patch.")
    esub = ember.add_subparsers(dest="ember_command", metavar="SUBCOMMAND")
    ember.set_defaults(func=_no_subcommand, _parser=ember)

    build = esub.add_parser("build", help="slice a mesh into an Ember print job with a TrayIndex schedule")
    build.add_argument("mesh", metavar="MESH", help="mesh file or shape:NAME")
    add_payload_args(build)
    group = build.add_mutually_exclusive_group()
    group.add_argument("--h", type=float, default=None, metavar="MM", help="baseline coding-layer thickness")
    group.add_argument("--copies", type=int, default=None, metavar="K", help="copies of the tag (default 3, 2 or 1)")
    build.add_argument("--axis", choices=("x", "y", "z"), default="z", help="print direction (default z)")
    build.add_argument("-M", type=float, default=2.0, help="thickness ratio of a bit 1 (default 2)")
    build.add_argument("-N", type=float, default=4.0, help="marker thickness in units of h (default 4)")
    build.add_argument("--layer-um", type=int, choices=(25, 50, 100), default=50, help="printing layer (default 50)")
    build.add_argument("--stock-firmware", action="store_true",
                       help="leave out every setting the unpatched firmware would refuse")
    build.add_argument("--mirror", action="store_true", help="mirror the slice images in X")
    build.add_argument("--job-name", default=None, help="JobName setting (default: the mesh file name)")
    build.add_argument("--plan", metavar="PLAN.json", default=None, help="also write the layer plan here")
    build.add_argument("-o", "--output", required=True, metavar="JOB.tar.gz")
    build.set_defaults(func=run_build)

    insp = esub.add_parser("inspect", help="check a job the way the firmware will; print the tray schedule")
    insp.add_argument("job", metavar="JOB.tar.gz")
    insp.add_argument("--stock-firmware", action="store_true", help="check against the unpatched firmware")
    insp.add_argument("--json", action="store_true")
    insp.set_defaults(func=run_inspect)

    try:
        from layercode.commands.ember_link import register_link_commands
    except ImportError:
        return
    register_link_commands(esub)


def _no_subcommand(args) -> int:
    args._parser.print_help()
    return 2


def check_build_outputs(args) -> None:
    """-o must be a new .tar.gz, --plan another file; neither may be the input mesh."""
    from pathlib import Path

    from layercode.atomic import check_not_input, check_writable

    if not str(args.output).lower().endswith(".tar.gz") or Path(args.output).name.lower() == ".tar.gz":
        raise LayerCodeError(f"output {args.output} must end in .tar.gz (the Ember's print-job format)",
                             "name the output JOB.tar.gz")
    if args.plan and Path(args.plan).resolve() == Path(args.output).resolve():
        raise LayerCodeError("--plan and -o name the same file", "choose two different paths")
    mesh = None if str(args.mesh).startswith("shape:") else args.mesh
    for path in filter(None, (args.output, args.plan)):
        check_writable(path)
        check_not_input(path, mesh)


def run_build(args) -> int:
    from pathlib import Path

    from layercode.ember.job import build_job, ember_plan
    from layercode.mesh import height_along, orient_for_print, resolve_mesh

    check_build_outputs(args)
    check_layout_args(args)
    mesh = resolve_mesh(args.mesh)
    oriented = orient_for_print(mesh, args.axis)
    plan = ember_plan(height_along(mesh, args.axis), args.id, payload_format_from_args(args), args.layer_um,
                      h=args.h, copies=args.copies, M=args.M, N=args.N, axis=args.axis)
    name = args.job_name or Path(str(args.mesh).replace("shape:", "")).name.split(".")[0]
    summary = build_job(oriented, plan, args.output, args.layer_um, stock_firmware=args.stock_firmware,
                        job_name=name, mirror=args.mirror)
    if args.plan:
        plan.save(args.plan)
    print(f"wrote {args.output}: {summary.layers} layers of {args.layer_um} µm, {plan.copies} copies of "
          f"{len(plan.code_bits)} bits at h = {plan.h_mm:.3g} mm; {summary.swaps} tray swaps "
          f"(≈ {summary.swap_seconds / 60:.1f} min); built in {summary.seconds:.1f} s")
    if args.stock_firmware:
        print("note: stock firmware ignores TrayIndex; the patched firmware swaps trays (see ember_firmware_patch/)")
    return 0


def run_inspect(args) -> int:
    from layercode.ember.inspect import format_report, inspect_job

    report = inspect_job(args.job, patched=not args.stock_firmware)
    if args.json:
        print(json.dumps({"ok": report.ok, "layers": report.layers, "layer_um": report.layer_um,
                          "swaps": report.swaps, "swap_seconds": round(report.swap_seconds, 1),
                          "trays": report.trays, "errors": report.errors, "warnings": report.warnings}))
    else:
        print(format_report(report))
    return 0 if report.ok else 2
