"""Arguments shared by several commands (standard library only)."""

from __future__ import annotations

import argparse

from layercode import codec
from layercode.errors import LayerCodeError
from layercode.payload import CHECKS, PayloadFormat


def add_payload_args(parser: argparse.ArgumentParser, *, with_id: bool = True) -> None:
    """--id, --bits, --check, --ecc, --raw."""
    if with_id:
        parser.add_argument("--id", type=int, required=True, metavar="N", help="the integer ID to embed")
    parser.add_argument("--bits", type=int, default=None, metavar="B", help="ID bits (default 24)")
    parser.add_argument("--check", choices=CHECKS, default=None, help="CRC over the ID (default crc8)")
    parser.add_argument("--ecc", type=int, default=0, metavar="S",
                        help="Reed–Solomon parity symbols (4 bits each; 2 correct one symbol)")
    parser.add_argument("--raw", action="store_true",
                        help="ID bits only, no check bits (the paper authors' layout)")


def payload_format_from_args(args: argparse.Namespace) -> PayloadFormat:
    bits = args.bits if args.bits is not None else 24
    if args.raw:
        if args.check not in (None, "none") or args.ecc:
            raise LayerCodeError("--raw carries no check bits", "drop --check/--ecc, or drop --raw")
        return PayloadFormat.raw(bits)
    return PayloadFormat(bits=bits, check=args.check or "crc8", ecc_symbols=args.ecc)


def add_layout_args(parser: argparse.ArgumentParser) -> None:
    """--h / --copies, --axis, -M, -N."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--h", type=float, default=None, metavar="MM", help="baseline coding-layer thickness")
    group.add_argument("--copies", type=int, default=None, metavar="K",
                       help="copies of the tag along the part (default: 3 if they fit, else as many as fit)")
    parser.add_argument("--axis", choices=("x", "y", "z"), default="z", help="print direction (default z)")
    parser.add_argument("-M", type=float, default=codec.DEFAULT_M, help="thickness ratio of a bit 1 (default 2)")
    parser.add_argument("-N", type=float, default=codec.DEFAULT_N, help="marker thickness in units of h (default 4)")


def check_layout_args(args: argparse.Namespace) -> None:
    """Check --id/--bits/--check/--ecc/--raw, --h/--copies and -M/-N before any mesh is loaded."""
    from layercode.payload import encode_payload
    from layercode.plan import check_copies, check_h

    encode_payload(args.id, payload_format_from_args(args))
    codec.check_parameters(args.M, args.N)
    if args.h is not None:
        check_h(args.h)
    if args.copies is not None:
        check_copies(args.copies)


def plan_from_args(args: argparse.Namespace, height_mm: float, **extra):
    """make_plan with --h/--copies; without either, 3 copies if they fit, else as many as fit."""
    from layercode.plan import make_plan

    fmt = payload_format_from_args(args)
    common = dict(M=args.M, N=args.N, axis=args.axis, **extra)
    if args.h is not None:
        return make_plan(height_mm, args.id, fmt, h=args.h, **common)
    if args.copies is not None:
        return make_plan(height_mm, args.id, fmt, copies=args.copies, **common)
    last_error = None
    for copies in (3, 2, 1):
        try:
            return make_plan(height_mm, args.id, fmt, copies=copies, **common)
        except LayerCodeError as exc:
            last_error = exc
    raise last_error
