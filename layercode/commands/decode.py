"""``layercode decode IMAGE...``: read LayerCode tags from photos.

Exit status: 0 when every image held a tag, 1 when some held none (the decoder abstained) or,
with ``--plan``, another ID than the planned one, 2 on an error (unreadable file, bad arguments).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from layercode.errors import LayerCodeError


def register(sub) -> None:
    p = sub.add_parser("decode", help="read the LayerCode tag in photos",
                       description="Decode LayerCode tags from photos (two-colour prints).")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="PNG/JPEG photos")
    p.add_argument("--bits", type=int, default=None, metavar="B",
                   help="ID bits if known (a hint); default: found between the markers")
    p.add_argument("--check", choices=("none", "crc4", "crc8", "crc16"), default=None,
                   help="CRC over the ID (default crc8, as the payload default)")
    p.add_argument("--ecc", type=int, default=0, metavar="S", help="Reed–Solomon parity symbols (default 0)")
    p.add_argument("--raw", action="store_true",
                   help="ID bits only, no check bits (the paper authors' images: --raw --bits 24)")
    p.add_argument("-M", type=float, default=None, help="bit-1 thickness ratio if known (default: estimated)")
    p.add_argument("-N", type=float, default=None, help="marker thickness in units of h (default 4)")
    p.add_argument("--plan", metavar="PLAN.json",
                   help="the tag's plan (from `layercode plan -o` or `layercode encode`): its payload format "
                        "and N are used, and each photo is checked for the planned ID (exit 1 when one shows "
                        "no tag or another ID)")
    p.add_argument("--json", action="store_true", help="one JSON object per image, one per line")
    p.add_argument("--overlay", metavar="OUT.png",
                   help="write a picture of the regions, paths and bits (one image only, or use {stem} "
                        "in the name, e.g. out/{stem}_overlay.png)")
    p.add_argument("--reader", choices=("both", "scan", "graph"), default="both",
                   help="both (default): the profile reader, then the region-graph decoder where it finds "
                        "nothing; scan: the profile reader only; graph: the region-graph decoder only")
    p.add_argument("--jobs", type=int, default=1, metavar="J",
                   help="decode this many photos at once in worker processes (default 1; 0: one per CPU); "
                        "the output keeps the order of the images")
    p.set_defaults(func=run)


def _take_plan(args: argparse.Namespace) -> None:
    """Set the payload format, N and the expected ID from the plan ``args.plan``."""
    from layercode.plan import LayerPlan

    given = [flag for flag, set_ in (("--bits", args.bits is not None), ("--check", args.check is not None),
                                     ("--ecc", bool(args.ecc)), ("--raw", args.raw), ("-N", args.N is not None))
             if set_]
    if given:
        raise LayerCodeError(f"--plan gives the tag's format; {', '.join(given)} would override it",
                             "drop " + ", ".join(given) + ", or drop --plan")
    plan = LayerPlan.load(args.plan)
    options = plan.decode_options()
    args.bits, args.check, args.ecc, args.N = (options[k] for k in ("bits", "check", "ecc_symbols", "N"))
    args.raw = args.check == "none" and not args.ecc
    args.expected_id = int(plan.payload["id"])


def _overlay_path(template: str, image: str, count: int) -> str:
    from pathlib import Path

    if "{stem}" in template:
        return template.replace("{stem}", Path(image).stem)
    if count > 1:
        raise LayerCodeError("--overlay names one file but several images were given",
                             "put {stem} in the name, e.g. --overlay out/{stem}_overlay.png")
    return template


def run(args: argparse.Namespace) -> int:
    from layercode import codec
    from layercode.atomic import check_not_input
    from layercode.payload import PayloadFormat

    if args.raw and (args.check not in (None, "none") or args.ecc):
        raise LayerCodeError("--raw carries no check bits", "drop --check/--ecc, or drop --raw")
    args.expected_id = None
    if args.plan:
        _take_plan(args)
    check = "none" if args.raw else (args.check or "crc8")
    ecc = 0 if args.raw else args.ecc
    PayloadFormat(bits=args.bits if args.bits is not None else 1, check=check, ecc_symbols=ecc)  # validates
    N = args.N if args.N is not None else codec.DEFAULT_N
    codec.check_parameters(args.M if args.M is not None else codec.DEFAULT_M, N)
    targets = [None] * len(args.images)
    if args.overlay:
        targets = [_overlay_path(args.overlay, image, len(args.images)) for image in args.images]
        if len(set(targets)) != len(targets):
            raise LayerCodeError("two images would write the same overlay file",
                                 "images with the same name in different folders need distinct overlay names")
        for target in targets:
            check_not_input(target, *args.images)

    if args.jobs < 0:
        raise LayerCodeError(f"--jobs {args.jobs} is negative", "give a number of worker processes, or 0 for one per CPU")
    jobs = (os.cpu_count() or 1) if args.jobs == 0 else args.jobs
    options = dict(bits=args.bits, check=check, ecc_symbols=ecc, M=args.M, N=N)
    tasks = [(image, args.reader, options, target) for image, target in zip(args.images, targets)]
    if len(tasks) > 1 and jobs > 1:
        return _report(decode_in_workers(tasks, jobs), args)
    # one image: its error is the command's error (exit 2 with the message and hint)
    return _report((_decode_one(task, raise_errors=len(tasks) == 1) for task in tasks), args)


def decode_in_workers(tasks: list, jobs: int, worker=None):
    """``worker`` (default :func:`_decode_one`) on every task in ``jobs`` worker processes,
    the outcomes in the tasks' order as they come. The workers fork from a fresh server
    process, not from this one: a process that has run OpenCV's thread pool cannot be forked
    safely (its children can hang)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("forkserver" if "forkserver" in multiprocessing.get_all_start_methods()
                                          else "spawn")
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=context,
                                 initializer=_one_thread) as pool:
            yield from pool.map(worker or _decode_one, tasks)
    except BrokenProcessPool as exc:
        raise LayerCodeError(f"a worker process died ({exc}); the lines printed so far stand",
                             "run again with fewer --jobs (each holds one photo in memory) or --jobs 1") from None


def _one_thread() -> None:
    """A worker process leaves the other CPUs to the other workers."""
    import cv2

    cv2.setNumThreads(1)


def _decode_one(task, raise_errors: bool = False):
    """Read one photo and its tag, and write its overlay: (image, result without its detail,
    None) or (image, None, (message, hint)) on a bad input (raised with ``raise_errors``)."""
    image, reader, options, overlay = task
    from layercode.decode import read_for_decoding, read_photo
    from layercode.decode.readers import read_tag

    try:
        # (the overlay is drawn on the photo as it is, so it is read whole)
        photo = read_photo(image) if overlay else read_for_decoding(image)
        result = read_tag(photo, reader, keep_detail=bool(overlay), **options)
    except LayerCodeError as exc:
        if raise_errors:
            raise
        return image, None, (exc.message, exc.hint)
    result.file = image
    if photo.file_scale < 1:
        result.stages["file_scale"] = photo.file_scale  # (decoded at this size: stripes wide enough)
    if overlay:
        import cv2

        from layercode.atomic import write_bytes
        from layercode.decode.overlay import draw_overlay

        picture = draw_overlay(photo.rgb, result)
        ok, data = cv2.imencode(".png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
        if not ok:
            raise LayerCodeError("could not encode the overlay image")
        write_bytes(overlay, data.tobytes())
    result.detail = None
    return image, result, None


def _report(outcomes, args: argparse.Namespace) -> int:
    """Print each outcome as it comes (in the images' order); the exit status."""
    status = 0
    expected = args.expected_id
    for image, result, error in outcomes:
        if error is not None:
            status = 2
            message, hint = error
            if args.json:
                print(json.dumps({"file": image, "found": False, "error": message, "hint": hint}), flush=True)
            else:
                print(f"{image}: error: {message}" + (f" (hint: {hint})" if hint else ""), file=sys.stderr)
            continue
        planned = expected is None or (result.found and result.id == expected)
        if not (result.found and planned) and status == 0:
            status = 1
        if args.json:
            out = result.to_dict()
            stages = out.pop("stages")
            if expected is not None:
                out.update(expected_id=expected, matches=result.found and result.id == expected)
            out["stages"] = stages
            print(json.dumps(out), flush=True)
        elif result.found:
            verdict = "" if expected is None else "  the planned ID" if planned else f"  NOT the planned ID {expected}"
            print(f"{image}: id {result.id}  bits {result.bits}  check {result.check}  "
                  f"confidence {result.confidence:.2f}  paths {result.paths}  {result.seconds:.3f} s{verdict}",
                  flush=True)
        else:
            print(f"{image}: no tag found ({result.reason})  {result.seconds:.3f} s", flush=True)
    return status
