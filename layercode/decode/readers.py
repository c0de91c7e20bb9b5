"""Choosing a reader: the graph decoder alone, or with the profile scan where it abstains."""

from __future__ import annotations

from dataclasses import replace

from layercode.decode import decode_image
from layercode.decode.io import Photo
from layercode.decode.result import DecodeResult

READERS = ("graph", "both")


def read_tag(photo: Photo, reader: str = "graph", **options) -> DecodeResult:
    """Decode ``photo`` with the graph decoder; with ``reader="both"`` ask the profile scan
    (:mod:`layercode.decode.scan`) when the graph decoder abstains. ``options`` as for
    :func:`decode_image` (``keep_detail`` goes to the graph decoder only)."""
    if reader not in READERS:
        raise ValueError(f"unknown reader {reader!r}")
    result = decode_image(photo, **options)
    if result.found or reader == "graph":
        return result
    from layercode.decode.scan import scan_decode

    scan_options = {k: v for k, v in options.items() if k in ("bits", "check", "ecc_symbols", "M", "N")}
    scan_stages: dict = {}
    scanned = scan_decode(photo, stages=scan_stages, **scan_options)
    seconds = result.seconds + scan_stages.get("seconds", 0.0)
    stages = {**result.stages, "scan": {k: v for k, v in scan_stages.items() if k != "seconds"}}
    if scanned is None:
        return replace(result, seconds=seconds, stages=stages)
    stages["reader"] = "scan"
    stages["graph_reason"] = result.reason
    return replace(result, found=True, bits=scanned.bits, id=scanned.id, check=scanned.check,
                   confidence=scanned.confidence, paths=scanned.profiles, seconds=seconds, reason="",
                   stages=stages, detail=None)
