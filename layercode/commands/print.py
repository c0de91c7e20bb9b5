"""`layercode print FILE.gcode --port /dev/ttyUSB0`: stream G-code to a Marlin printer.

Ctrl-C pauses after the line in flight; on a terminal you are asked to resume (r) or
cancel (c); without a terminal Ctrl-C cancels. A second Ctrl-C while paused cancels.
--control FILE: write "pause", "resume" or "cancel" into FILE from elsewhere.
Cancel stops sending and sends a stop sequence (heaters and fan off, platform 5 mm up,
motors off). While paused the heaters stay on.
"""

from __future__ import annotations

import math
import select
import signal
import sys
from pathlib import Path

from layercode.errors import LayerCodeError


def register(sub) -> None:
    p = sub.add_parser(
        "print", help="stream G-code to a Marlin printer over USB serial",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
    )
    p.add_argument("gcode", metavar="FILE.gcode", help="G-code file to print")
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0 or /dev/ttyACM0 (or a pyserial URL)")
    p.add_argument("--baud", type=int, default=115200, help="baud rate (default 115200)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="seconds of silence before a line is sent again (default 10)")
    p.add_argument("--control", metavar="FILE", help="control file: write pause / resume / cancel into it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from layercode.links.control import CANCEL, PAUSED, RUNNING, StreamControl
    from layercode.links.marlin import CANCEL_SEQUENCE, MarlinStreamer, open_port, prepare_job
    from layercode.links.progress import ProgressBar, format_eta

    if args.baud <= 0:
        raise LayerCodeError(f"--baud must be positive, not {args.baud}", "Marlin usually runs at 115200 or 250000")
    if not 0 < args.timeout < math.inf:
        raise LayerCodeError(f"--timeout must be a positive number of seconds, not {args.timeout}", "e.g. --timeout 10")
    if args.control and not Path(args.control).parent.is_dir():
        raise LayerCodeError(f"--control {args.control}: folder {Path(args.control).parent} does not exist",
                             "give a control file in an existing folder, e.g. --control /tmp/print.control")
    path = Path(args.gcode)
    commands = prepare_job(read_gcode_text(path).splitlines())
    if not commands:
        raise LayerCodeError(f"{path} holds no G-code commands", "is it the right file?")

    interactive = sys.stdin.isatty()
    bar = None if args.no_progress else ProgressBar(len(commands))

    def on_change(state: str, source: str) -> None:
        if bar and state == RUNNING:
            bar.resume()
        elif bar:
            bar.pause()
        note = {PAUSED: "pausing after the line in flight", RUNNING: "resuming", CANCEL: "cancelling"}[state]
        print(f"\n{note} (asked by {source})", file=sys.stderr)

    control = StreamControl(args.control, wait_paused=_prompt_while_paused if interactive else None,
                            on_change=on_change)

    def on_sigint(signum, frame):
        if control.state == CANCEL:
            raise KeyboardInterrupt
        control.request("pause" if interactive and control.state == RUNNING else "cancel", source="Ctrl-C")

    port = open_port(args.port, args.baud)
    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        streamer = MarlinStreamer(port, timeout=args.timeout, control=control,
                                  on_progress=bar.update if bar else None,
                                  log=lambda text: print(f"\nprinter: {text}", file=sys.stderr))
        streamer.connect()
        result = streamer.stream(commands)
    finally:
        signal.signal(signal.SIGINT, previous)
        if bar:
            bar.close()
        port.close()

    print(f"{result.acked}/{result.total} lines accepted in {format_eta(result.seconds)} "
          f"({result.sent} sent, {result.resends} resends, {result.timeouts} timeouts, "
          f"{len(result.errors)} printer errors)", file=sys.stderr)
    if result.cancelled:
        raise LayerCodeError(
            f"print cancelled after {result.acked} of {result.total} lines",
            "the printer was sent: " + "; ".join(CANCEL_SEQUENCE),
        )
    return 0


def read_gcode_text(path: Path) -> str:
    """The text of a G-code file; refuses a folder and binary data (compressed or binary G-code)."""
    if path.is_dir():
        raise LayerCodeError(f"{path} is a folder, not a G-code file", "give the path of a .gcode file")
    if not path.is_file():
        raise LayerCodeError(f"G-code file {path} not found", "check the path")
    data = path.read_bytes()
    if b"\0" in data[:65536]:
        raise LayerCodeError(f"{path} is not a text G-code file (binary data: compressed, UFP or binary G-code?)",
                             "export plain-text .gcode from the slicer")
    return data.decode("utf-8", errors="replace")


def _prompt_while_paused(control, idle) -> None:
    """On a terminal: wait for r (resume) or c (cancel), still reading the printer."""
    from layercode.links.control import PAUSED

    print("paused: type r + Enter to resume, c + Enter to cancel", file=sys.stderr)
    while control.state == PAUSED:
        idle()
        control.poll_file()
        ready, _, _ = select.select([sys.stdin], [], [], 0.2)
        if not ready:
            continue
        answer = sys.stdin.readline().strip().lower()
        if answer.startswith("r"):
            control.request("resume", source="terminal")
        elif answer.startswith("c"):
            control.request("cancel", source="terminal")
        elif answer:
            print("r = resume, c = cancel", file=sys.stderr)
