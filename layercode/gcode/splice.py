"""Splice a fine (h0) and a coarse (h1 = k·h0) slice of one part along a layer plan (stdlib only).

Black coding layers come from the fine slice, white ones from the coarse slice. Every coding
boundary must be a layer top in both slices. At each switch the printer is moved, without
extruding, from the last extrusion of one slice into the exact state the other slice expects
(see ``switch.py``); ``;LAYER:`` is renumbered and the header's time, filament, MAXZ and
``;LAYER_COUNT`` are recomputed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Iterable, Iterator

from layercode.atomic import atomic_open, check_not_input
from layercode.errors import LayerCodeError
from layercode.gcode.engine import (Z_TOL, Item, SliceIndex, Totals, emit, index_slice, switch_settings)
from layercode.gcode.reader import open_gcode, read_chunks, read_layers

HINT_GRID = ("slice the coarse file at h1 = k·h0 with the same first-layer height, and make the plan "
             "with the same printing heights (plan --h0/--k/--first-layer)")


@dataclass
class SpliceReport:
    """What a splice or merge wrote; times in seconds."""

    layers: int
    fine_layers: int
    coarse_layers: int
    switches: int
    seconds: float
    fine_seconds: float
    extruded: float
    max_z: float

    def to_dict(self) -> dict:
        return asdict(self)


def _resolve_plan(plan):
    from layercode.plan import LayerPlan

    if isinstance(plan, LayerPlan):
        return plan
    return LayerPlan.load(plan)


def _tops(index: SliceIndex, z_offset: float) -> list:
    return [z - z_offset for z in index.z]


def _near(tops: list, z: float) -> str:
    below = [t for t in tops if t <= z + Z_TOL]
    above = [t for t in tops if t > z + Z_TOL]
    parts = []
    if below:
        parts.append(f"{below[-1]:.3f}")
    if above:
        parts.append(f"{above[0]:.3f}")
    return " and ".join(parts) or "none"


def check_heights(index: SliceIndex, plan, z_offset: float, what: str, step: float) -> None:
    """The slice must cover the plan: top within one layer of the part height."""
    top = index.z[-1] - z_offset
    boundaries = plan.boundaries()
    last = boundaries[-1] if boundaries else 0.0
    if top < last + Z_TOL:
        raise LayerCodeError(
            f"the {what} ({index.name}) is {top:.3f} mm tall but the plan switches up to {last:.3f} mm",
            "the model is too short for this plan: plan it for this part, or slice the right part")
    if abs(top - plan.height_mm) > step + Z_TOL:
        short = " (the model is too short for this plan)" if top < plan.height_mm else ""
        raise LayerCodeError(
            f"the {what} ({index.name}) is {top:.3f} mm tall but the plan is for a part of "
            f"{plan.height_mm:.3f} mm{short}", "plan and slice the same part (with its bottom at z = 0)")


def check_pair(fine: SliceIndex, coarse: SliceIndex, plan, z_offset: float = 0.0) -> tuple:
    """Refuse slices that cannot be spliced; returns (h0, h1) as sliced."""
    pairs = [("slicer", fine.info.slicer, coarse.info.slicer), ("G-code flavour", fine.info.flavor, coarse.info.flavor),
             ("layer markers", fine.info.style, coarse.info.style)]
    for what, a, b in pairs:
        if a != b:
            raise LayerCodeError(f"the slices differ in {what}: fine {a!r}, coarse {b!r}",
                                 "slice both with the same slicer, machine and settings")
    if fine.info.volumetric != coarse.info.volumetric:
        raise LayerCodeError("one slice uses volumetric E and the other not", "slice both with the same flavour")
    if fine.absolute_e != coarse.absolute_e:
        raise LayerCodeError(
            f"the slices differ in extrusion mode: fine {'absolute (M82)' if fine.absolute_e else 'relative (M83)'}, "
            f"coarse {'absolute (M82)' if coarse.absolute_e else 'relative (M83)'}",
            "slice both with the same relative_extrusion setting")
    fw_f, fw_c = fine.learned.firmware_retraction, coarse.learned.firmware_retraction
    if fw_f != fw_c:
        raise LayerCodeError("one slice uses firmware retraction (G10/G11) and the other not",
                             "slice both with the same machine_firmware_retract setting")
    if fine.start_code != coarse.start_code:
        raise LayerCodeError("the slices have different start G-code: they were made for different machines",
                             "slice both for the same machine definition")
    if abs(fine.z[0] - coarse.z[0]) > Z_TOL:
        raise LayerCodeError(
            f"the slices' first layers differ: fine at {fine.z[0]:.3f} mm, coarse at {coarse.z[0]:.3f} mm",
            "use the same first-layer height (layer_height_0) in both slices")
    if fine.first_bbox and coarse.first_bbox:
        gap = max(abs(a - b) for a, b in zip(fine.first_bbox, coarse.first_bbox))
        if gap > 1.0:
            raise LayerCodeError(
                f"the slices are of different parts or placements (first layers differ by {gap:.1f} mm in XY)",
                "slice the same mesh at the same position twice")
    h0, h1 = fine.layer_height, coarse.layer_height
    if h0 is None or h1 is None:
        raise LayerCodeError("a slice with a single layer cannot be spliced", "slice a taller part")
    if not h1 > h0 + Z_TOL:
        raise LayerCodeError(f"the coarse slice's layers ({h1:g} mm) are not thicker than the fine ones ({h0:g} mm)",
                             "give the fine slice as --fine and the coarse as --coarse")
    p = plan.printing
    if p is not None:
        for what, got, want in (("fine layer height", h0, p.h0), ("coarse layer height", h1, p.h1),
                                ("first layer", fine.z[0] - z_offset, p.first_layer)):
            if abs(got - want) > Z_TOL:
                raise LayerCodeError(f"the plan's {what} is {want:g} mm but the slice has {got:g} mm", HINT_GRID)
    check_heights(fine, plan, z_offset, "fine slice", h0)
    check_heights(coarse, plan, z_offset, "coarse slice", h1)
    return h0, h1


def select_layers(fine_tops: list, coarse_tops: list, plan) -> list:
    """Which layers make the output: fine layers in black coding layers, coarse in white.

    ``*_tops`` are part-local layer tops (mm). Every coding boundary must be a layer top of the
    slice on each side of it; the last coding layer takes its slice's remaining layers.
    """
    tops = {"fine": fine_tops, "coarse": coarse_tops}
    source = {"black": "fine", "white": "coarse"}
    pos = {"fine": 0, "coarse": 0}
    items = []
    cur = 0.0
    for ci, coding in enumerate(plan.layers):
        last = ci == len(plan.layers) - 1
        name = source[coding.color]
        t = tops[name]
        i = pos[name]
        while i < len(t) and t[i] <= cur + Z_TOL:
            i += 1
        if i >= len(t):
            raise LayerCodeError(f"the {name} slice ends at {t[-1]:.3f} mm, below the coding layer at {cur:.3f} mm",
                                 "the model is too short for this plan")
        bottom = t[i - 1] if i > 0 else 0.0
        if abs(bottom - cur) > Z_TOL:
            raise LayerCodeError(
                f"the switch height {cur:.3f} mm is not a layer top of the {name} slice (nearest tops {_near(t, cur)})",
                HINT_GRID)
        while i < len(t) and (last or t[i] <= coding.end + Z_TOL):
            items.append(Item(name, i))
            cur = t[i]
            i += 1
        if not last and abs(cur - coding.end) > Z_TOL:
            raise LayerCodeError(
                f"the switch height {coding.end:.3f} mm is not a layer top of the {name} slice "
                f"(nearest tops {_near(t, coding.end)})", HINT_GRID)
        pos[name] = i
    return items


def _reiterable(lines):
    if isinstance(lines, (str, bytes)):
        raise TypeError("give an iterable of lines, not one string")
    return lines if isinstance(lines, Sequence) else list(lines)


def splice_blocks(open_fine, open_coarse, plan, z_offset: float = 0.0):
    """Pass 1 (checks, selection) now; returns ``(report, blocks)`` with blocks a lazy
    iterator of ``(kind, pieces)`` (strings of whole lines). ``open_*(**options)`` return a fresh
    ``GcodeStream``; the second pass opens them with ``parse=False`` (text only)."""
    plan = _resolve_plan(plan)
    keep = _at_boundary(plan, z_offset)
    fine = index_slice(open_fine(), keep)
    coarse = index_slice(open_coarse(), keep)
    check_pair(fine, coarse, plan, z_offset)
    items = select_layers(_tops(fine, z_offset), _tops(coarse, z_offset), plan)
    indexes = {"fine": fine, "coarse": coarse}
    for item in items:
        item.duration = indexes[item.source].duration[item.index]
    settings = switch_settings(fine, coarse)
    switches = sum(1 for a, b in zip(items, items[1:]) if a.source != b.source)
    seconds = sum(item.duration for item in items) + switches * _switch_seconds(settings, coarse.layer_height)
    extruded = sum(indexes[item.source].extruded[item.index] for item in items)
    max_z = indexes[items[-1].source].z[items[-1].index]
    fine_seconds = sum(fine.duration)
    report = SpliceReport(layers=len(items), fine_layers=sum(i.source == "fine" for i in items),
                          coarse_layers=sum(i.source == "coarse" for i in items), switches=switches,
                          seconds=seconds, fine_seconds=fine_seconds, extruded=extruded, max_z=max_z)
    notes = [f";LAYERCODE:splice id={plan.payload.get('id')} fine_h={fine.layer_height:g} "
             f"coarse_h={coarse.layer_height:g} layers={len(items)} switches={switches}\n",
             f";LAYERCODE_FINE_TIME:{fine_seconds:.1f}\n"]
    totals = Totals(len(items), seconds, extruded, max_z, fine.info.volumetric, notes)
    opener = {"fine": open_fine, "coarse": open_coarse}

    def text_pass(name):
        return opener[name](parse=False, last_split=indexes[name].last_layer_lines)

    blocks = emit(items, text_pass, indexes, totals, settings, _area(fine.info.filament_diameter))
    return report, blocks


def _at_boundary(plan, z_offset: float):
    """``keep(z)``: is a layer printed at ``z`` topped by a coding boundary (a possible switch)?"""
    import bisect

    bounds = sorted(plan.boundaries())

    def keep(z: float) -> bool:
        t = z - z_offset
        i = bisect.bisect_left(bounds, t - Z_TOL)
        return i < len(bounds) and abs(bounds[i] - t) <= Z_TOL
    return keep


def _switch_seconds(s, lift: float) -> float:
    """Rough time of one switch (retract, lift, prime; the short travel left out)."""
    retract = 0.0 if s.firmware else s.retract_length * 60.0 * (1.0 / s.retract_feed + 1.0 / s.prime_feed)
    return retract + lift * 60.0 / s.z_feed


def _area(diameter):
    return math.pi * diameter * diameter / 4.0 if diameter else None


def splice_lines(fine_lines: Iterable[str], coarse_lines: Iterable[str], plan, *, z_offset: float = 0.0
                 ) -> Iterator[str]:
    """The spliced G-code line by line (see the module docstring). Raises before yielding."""
    fine_lines, coarse_lines = _reiterable(fine_lines), _reiterable(coarse_lines)
    _, blocks = splice_blocks(lambda **kw: read_layers(fine_lines, "the fine slice", **kw),
                              lambda **kw: read_layers(coarse_lines, "the coarse slice", **kw), plan, z_offset)
    return (line for _, pieces in blocks for piece in pieces for line in piece.splitlines(True))


def splice_chunks(fine_chunks: list, coarse_chunks: list, plan, *, z_offset: float = 0.0) -> list:
    """Cura ``gcode_dict`` chunks in, chunks out: ``[header, start, layer 0, …, end]``."""
    _, blocks = splice_blocks(lambda **kw: read_chunks(fine_chunks, "the fine slice", **kw),
                              lambda **kw: read_chunks(coarse_chunks, "the coarse slice", **kw),
                              plan, z_offset)
    return ["".join(lines) for _, lines in blocks]


def write_blocks(output, blocks) -> None:
    with atomic_open(output, "w", newline="\n") as handle:
        for _, lines in blocks:
            handle.writelines(lines)


def splice_files(fine, coarse, plan, output, *, z_offset: float = 0.0) -> SpliceReport:
    """Splice two G-code files into ``output`` (written atomically; nothing left on error)."""
    check_not_input(output, fine, coarse)
    report, blocks = splice_blocks(lambda **kw: open_gcode(fine, **kw), lambda **kw: open_gcode(coarse, **kw),
                                   plan, z_offset)
    write_blocks(output, blocks)
    return report
