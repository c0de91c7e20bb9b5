"""`layercode demo`: the whole flow on a built-in shape, into one folder.

plan -> (fabrication files: Cura plan JSON, Ember job) -> photo -> decode -> overlay.
"""

from __future__ import annotations

import math

DEMO_ID = 10061258


def register(sub) -> None:
    p = sub.add_parser("demo", help="tag, render and decode a built-in shape (no download)",
                       description="Tag a generated twisted vase, render a photo of it and decode the photo.")
    p.add_argument("--out", default="build/demo", metavar="DIR", help="output folder (default build/demo)")
    p.add_argument("--shape", default="vase", help="generated shape (default vase)")
    p.add_argument("--id", type=int, default=DEMO_ID, help=f"ID to embed (default {DEMO_ID})")
    p.add_argument("--size", type=int, default=2048, help="photo size in pixels (default 2048)")
    p.add_argument("--view", default="30,12", metavar="AZ,EL", help="view direction in degrees (default 30,12)")
    p.set_defaults(func=run)


def check_args(args) -> tuple[float, float]:
    """Everything that can be checked before anything is written; returns the view."""
    from pathlib import Path

    from layercode.errors import LayerCodeError
    from layercode.payload import PayloadFormat, encode_payload
    from layercode.shapes import SHAPES

    if args.shape not in SHAPES:
        raise LayerCodeError(f"unknown shape {args.shape!r}", f"choose one of: {', '.join(SHAPES)}")
    encode_payload(args.id, PayloadFormat(bits=24, check="crc8"))
    if not 64 <= args.size <= 16384:
        raise LayerCodeError(f"--size {args.size} is out of range", "use 64–16384 pixels, e.g. --size 1024")
    try:
        azimuth, elevation = (float(v) for v in args.view.split(","))
    except ValueError:
        raise LayerCodeError(f"--view {args.view!r} is not AZIMUTH,ELEVATION in degrees", "e.g. --view 30,12") from None
    if not (math.isfinite(azimuth) and -90.0 <= elevation <= 90.0):
        raise LayerCodeError(f"--view {args.view!r}: give finite degrees, elevation within -90..90",
                             "e.g. --view 30,12")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise LayerCodeError(f"--out {out} is a file, not a folder", "give a folder (it is created if missing)")
    return azimuth, elevation


def run(args) -> int:
    import time
    from pathlib import Path

    import cv2

    from layercode.atomic import write_bytes
    from layercode.errors import LayerCodeError
    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag
    from layercode.decode.overlay import draw_overlay
    from layercode.mesh import extent_along, orient_for_print
    from layercode.payload import PayloadFormat
    from layercode.plan import make_plan
    from layercode.render import render_plan
    from layercode.shapes import make_shape

    azimuth, elevation = check_args(args)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LayerCodeError(f"cannot create the folder {out}: {exc.strerror}", "give another --out folder") from None
    fmt = PayloadFormat(bits=24, check="crc8")

    mesh = orient_for_print(make_shape(args.shape), "z")
    low, high = extent_along(mesh, "z")
    plan = make_plan(high - low, args.id, fmt, copies=2)
    plan.save(out / "plan.json")
    write_bytes(out / f"{args.shape}.stl", mesh.export(file_type="stl"))
    print(f"1. plan: {args.shape}, {high - low:.1f} mm tall, ID {args.id} -> {len(plan.code_bits)} bits "
          f"(24 ID + CRC-8), {plan.copies} copies, h = {plan.h_mm:.3f} mm, {len(plan.layers)} coding layers "
          f"-> {out / 'plan.json'}")

    started = time.perf_counter()
    rgba = render_plan(mesh, plan, view=(azimuth, elevation), size=args.size)
    render_s = time.perf_counter() - started
    _, png = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    write_bytes(out / "photo.png", png.tobytes())
    print(f"2. photo: {args.size}x{args.size} render from azimuth {azimuth:g}°, elevation {elevation:g}° "
          f"in {render_s:.1f} s -> {out / 'photo.png'}")

    result = read_tag(photo_from_array(rgba), keep_detail=True)
    overlay = draw_overlay(rgba[..., :3], result)
    _, png = cv2.imencode(".png", cv2.cvtColor(overlay, cv2.COLOR_RGB2BGR))
    write_bytes(out / "overlay.png", png.tobytes())
    if not result.found:
        print(f"3. decode: no tag found ({result.reason}) in {result.seconds * 1000:.0f} ms")
        return 1
    verdict = "correct" if result.id == args.id else f"WRONG (expected {args.id})"
    print(f"3. decode: ID {result.id} ({verdict}), check {result.check}, confidence {result.confidence:.2f}, "
          f"{result.paths} paths ({result.stages.get('reader', 'graph')} reader), {result.seconds * 1000:.0f} ms "
          f"-> {out / 'overlay.png'}")
    return 0 if result.id == args.id else 1
