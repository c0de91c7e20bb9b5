"""`layercode ember find|upload|start|status|swap`: talk to a connected Ember.

``register_link_commands(ember_subparsers)`` adds these subcommands to the
``layercode ember`` group (commands/ember.py calls it). The printer is found on USB
(a network gadget), then reached over HTTP at 192.168.7.2, or over SSH with
``--via ssh`` (``--via auto``, the default, falls back to SSH when HTTP is down).
"""

from __future__ import annotations

import json
import math
import sys
import time

from layercode.errors import LayerCodeError

DEFAULT_HOST = "192.168.7.2"  # same as layercode.links.ember_http.DEFAULT_HOST (kept import-free)


def register_link_commands(ember_subparsers) -> None:
    p = ember_subparsers.add_parser("find", help="find an Ember on USB and check that it answers",
                                    description="List Embers on USB (VID 2a83, PID 0901) and probe the HTTP API.")
    _link_args(p, via=False)
    p.set_defaults(func=run_find)

    p = ember_subparsers.add_parser("upload", help="upload a print job (.tar.gz/.zip) to the Ember",
                                    description="Upload a print job and wait until the printer has loaded it.")
    p.add_argument("job", metavar="JOB.tar.gz", help="print job built by `layercode ember build`")
    _link_args(p)
    p.add_argument("--start", action="store_true", help="start printing once the job is loaded")
    p.add_argument("--wait", type=float, default=120.0, metavar="S",
                   help="seconds to wait for the printer to load the job (default 120; 0 = do not wait)")
    p.set_defaults(func=run_upload)

    p = ember_subparsers.add_parser("start", help="start printing the loaded job")
    _link_args(p)
    p.set_defaults(func=run_start)

    p = ember_subparsers.add_parser("status", help="show the printer's state, layer, tray and errors")
    _link_args(p)
    p.add_argument("--json", action="store_true", help="print the raw status JSON")
    p.add_argument("--watch", type=float, default=None, metavar="S",
                   help="repeat every S seconds while the printer prints")
    p.set_defaults(func=run_status)

    p = ember_subparsers.add_parser("swap", help="send SWAPTRAY: swap trays at the next layer (two-tray firmware)")
    _link_args(p)
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until the printer reports the other tray")
    p.set_defaults(func=run_swap)


def _link_args(p, via: bool = True) -> None:
    p.add_argument("--host", default=DEFAULT_HOST, help=f"printer address (default {DEFAULT_HOST}, its USB link)")
    if via:
        p.add_argument("--via", choices=("auto", "http", "ssh"), default="auto",
                       help="HTTP (smith-server), SSH/scp, or auto: HTTP, then SSH (default)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S", help="seconds per request (default 10)")
    p.add_argument("--poll", type=float, default=1.0, metavar="S", help="seconds between status reads (default 1)")


def _positive(name: str, value: float, example: str) -> None:
    if not 0 < value < math.inf:
        raise LayerCodeError(f"{name} must be a positive number of seconds, not {value}", f"e.g. {name} {example}")


def _not_negative(name: str, value: float, example: str) -> None:
    if not 0 <= value < math.inf:
        raise LayerCodeError(f"{name} must not be negative, not {value}", f"e.g. {name} {example}")


def _link(args):
    from layercode.links.ember import open_link

    _positive("--timeout", args.timeout, "10")
    _positive("--poll", args.poll, "1")
    return open_link(args.host, args.via, timeout=args.timeout, note=lambda text: print(text, file=sys.stderr))


def run_find(args) -> int:
    from layercode.links.ember_http import EmberHTTP
    from layercode.links.ember_usb import HOST_ADDRESS, find_embers, interface_ipv4

    _positive("--timeout", args.timeout, "10")
    try:
        embers = find_embers()
    except LayerCodeError as exc:
        print(f"USB: {exc.message}", file=sys.stderr)
        embers = []
    for ember in embers:
        print(ember.describe())
        for name in ember.interfaces:
            address = interface_ipv4(name)
            if address != HOST_ADDRESS:
                print(f"  interface {name} has {address or 'no IPv4 address'}; the printer expects "
                      f"{HOST_ADDRESS}: sudo ip addr add {HOST_ADDRESS}/24 dev {name}; sudo ip link set {name} up")
    if not embers:
        print("no Ember on USB (VID 2a83, PID 0901)")
    try:
        version = EmberHTTP(args.host, timeout=min(args.timeout, 5.0), retries=0).firmware_version()
    except LayerCodeError as exc:
        if embers:
            print(f"HTTP at {args.host}: no answer ({exc.message.split(': ', 1)[-1]})")
            raise LayerCodeError(f"the Ember is on USB but {args.host} does not answer",
                                 f"give the USB network interface {HOST_ADDRESS}/24 (see above) and wait for "
                                 "the printer to finish booting") from None
        raise LayerCodeError(f"no Ember found: none on USB and none answering at {args.host}",
                             "connect the printer's USB device port to this computer and switch it on; "
                             "`lsusb | grep -i 2a83` should list it") from None
    print(f"HTTP at {args.host}: smith-server answers, firmware {version}")
    return 0


def check_job_file(path: str) -> None:
    """Refuse, before talking to the printer, a job that is not a gzip or zip archive."""
    from layercode.links.ember_http import read_job

    _, data = read_job(path)
    gz = path.lower().endswith(".gz")
    if not data.startswith(b"\x1f\x8b" if gz else b"PK\x03\x04"):
        what = "empty" if not data else "not a gzip-compressed tar" if gz else "not a zip archive"
        raise LayerCodeError(f"print job {path} is {what}",
                             "build one with `layercode ember build …`; `layercode ember inspect` checks it")


def run_upload(args) -> int:
    from layercode.links.ember_http import start_print, wait_until_loaded

    _not_negative("--wait", args.wait, "120")
    check_job_file(args.job)
    link = _link(args)
    message = link.upload(args.job)
    print(f"{args.job}: {message} ({link.via}, {link.host})")
    if args.wait > 0 or args.start:
        status = wait_until_loaded(link, timeout_s=args.wait if args.wait > 0 else 120.0,
                                   poll_s=args.poll)
        print(f"loaded: {status.summary()}")
    if args.start:
        status = start_print(link, poll_s=args.poll)
        print(f"printing: {status.summary()}")
    return 0


def run_start(args) -> int:
    from layercode.links.ember_http import start_print

    status = start_print(_link(args), poll_s=args.poll)
    print(f"printing: {status.summary()}")
    return 0


def run_status(args) -> int:
    if args.watch is not None:
        _positive("--watch", args.watch, "5")
    link = _link(args)
    while True:
        status = link.status()
        print(json.dumps(status.raw, sort_keys=True) if args.json else status.summary(), flush=True)
        if args.watch is None or not status.printing:
            return 0
        time.sleep(args.watch)


def run_swap(args) -> int:
    from layercode.links.ember_http import swap_tray

    _not_negative("--wait", args.wait, "30")
    link = _link(args)
    status = swap_tray(link, timeout_s=args.wait, poll_s=args.poll)
    if args.wait > 0:
        print(f"swapped: {status.summary()}")
    else:
        print(f"SWAPTRAY sent; the printer swaps at the next layer boundary (now {status.summary()})")
    return 0
