"""`layercode plan MESH --id N …`: print the coding layers for a mesh."""

from __future__ import annotations

from layercode.commands.common import add_layout_args, add_payload_args, check_layout_args, plan_from_args


def register(sub) -> None:
    p = sub.add_parser("plan", help="print the coding layers of a tag for a mesh",
                       description="Plan the coding layers of a LayerCode tag along a mesh's print axis.")
    p.add_argument("mesh", metavar="MESH", help="mesh file (STL, OBJ, PLY, 3MF, .ply.gz) or shape:NAME")
    add_payload_args(p)
    add_layout_args(p)
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.add_argument("-o", "--output", metavar="PLAN.json", help="also write the plan JSON here")
    p.set_defaults(func=run)


def run(args) -> int:
    from layercode.atomic import check_not_input, check_writable
    from layercode.mesh import SHAPE_PREFIX, extent_along, resolve_mesh

    check_layout_args(args)
    if args.output:
        check_writable(args.output)
        check_not_input(args.output, None if str(args.mesh).startswith(SHAPE_PREFIX) else args.mesh)
    mesh = resolve_mesh(args.mesh)
    low, high = extent_along(mesh, args.axis)
    plan = plan_from_args(args, high - low)
    if args.output:
        plan.save(args.output)
    if args.json:
        print(plan.to_json())
        return 0
    print(format_plan(plan))
    return 0


def format_plan(plan) -> str:
    lines = [
        f"part height {plan.height_mm:.3f} mm along {plan.axis}; h = {plan.h_mm:.4g} mm, M = {plan.M:g}, "
        f"N = {plan.N:g}; {plan.copies} cop{'y' if plan.copies == 1 else 'ies'} of {len(plan.code_bits)} bits "
        f"(ID {plan.payload['id']}, {plan.payload['bits']} ID bits, check {plan.payload['check']}, "
        f"{plan.payload['ecc_symbols']} RS symbols)",
        f"code bits: {plan.code_bits}",
        f"{'#':>4} {'start':>9} {'end':>9} {'units':>6}  colour  role",
    ]
    for i, layer in enumerate(plan.layers):
        lines.append(f"{i:>4} {layer.start:>9.3f} {layer.end:>9.3f} {layer.units:>6.2f}  {layer.color:<6}  {layer.role}")
    return "\n".join(lines)
