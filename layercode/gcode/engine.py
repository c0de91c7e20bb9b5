"""Shared machinery of splice and merge: an index pass over a slice, and the emitter (stdlib only).

Both work in two streaming passes: the first (``index_slice``) records each layer's height,
extrusion and duration and catches every error before anything is written; the second
(``emit``) writes the chosen layers with switches between them. Only a few layers are in
memory at any time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator

from layercode.errors import LayerCodeError
from layercode.gcode.reader import GcodeStream, Layer, SliceInfo
from layercode.gcode.state import Learned, fmt
from layercode.gcode.switch import SwitchSettings, switch_lines

Z_TOL = 2e-3  # mm; CuraEngine writes Z to the µm


@dataclass
class SliceIndex:
    """Per-layer figures of one slice (part-local heights are ``z - z_offset``)."""

    name: str
    info: SliceInfo
    z: list = field(default_factory=list)            # print height of each layer, mm
    numbers: list = field(default_factory=list)
    extruded: list = field(default_factory=list)     # E units per layer
    duration: list = field(default_factory=list)     # seconds per layer
    time_before: list = field(default_factory=list)  # the source's elapsed time at the layer's start
    start_code: list = field(default_factory=list)   # preamble commands (the machine's start G-code)
    first_bbox: tuple | None = None                  # XY box of the first layer's extrusions
    learned: Learned | None = None
    absolute_e: bool = True
    first_z_set_before_extrusion: list = field(default_factory=list)
    # Kept only for layers whose top is a possible switch height (flat memory):
    body_states: dict = field(default_factory=dict)   # layer -> state after its last extrusion
    body_ends: dict = field(default_factory=dict)     # layer -> index after its last extrusion
    end_states: dict = field(default_factory=dict)    # layer -> state at its end (-1: before layer 0)
    last_layer_lines: int | None = None

    @property
    def layer_height(self) -> float | None:
        """The most common layer thickness above the first layer."""
        steps = {}
        for a, b in zip(self.z, self.z[1:]):
            key = round(b - a, 4)
            steps[key] = steps.get(key, 0) + 1
        return max(steps.items(), key=lambda kv: kv[1])[0] if steps else None


def extrusion_bbox(layer: Layer) -> tuple | None:
    """XY box (mm) of a layer's extruding moves (absolute positioning), or None."""
    x, y, e = layer.start.x, layer.start.y, layer.start.e
    absolute_e = layer.start.absolute_e
    lo_x = lo_y = float("inf")
    hi_x = hi_y = float("-inf")
    for line in layer.lines[: layer.body_end]:
        if line.startswith("M82"):
            absolute_e = True
        elif line.startswith("M83"):
            absolute_e = False
        elif line.startswith("G92"):
            for w in line.split(";")[0].split()[1:]:
                if w[0] == "E":
                    e = float(w[1:])
        elif line.startswith(("G0 ", "G1 ")):
            nx, ny, de = x, y, 0.0
            for w in line.split(";")[0].split()[1:]:
                if w[0] == "X":
                    nx = float(w[1:])
                elif w[0] == "Y":
                    ny = float(w[1:])
                elif w[0] == "E":
                    value = float(w[1:])
                    de = value - e if absolute_e else value
                    e = value if absolute_e else e + value
            if de > 0 and (nx != x or ny != y):
                lo_x, hi_x = min(lo_x, x, nx), max(hi_x, x, nx)
                lo_y, hi_y = min(lo_y, y, ny), max(hi_y, y, ny)
            x, y = nx, ny
    return None if lo_x == float("inf") else (lo_x, lo_y, hi_x, hi_y)


def index_slice(stream: GcodeStream, keep_states=None) -> SliceIndex:
    """First pass over a slice: refuses rafts, empty files and truncated files.

    ``keep_states(z)``: for layers printed at ``z`` where it is true, the states a switch needs
    are kept (or a string of flags: ``b`` body state, ``e`` end state, ``n`` body end index), so
    the second pass can copy layers as text.
    """
    stream.timing = stream.info.style != "cura"
    idx = SliceIndex(stream.name, stream.info)
    idx.end_states[-1] = stream.state.copy()
    idx.start_code = [line.split(";")[0].strip() for line in stream.preamble
                      if line[:1] in "GMT" and not line.startswith(("G92", "M10", "M14", "M19", "M82", "M83"))
                      and " E" not in line]
    idx.absolute_e = stream.state.absolute_e
    previous_time = 0.0
    for layer in stream.layers():
        if layer.number < 0:
            raise LayerCodeError(f"{stream.name} has a raft (layer {layer.number})",
                                 "slice without a raft (adhesion type skirt, brim or none)")
        if layer.index == 0:
            idx.first_bbox = extrusion_bbox(layer)
        idx.z.append(layer.z)
        idx.numbers.append(layer.number)
        idx.extruded.append(layer.extruded)
        if layer.time_elapsed is not None:
            idx.duration.append(max(0.0, layer.time_elapsed - previous_time))
            idx.time_before.append(previous_time)
            previous_time = layer.time_elapsed
        else:
            idx.duration.append(layer.move_time)
            idx.time_before.append(previous_time)
            previous_time += layer.move_time
        idx.first_z_set_before_extrusion.append(
            layer.first_z_set >= 0 and (layer.first_extrusion < 0 or layer.first_z_set < layer.first_extrusion))
        wanted = keep_states(layer.z) if keep_states is not None else ""
        if wanted:
            wanted = "ben" if wanted is True else wanted
            if "b" in wanted:
                idx.body_states[layer.index] = layer.body_state()
            if "n" in wanted or "b" in wanted:
                idx.body_ends[layer.index] = layer.body_end
            if "e" in wanted:
                idx.end_states[layer.index] = layer.end
        idx.last_layer_lines = len(layer.lines)
    if not idx.z:
        raise LayerCodeError(f"{stream.name} holds no layers")
    idx.end_states[len(idx.z) - 1] = layer.end
    idx.learned = stream.learned
    return idx


def switch_settings(*indexes: SliceIndex) -> SwitchSettings:
    firmware = any(i.learned.firmware_retraction for i in indexes)
    main = indexes[0].learned
    length = max(i.learned.retract_length for i in indexes)
    hop = max(i.learned.hop for i in indexes)
    return SwitchSettings(firmware=firmware, retract_length=length, retract_feed=main.retract_feed,
                          prime_feed=main.prime_feed, travel_feed=main.travel_feed, z_feed=main.z_feed or 600.0,
                          hop=hop)


@dataclass
class Item:
    """One output layer: layer ``index`` of source ``source``; ``transform`` rebuilds it (merge)."""

    source: str
    index: int
    transform: Callable | None = None
    duration: float = 0.0


def split_header(preamble: list) -> tuple[list, list]:
    """Cura's chunk [0] (the comment header up to ';Generated with') and the start G-code."""
    for i, line in enumerate(preamble[:60]):
        if line.startswith(";Generated with"):
            return preamble[: i + 1], preamble[i + 1:]
    n = 0
    while n < len(preamble) and preamble[n].startswith(";"):
        n += 1
    return preamble[:n], preamble[n:]


@dataclass
class Totals:
    layers: int
    seconds: float
    extruded: float
    max_z: float
    volumetric: bool
    notes: list = field(default_factory=list)   # extra ;LAYERCODE lines for the header


def rewrite_header(lines: list, totals: Totals) -> list:
    out = []
    for line in lines:
        if line.startswith(";TIME:"):
            line = f";TIME:{int(round(totals.seconds))}\n"
        elif line.startswith(";Filament used:") and not totals.volumetric:
            line = f";Filament used: {totals.extruded / 1000.0:.5f}m\n"
        elif line.startswith(";MATERIAL:") and totals.volumetric:
            line = f";MATERIAL:{int(round(totals.extruded))}\n"
        elif line.startswith(";MAXZ:"):
            line = f";MAXZ:{fmt(totals.max_z, 3)}\n"
        elif line.startswith(";LAYER_COUNT:"):
            line = f";LAYER_COUNT:{totals.layers}\n"
        out.append(line)
        if line.startswith(";Generated with"):
            out.extend(totals.notes)
            totals.notes = []
    return out


def rewrite_footer(lines: list, totals: Totals, filament_area: float | None) -> list:
    """PrusaSlicer's footer figures."""
    out = []
    for line in lines:
        if line.startswith("; filament used [mm] =") and not totals.volumetric:
            line = f"; filament used [mm] = {totals.extruded:.2f}\n"
        elif line.startswith("; filament used [cm3] =") and filament_area:
            volume = totals.extruded if totals.volumetric else totals.extruded * filament_area
            line = f"; filament used [cm3] = {volume / 1000.0:.2f}\n"
        elif line.startswith("; estimated printing time"):
            label = line.split("=")[0].rstrip()
            line = f"{label} = {_hms(totals.seconds)}\n"
        elif line.startswith("; total layers count ="):
            line = f"; total layers count = {totals.layers}\n"
        out.append(line)
    return out


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    d, s = divmod(s, 86400)
    h, s = divmod(s, 3600)
    m, s = divmod(s, 60)
    parts = [f"{d}d"] if d else []
    if d or h:
        parts.append(f"{h}h")
    if d or h or m:
        parts.append(f"{m}m")
    parts.append(f"{s}s")
    return " ".join(parts)


def _retime(text: str, elapsed: float, base: float | None, local: float | None) -> str:
    """Rewrite the ``;TIME_ELAPSED:`` lines of a layer's text for its place in the output."""
    key = ";TIME_ELAPSED:"
    pos = text.find(key)
    if pos < 0:
        return text
    pieces = []
    start = 0
    while pos >= 0:
        if pos == 0 or text[pos - 1] == "\n":
            end = text.find("\n", pos)
            end = len(text) if end < 0 else end
            try:
                value = float(text[pos + len(key): end])
            except ValueError:
                value = None
            if value is not None:
                seconds = value - base if base is not None else local
                pieces.append(text[start:pos])
                pieces.append(f"{key}{elapsed + seconds:.6f}")
                start = end
        pos = text.find(key, pos + 1)
    pieces.append(text[start:])
    return "".join(pieces)


class _Cursor:
    """Walks one source's layers forwards on demand."""

    def __init__(self, stream: GcodeStream):
        self.stream = stream
        self._layers = stream.layers()
        self.current: Layer | None = None

    def get(self, index: int) -> Layer:
        while self.current is None or self.current.index < index:
            try:
                self.current = next(self._layers)
            except StopIteration:
                raise LayerCodeError(f"{self.stream.name} changed while it was read (layer {index} is gone)") from None
        if self.current.index != index:
            raise LayerCodeError(f"internal error: layer {index} of {self.stream.name} requested twice")
        return self.current

    def finish(self) -> list:
        for _ in self._layers:
            pass
        return self.stream.epilogue


def emit(items: list, open_source: Callable[[str], GcodeStream], indexes: dict, totals: Totals,
         settings: SwitchSettings, filament_area: float | None = None) -> Iterator[tuple]:
    """Yield ``(kind, lines)`` blocks: ``header``, ``start``, one ``layer`` per item, ``end``."""
    cursors = {}

    def cursor(name):
        if name not in cursors:
            cursors[name] = _Cursor(open_source(name))
        return cursors[name]

    first = cursor(items[0].source)
    header, start = split_header(first.stream.preamble)
    head = rewrite_header(header, totals)
    head.extend(totals.notes)  # no ';Generated with' line (PrusaSlicer): the notes end the header
    totals.notes = []
    yield "header", head
    yield "start", rewrite_header(start, totals)
    cura = first.stream.info.style == "cura"
    elapsed = 0.0

    def fetch(item):
        layer = cursor(item.source).get(item.index)
        return item.transform(layer, start_state(item, layer)) if item.transform else layer

    def body_end(item, layer):
        return layer.body_end if layer.start is not None else indexes[item.source].body_ends[item.index]

    def body_state(item, layer):
        return layer.body_state() if layer.start is not None else indexes[item.source].body_states[item.index]

    def start_state(item, layer):
        return layer.start if layer.start is not None else indexes[item.source].end_states[item.index - 1]

    layer = fetch(items[0])
    for n, item in enumerate(items):
        nxt = items[n + 1] if n + 1 < len(items) else None
        contiguous = (nxt is not None and nxt.source == item.source and nxt.index == item.index + 1
                      and item.transform is None and nxt.transform is None)
        base = indexes[item.source].time_before[item.index] if item.transform is None else None
        out = []
        marker, body = layer.marker_and_body(None if nxt is None or contiguous else max(1, body_end(item, layer)))
        out.append(f";LAYER:{n}\n" if marker.startswith(";LAYER:") else marker)
        local = None if base is not None else item.duration + getattr(layer, "extra_seconds", 0.0)
        out.append(_retime(body, elapsed, base, local))
        elapsed += item.duration + getattr(layer, "extra_seconds", 0.0)
        if nxt is not None and not contiguous:
            a = body_state(item, layer)
            next_layer = fetch(nxt)
            b = start_state(nxt, next_layer)
            keep = b.z < a.z and indexes[nxt.source].first_z_set_before_extrusion[nxt.index]
            if b.z < a.z - Z_TOL and not keep:
                raise LayerCodeError(
                    f"switching to layer {nxt.index} of {nxt.source} would lower Z from {a.z:.3f} to {b.z:.3f} mm")
            lines, seconds = switch_lines(a, b, settings, keep_higher_z=keep)
            out.extend(lines)
            elapsed += seconds
            if cura:
                out.append(f";TIME_ELAPSED:{elapsed:.6f}\n")
            yield "layer", out
            layer = next_layer
            continue
        if nxt is None and item.transform is not None:
            # a rebuilt last layer: go back to the state the source's end G-code expects
            final = indexes[item.source].end_states[len(indexes[item.source].z) - 1]
            lines, seconds = switch_lines(body_state(item, layer), final, settings, keep_higher_z=True)
            out.extend(lines)
            elapsed += seconds
            if cura:
                out.append(f";TIME_ELAPSED:{elapsed:.6f}\n")
        yield "layer", out
        if nxt is not None:
            layer = fetch(nxt)
    epilogue = cursor(items[-1].source).finish()
    for name, c in cursors.items():
        if name != items[-1].source:
            c.finish()
    yield "end", rewrite_footer(epilogue, totals, filament_area)
