"""The ``layercode`` command: dispatches to layercode.commands.* (standard library only)."""

from __future__ import annotations

import argparse
import importlib
import os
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


class Parser(argparse.ArgumentParser):
    """argparse with the same "error: … / hint: …" form as every other error."""

    def error(self, message: str):
        self.exit(2, f"error: {message}\nhint: see `{self.prog} --help`\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="layercode",
        description="Optical barcodes in the printing layers of 3D prints.",
    )
    parser.add_argument("--version", action="version", version=f"layercode {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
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
    except MemoryError:
        print("error: out of memory", file=sys.stderr)
        print("hint: try a smaller input (e.g. a lower-resolution photo or a smaller mesh)", file=sys.stderr)
        return 2
    except Exception as exc:  # the last resort: a bug of ours, still no traceback for the user
        if os.environ.get("LAYERCODE_DEBUG"):
            raise
        print(f"error: internal error ({type(exc).__name__}: {exc})", file=sys.stderr)
        print("hint: this is a bug in layercode; run again with LAYERCODE_DEBUG=1 for the traceback "
              "and report it", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
