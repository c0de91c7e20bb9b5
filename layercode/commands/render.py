"""`layercode render MESH --id N --view AZ,EL -o photo.png`: a synthetic photo of a tagged part."""

from __future__ import annotations

import argparse
import math

from layercode.commands.common import add_layout_args, add_payload_args, check_layout_args, plan_from_args
from layercode.errors import LayerCodeError
from layercode.shapes import SHAPES

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def register(sub) -> None:
    shapes = "; ".join(f"{name}: {entry[1]}" for name, entry in SHAPES.items())
    p = sub.add_parser(
        "render", help="render a synthetic photo of a tagged part (PNG)",
        description="Render a photo of MESH as printed in two colours with a LayerCode tag along its "
                    "print axis (Embree ray casting, shadows, highlights, anti-aliasing).",
        epilog=f"Generated shapes (MESH = shape:NAME): {shapes}.",
    )
    p.add_argument("mesh", metavar="MESH", help="mesh file (STL, OBJ, PLY, OFF, 3MF, .ply.gz) or shape:NAME")
    p.add_argument("--id", type=int, default=None, metavar="N", help="the integer ID to embed")
    p.add_argument("--plan", metavar="PLAN.json", help="render this saved plan instead of planning --id")
    add_payload_args(p, with_id=False)
    add_layout_args(p)
    p.add_argument("--view", type=_view, default=(30.0, 15.0), metavar="AZIMUTH,ELEVATION",
                   help="view direction in degrees about the print axis; elevation 0 looks across the "
                        "layers, 90 down the axis (default 30,15)")
    p.add_argument("--size", type=_size, default=(1024, 1024), metavar="PX|WxH", help="image size (default 1024)")
    p.add_argument("--fov", type=float, default=30.0, metavar="DEG", help="vertical field of view (default 30)")
    p.add_argument("--background", default="transparent", metavar="transparent|#rrggbb",
                   help="transparent (alpha) or a colour (default transparent)")
    p.add_argument("--colors", default=None, metavar="#BLACK,#WHITE",
                   help="sRGB colours of the black and white coding layers (default grey-blue, pinkish red)")
    p.add_argument("--noise", type=float, default=0.0, metavar="S", help="sensor noise sigma in 8-bit levels")
    p.add_argument("--blur", type=float, default=0.0, metavar="S", help="Gaussian blur sigma in pixels")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of anti-aliasing jitter and noise")
    p.add_argument("--antialias", type=int, default=3, metavar="N",
                   help="N×N jittered rays at edge pixels, 1 = off (default 3)")
    p.add_argument("-o", "--output", required=True, metavar="PHOTO.png", help="output image (.png or .jpg)")
    p.set_defaults(func=run)


def _view(text: str) -> tuple[float, float]:
    try:
        azimuth, elevation = (float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected AZIMUTH,ELEVATION in degrees, e.g. 30,15 (got {text!r})") from None
    if not math.isfinite(azimuth) or not -90.0 <= elevation <= 90.0:
        raise argparse.ArgumentTypeError(f"give finite degrees, elevation within -90..90 (got {text!r})")
    return azimuth, elevation


def _size(text: str) -> tuple[int, int]:
    try:
        parts = [int(part) for part in text.lower().split("x")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected PX or WIDTHxHEIGHT (got {text!r})") from None
    if len(parts) == 1:
        parts *= 2
    if len(parts) != 2 or not all(1 <= p <= 16384 for p in parts):
        raise argparse.ArgumentTypeError(f"size must be 1–16384 px per side (got {text!r})")
    return parts[0], parts[1]


def run(args) -> int:
    from pathlib import Path

    import cv2

    from layercode.atomic import check_not_input, check_writable, write_bytes
    from layercode.mesh import SHAPE_PREFIX, extent_along, resolve_mesh
    from layercode.plan import LayerPlan
    from layercode.render import check_render_options, parse_color, render_plan

    output = Path(args.output)
    if output.suffix.lower() not in IMAGE_SUFFIXES:
        raise LayerCodeError(f"cannot write a {output.suffix or 'suffix-less'} image", "name the output .png or .jpg")
    background = None if args.background == "transparent" else parse_color(args.background)
    if background is None and output.suffix.lower() != ".png":
        raise LayerCodeError("JPEG has no transparency", "give --background #rrggbb or write a .png")
    inputs = [args.plan] + ([] if str(args.mesh).startswith(SHAPE_PREFIX) else [args.mesh])
    check_not_input(output, *inputs)
    check_writable(output)
    colors = None
    if args.colors:
        parts = args.colors.split(",")
        if len(parts) != 2:
            raise LayerCodeError(f"--colors wants two colours (got {args.colors!r})", "e.g. --colors #70728c,#e07874")
        colors = {"black": parse_color(parts[0]), "white": parse_color(parts[1])}

    check_render_options(args.view, args.fov, args.antialias, args.noise, args.blur, args.seed)
    if args.plan:
        if args.id is not None:
            raise LayerCodeError("give either --plan or --id, not both",
                                 "the plan already holds the ID and its layers")
        given = [name for name, value in (("--h", args.h), ("--copies", args.copies), ("--bits", args.bits),
                                          ("--check", args.check), ("--ecc", args.ecc or None),
                                          ("--raw", args.raw or None)) if value is not None]
        if given:
            raise LayerCodeError(f"{', '.join(given)} cannot change a saved --plan",
                                 f"drop {', '.join(given)}, or give --id N instead of --plan")
        plan = LayerPlan.load(args.plan)
    else:
        if args.id is None:
            raise LayerCodeError("no tag to render", "give --id N (or --plan PLAN.json)")
        check_layout_args(args)
    mesh = resolve_mesh(args.mesh)
    if not args.plan:
        low, high = extent_along(mesh, args.axis)
        plan = plan_from_args(args, high - low)
    rgba = render_plan(mesh, plan, args.view, args.size, colors=colors, fov_deg=args.fov,
                       background=background, noise=args.noise, blur=args.blur, seed=args.seed,
                       antialias=args.antialias)
    if output.suffix.lower() == ".png":
        ok, encoded = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    else:
        ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(rgba[..., :3], cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
    if not ok:
        raise LayerCodeError(f"OpenCV could not encode {output.name}")
    write_bytes(output, encoded.tobytes())
    print(f"wrote {output} ({rgba.shape[1]}×{rgba.shape[0]}, plan: {plan.copies} copies, h = {plan.h_mm:.4g} mm, "
          f"{len(plan.code_bits)} code bits along {plan.axis})")
    return 0
