"""python -m sim TRACE: replay a trace file (or '-' for stdin), print a JSON report,
exit 0 when every invariant holds, 1 otherwise."""

import argparse
import dataclasses
import json
import sys

from .machine import Limits, replay
from .protocol import ProtocolError, parse_trace


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim", description=__doc__)
    ap.add_argument("trace")
    ap.add_argument("--wall-clearance-um", type=int, default=Limits.wall_clearance_um)
    args = ap.parse_args(argv)
    text = sys.stdin.read() if args.trace == "-" else open(args.trace).read()
    try:
        events = parse_trace(text)
    except ProtocolError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    report = replay(events, Limits(wall_clearance_um=args.wall_clearance_um))
    out = dataclasses.asdict(report)
    out["ok"] = report.ok
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
