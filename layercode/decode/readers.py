"""Choosing a reader: the profile reader, the graph decoder, or both (the default).

``both`` asks the profile reader (:mod:`layercode.decode.scan`) first — on the authors' JPEGs
it reads about four times as many images as the graph decoder — and the graph decoder
(:func:`layercode.decode.decode_image`) only where the profile reader abstains, unless its
profiles show no tag at all (no bit ratio beside the ratio 1 of equal layers). Where both
abstain but the graph decoder read the profile reader's vote too — as its own vote, or
exactly on two independent start crossings — and the profile reader's weakest bit is not at
the thin/thick threshold, the two independent readings are taken together as the answer.
Where the profile reader voted but every reading refused, it looks once more at
``ScanSettings.closer`` times its working scale (:data:`CLOSER_SCAN`): the working scale
trades the precision of each layer's width for speed, and a vote that fell short of the limits
may clear them with wider stripes. Where that refuses too, the graph decoder looks closer at
its own refused vote (:data:`CLOSER_GRAPH`), and its second reading counts only where it
passes the limits and reads the same bits as the first.
"""

from __future__ import annotations

from dataclasses import replace

from layercode.decode import Settings, decode_image
from layercode.decode.io import Photo
from layercode.decode.result import DecodeResult, vote_confidence
from layercode.payload import decode_payload, format_for

READERS = ("both", "scan", "graph")
DEFAULT_READER = "both"
AGREEING_MARGIN = 0.2  # the profile reader's min bit margin for two refused readings to count
AGREEING_STARTS = 2    # or this many graph start crossings that read the profile reader's vote exactly
CLOSER_SCAN = "scan, closer look"    # stages["reader"] of a read by the profile reader's second look
CLOSER_GRAPH = "graph, closer look"  # … by the graph decoder's second look


def _scan(photo: Photo, options: dict, closer: bool = False) -> tuple[object, dict]:
    from layercode.decode.scan import ScanSettings, scan_decode

    scan_options = {k: v for k, v in options.items() if k in ("bits", "check", "ecc_symbols", "M", "N")}
    stages: dict = {}
    settings = ScanSettings().looking_closer() if closer else ScanSettings()
    return scan_decode(photo, stages=stages, settings=settings, **scan_options), stages


def _without_seconds(stages: dict) -> dict:
    return {k: v for k, v in stages.items() if k != "seconds"}


def _from_scan(scanned, stages: dict, seconds: float, keep_detail: bool) -> DecodeResult:
    return DecodeResult(True, bits=scanned.bits, id=scanned.id, check=scanned.check,
                        confidence=scanned.confidence, paths=scanned.profiles, seconds=seconds,
                        format=scanned.format,
                        stages={"scan": _without_seconds(stages), "reader": "scan"},
                        detail={"profile_lines": scanned.lines} if keep_detail else None)


def read_tag(photo: Photo, reader: str = DEFAULT_READER, **options) -> DecodeResult:
    """Read a tag from ``photo`` with ``reader``: "scan" (the profile reader), "graph" (the
    region-graph decoder) or "both" (the profile reader, then the graph decoder where it
    abstains). Each reader asked looks closer last at a vote it refused (:func:`_look_closer`,
    :func:`_graph_closer`). ``options`` as for :func:`decode_image` (``keep_detail``
    also keeps the profile reader's lines for the overlay). A refusal carries the reasons of
    every reader asked (``reason`` of the last, ``stages["scan"]["reason"]`` of the profile
    reader, ``stages["scan"]["closer"]`` and ``stages["closer"]`` of the closer looks).
    """
    if reader not in READERS:
        raise ValueError(f"unknown reader {reader!r}")
    keep = bool(options.get("keep_detail"))
    scan_stages: dict = {}
    seconds = 0.0
    if reader in ("scan", "both"):
        scanned, scan_stages = _scan(photo, options)
        seconds = scan_stages.get("seconds", 0.0)
        if scanned is not None:
            return _from_scan(scanned, scan_stages, seconds, keep)
        if reader == "scan" or scan_stages.get("untagged"):
            closer, spent, refused = _look_closer(photo, options, scan_stages, keep)
            if closer is not None:
                return replace(closer, seconds=seconds + spent)
            if refused is not None:
                scan_stages["closer"] = refused
            return DecodeResult(False, reason=scan_stages.get("reason", "no tag found"), seconds=seconds + spent,
                                stages={"scan": scan_stages, "reader": "scan"})
    voted = scan_stages.get("voted")
    result = decode_image(photo, **{**options, "keep_detail": keep or bool(voted)})
    if reader == "graph":
        again, spent, _ = _graph_closer(photo, options, result)
        return result if again is None else replace(again, seconds=result.seconds + spent)
    paths = (result.detail or {}).get("paths") or []
    if not keep and result.detail is not None:
        result = replace(result, detail=None)
    stages = {**result.stages, "scan": _without_seconds(scan_stages)}
    if result.found:
        stages["reader"] = "graph"
        stages["scan_reason"] = scan_stages.get("reason", "")
    elif _agree(result, scan_stages, paths):
        fmt = format_for(len(voted), options.get("bits"), options.get("check", "crc8"),
                         options.get("ecc_symbols", 0))
        payload = decode_payload(voted, fmt) if fmt is not None else None
        if payload is not None and payload.check != "failed" and payload.id is not None:
            stages["reader"] = "both agreeing"
            stages["graph_reason"] = result.reason
            stages["graph_bits"] = result.bits
            confidence = vote_confidence(scan_stages.get("agreement", 0.0), scan_stages["margin"],
                                         scan_stages.get("exact", 0), scan_stages.get("share", 0.0))
            return replace(result, found=True, bits=voted, id=payload.id, check=payload.check, reason="",
                           confidence=round(max(confidence, result.confidence if result.bits == voted else 0.0), 3),
                           format=fmt.to_dict(), seconds=result.seconds + seconds, stages=stages)
    if not result.found:
        closer, spent, refused = _look_closer(photo, options, scan_stages, keep)
        seconds += spent
        if closer is not None:
            return replace(closer, seconds=result.seconds + seconds,
                           stages={**closer.stages, "graph_reason": result.reason})
        if refused is not None:
            stages["scan"]["closer"] = refused
        again, spent, refused = _graph_closer(photo, options, result)
        seconds += spent
        if again is not None:
            return replace(again, seconds=result.seconds + seconds,
                           stages={**again.stages, "scan": stages["scan"]})
        if refused is not None:
            stages["closer"] = refused
    return replace(result, seconds=result.seconds + seconds, stages=stages)


def _look_closer(photo: Photo, options: dict, scan_stages: dict, keep: bool):
    """The profile reader's second look, at ``ScanSettings.closer`` × the working scale,
    where its first look voted and was refused. Returns (the read or None, seconds spent,
    the second look's stages where it refused too or None)."""
    if not scan_stages.get("voted"):
        return None, 0.0, None
    scanned, stages = _scan(photo, options, closer=True)
    spent = stages.get("seconds", 0.0)
    if scanned is None:
        return None, spent, _without_seconds(stages)
    read = _from_scan(scanned, stages, spent, keep)
    return replace(read, stages={**read.stages, "reader": CLOSER_SCAN, "first_look": _without_seconds(scan_stages)}), \
        spent, None


def graph_looks_closer(vote: DecodeResult, settings: Settings = Settings()) -> bool:
    """Whether the graph decoder's vote ``vote`` (read or refused) is one it would look at
    again: ``settings.closer_exact`` start crossings read it exactly, and its bits could
    pass (the second look must read the same bits: not where they failed their check or
    hold no 1)."""
    return (vote.check != "failed" and "1" in vote.bits
            and vote.stages.get("exact_starts", 0) >= settings.closer_exact)


def _graph_closer(photo: Photo, options: dict, first: DecodeResult):
    """The graph decoder's second look, at ``Settings.closer`` × its working scale, at a
    refused vote (``first``) that :func:`graph_looks_closer`; it counts only where it reads
    the same bits. Returns as :func:`_look_closer`."""
    settings = options.get("settings") or Settings()
    if first.found or not graph_looks_closer(first, settings):
        return None, 0.0, None
    again = decode_image(photo, **{**options, "settings": settings.looking_closer()})
    if again.found and again.bits == first.bits:
        return replace(again, stages={**again.stages, "reader": CLOSER_GRAPH, "first_look": first.stages}), \
            again.seconds, None
    reason = again.reason if not again.found else "the closer look read other bits"
    return None, again.seconds, {"reason": reason, "bits": again.bits, "exact_starts": again.stages.get("exact_starts"),
                                 "min_margin": again.stages.get("min_margin"), "scale": again.stages.get("scale")}


def _agree(result: DecodeResult, scan_stages: dict, paths: list) -> bool:
    """Both readers refused, but the graph decoder read the profile reader's vote too — as
    its own vote, or exactly on ``AGREEING_STARTS`` independent start crossings (``paths``:
    the graph's strings of the voted length) — and the profile reader's weakest bit stands
    clear of the thin/thick threshold."""
    voted = scan_stages.get("voted")
    if not voted or scan_stages.get("margin", 0.0) < AGREEING_MARGIN:
        return False
    exact = len({p.start for p in paths if p.data_bits == voted})
    return result.bits == voted or exact >= AGREEING_STARTS
