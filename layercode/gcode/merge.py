"""Coarse layers from a fine slice alone (standard library only).

Where only the fine slice (h0) exists, every white coding layer is rebuilt from it: each coarse
layer of h1 = k·h0 reuses the toolpath of the fine layer nearest its middle, printed at the
coarse layer's top with k times the extrusion; the feedrate of an extrusion is lowered where
the volumetric flow would pass ``max_flow`` (mm³/s). Retractions and primes are kept as they are.

Where this differs from a true coarse slice: the outline is the fine layer's (sliced at that
layer's height, not the coarse layer's middle), so slopes step in k-layer stairs; top/bottom skin
and infill are the fine slice's choices for that layer (a coarse slice counts skin layers anew);
the first fine layer above a white coding layer prints on a k× thicker layer below it exactly as
a true coarse slice would; line widths are the fine slice's, with k× the height; and the slower
capped moves lengthen the layer (the fine slice's layer time is kept otherwise).
"""

from __future__ import annotations

import math
from typing import Iterable, Iterator

from layercode.atomic import check_not_input
from layercode.errors import LayerCodeError
from layercode.gcode.engine import Z_TOL, Item, Totals, emit, index_slice, switch_settings
from layercode.gcode.reader import open_gcode, read_chunks, read_layers
from layercode.gcode.splice import (SpliceReport, _reiterable, _resolve_plan, _tops, check_heights,
                                    write_blocks)
from layercode.gcode.thicken import Thicken

DEFAULT_MAX_FLOW = 12.0  # mm³/s, a common 0.4 mm hot end
DEFAULT_FILAMENT_DIAMETER = 1.75


def pick_fine_layers(fine_tops: list, plan, h0: float, k: int) -> list:
    """Items for the output: fine layers in black coding layers; for each coarse layer of a white
    coding layer an item ``(fine index, coarse top)`` with the fine layer nearest its middle."""
    h1 = h0 * k
    items = []
    cur = 0.0
    i = 0
    n = len(fine_tops)
    for ci, coding in enumerate(plan.layers):
        last = ci == len(plan.layers) - 1
        while i < n and fine_tops[i] <= cur + Z_TOL:
            i += 1
        if i >= n:
            raise LayerCodeError(f"the fine slice ends at {fine_tops[-1]:.3f} mm, below the coding layer at "
                                 f"{cur:.3f} mm", "the model is too short for this plan")
        bottom = fine_tops[i - 1] if i > 0 else 0.0
        if abs(bottom - cur) > Z_TOL:
            raise LayerCodeError(f"the switch height {cur:.3f} mm is not a layer top of the fine slice")
        if coding.color == "black":
            while i < n and (last or fine_tops[i] <= coding.end + Z_TOL):
                items.append(("fine", i, None))
                cur = fine_tops[i]
                i += 1
            continue
        end = fine_tops[-1] if last else coding.end
        count = (end - cur) / h1
        whole = round(count)
        if not last and abs(count - whole) > 1e-3:
            raise LayerCodeError(
                f"the white coding layer {cur:.3f}–{coding.end:.3f} mm is not a whole number of coarse layers "
                f"of {h1:g} mm", "make the plan with printing heights h0 and k (plan --h0/--k)")
        for m in range(int(whole)):
            top = cur + h1
            middle = top - h1 / 2
            best = None
            first = i
            while i < n and fine_tops[i] <= top + Z_TOL:
                centre = fine_tops[i] - h0 / 2
                if best is None or abs(centre - middle) < abs(fine_tops[best] - h0 / 2 - middle) - 1e-9:
                    best = i
                i += 1
            if best is None:
                raise LayerCodeError(f"no fine layer between {cur:.3f} and {top:.3f} mm")
            bottom = fine_tops[first - 1] if first > 0 else 0.0
            if i - first == 1 and abs(fine_tops[best] - bottom - h1) <= Z_TOL:
                items.append(("fine", best, None))  # already a coarse-thick layer (a first layer of h1)
            else:
                items.append(("coarse", best, top))
            cur = top
    return items


def merge_blocks(open_fine, plan, *, z_offset: float = 0.0, max_flow: float | None = DEFAULT_MAX_FLOW,
                 filament_diameter: float | None = None):
    """Pass 1 now; returns ``(report, blocks)`` like ``splice_blocks``."""
    plan = _resolve_plan(plan)
    fine = index_slice(open_fine(), _keep_for_merge(plan, z_offset))
    h0 = fine.layer_height
    if h0 is None:
        raise LayerCodeError("a slice with a single layer cannot be merged", "slice a taller part")
    p = plan.printing
    if p is None:
        raise LayerCodeError("the plan has no printing heights (h0, k)", "make the plan with --h0 and --k")
    if abs(h0 - p.h0) > Z_TOL:
        raise LayerCodeError(f"the plan's fine layer height is {p.h0:g} mm but the slice has {h0:g} mm",
                             "slice at the plan's h0, or plan with this slice's layer height")
    if abs(fine.z[0] - z_offset - p.first_layer) > Z_TOL:
        raise LayerCodeError(f"the plan's first layer is {p.first_layer:g} mm but the slice's is "
                             f"{fine.z[0] - z_offset:g} mm", "slice with the plan's first-layer height")
    if max_flow is not None and max_flow <= 0:
        raise LayerCodeError(f"--max-flow must be positive (got {max_flow})")
    check_heights(fine, plan, z_offset, "fine slice", h0)
    tops = _tops(fine, z_offset)
    picks = pick_fine_layers(tops, plan, h0, p.k)
    diameter = filament_diameter or fine.info.filament_diameter or DEFAULT_FILAMENT_DIAMETER
    area = 1.0 if fine.info.volumetric else math.pi * diameter * diameter / 4.0
    items = []
    for kind, index, top in picks:
        if kind == "fine":
            items.append(Item("fine", index, None, fine.duration[index]))
        else:
            dz = top + z_offset - fine.z[index]
            items.append(Item("fine", index, Thicken(dz, p.k, max_flow, area, fine.body_ends.get(index)),
                              fine.duration[index]))
    settings = switch_settings(fine)
    switches = sum(1 for a, b in zip(items, items[1:]) if (a.transform is None) != (b.transform is None))
    coarse = sum(1 for it in items if it.transform is not None)
    extruded = sum(fine.extruded[it.index] * (p.k if it.transform else 1) for it in items)
    last = items[-1]
    max_z = fine.z[last.index] + (last.transform.dz if last.transform else 0.0)
    fine_seconds = sum(fine.duration)
    seconds = sum(it.duration for it in items)
    report = SpliceReport(layers=len(items), fine_layers=len(items) - coarse, coarse_layers=coarse,
                          switches=switches, seconds=seconds, fine_seconds=fine_seconds, extruded=extruded,
                          max_z=max_z)
    notes = [f";LAYERCODE:merge id={plan.payload.get('id')} fine_h={h0:g} k={p.k} layers={len(items)} "
             f"max_flow={max_flow}\n", f";LAYERCODE_FINE_TIME:{fine_seconds:.1f}\n"]
    totals = Totals(len(items), seconds, extruded, max_z, fine.info.volumetric, notes)
    return report, emit(items, lambda name: open_fine(parse=False, last_split=fine.last_layer_lines), {"fine": fine},
                        totals, settings, None if fine.info.volumetric else area)


def _keep_for_merge(plan, z_offset: float):
    """``keep(z)`` for the first pass: layers topped by a coding boundary, and the layers just
    below the fine layers a coarse layer may copy (their end state is the copy's start)."""
    import bisect

    tops = list(plan.boundaries())
    ends, picks = [], []
    p = plan.printing
    if p is not None:
        h0, h1 = p.h0, p.h1
        tops.append(p.first_layer)
        for ci, coding in enumerate(plan.layers):
            if coding.color != "white":
                continue
            end = plan.height_mm + h1 if ci == len(plan.layers) - 1 else coding.end
            t = coding.start + h1
            while t <= end + Z_TOL:
                middle = t - h1 / 2
                candidates = [t - h1 + h0 * (j + 1) for j in range(p.k)]
                best = min(abs(c - h0 / 2 - middle) for c in candidates)
                chosen = [c for c in candidates if abs(c - h0 / 2 - middle) <= best + 1e-9]
                ends += [c - h0 for c in chosen]
                picks += chosen
                t += h1
    tops.sort()
    ends.sort()
    picks.sort()

    def near(values, local):
        i = bisect.bisect_left(values, local - Z_TOL)
        return i < len(values) and abs(values[i] - local) <= Z_TOL

    def keep(z: float):
        local = z - z_offset
        if near(tops, local):
            return True
        return ("e" if near(ends, local) else "") + ("n" if near(picks, local) else "")
    return keep


def merge_lines(lines: Iterable[str], plan, *, z_offset: float = 0.0, max_flow: float | None = DEFAULT_MAX_FLOW,
                filament_diameter: float | None = None) -> Iterator[str]:
    lines = _reiterable(lines)
    _, blocks = merge_blocks(lambda **kw: read_layers(lines, "the fine slice", **kw), plan, z_offset=z_offset,
                             max_flow=max_flow, filament_diameter=filament_diameter)
    return (line for _, pieces in blocks for piece in pieces for line in piece.splitlines(True))


def merge_chunks(chunks: list, plan, *, z_offset: float = 0.0, max_flow: float | None = DEFAULT_MAX_FLOW,
                 filament_diameter: float | None = None) -> list:
    _, blocks = merge_blocks(lambda **kw: read_chunks(chunks, "the fine slice", **kw), plan,
                             z_offset=z_offset, max_flow=max_flow, filament_diameter=filament_diameter)
    return ["".join(chunk) for _, chunk in blocks]


def merge_file(path, plan, output, *, z_offset: float = 0.0, max_flow: float | None = DEFAULT_MAX_FLOW,
               filament_diameter: float | None = None) -> SpliceReport:
    check_not_input(output, path)
    report, blocks = merge_blocks(lambda **kw: open_gcode(path, **kw), plan, z_offset=z_offset, max_flow=max_flow,
                                  filament_diameter=filament_diameter)
    write_blocks(output, blocks)
    return report
