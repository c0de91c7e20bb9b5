"""The ``layercode`` command: dispatches to layercode.commands.* (standard library only)."""

from __future__ import annotations

import argparse
import importlib
import sys

from layercode import __version__
from layercode.errors import LayerCodeError

COMMAND_MODULES = (
    "plan",
    "encode",
    "render",
    "decode",
    "gcode",
    "ember",
    "print",
    "demo",
    "bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="layercode",
        description="Optical barcodes in the printing layers of 3D prints.",
    )
    parser.add_argument("--version", action="version", version=f"layercode {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"layercode.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"layercode.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except LayerCodeError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        if exc.hint:
            print(f"hint: {exc.hint}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
