"""Streaming G-code reader: preamble, one ``Layer`` per layer marker, epilogue (standard library only).

Cura marks layers with ``;LAYER:n`` (the Z move to layer n is the last travel of layer n−1's
chunk); PrusaSlicer and its descendants with ``;LAYER_CHANGE`` (the Z move opens the layer).
A layer's ``z`` is the height of its first extrusion, so both conventions give the print height.
Only one layer's lines are held at a time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from layercode.errors import LayerCodeError
from layercode.gcode.state import Learned, State, advance

CURA_FLAVORS = {
    "Marlin": False, "Marlin(Volumetric)": True, "UltiGCode": True, "Griffin": False,
    "RepRap": False, "Repetier": False,
}
PRUSA_FLAVORS = ("marlin", "marlin2", "marlinlegacy", "reprap", "reprapfirmware", "repetier", "klipper",
                 "smoothie", "teacup", "sprinter")
PRUSA_KEYS = ("gcode_flavor", "filament_diameter", "use_relative_e_distances", "use_volumetric_e",
              "use_firmware_retraction", "layer_height", "first_layer_height")
MAX_PREAMBLE_CHARS = 64 << 20


@dataclass
class SliceInfo:
    """What a file's comments say about it."""

    slicer: str = "unknown"          # "cura", "prusaslicer" or "unknown"
    style: str = ""                  # "cura" (;LAYER:n) or "prusa" (;LAYER_CHANGE)
    flavor: str | None = None
    volumetric: bool = False
    layer_height: float | None = None
    layer_count: int | None = None   # ;LAYER_COUNT: as written
    filament_diameter: float | None = None
    version: str | None = None
    config: dict = field(default_factory=dict)


@dataclass
class Layer:
    """One layer chunk: ``lines`` start with its marker; ``z`` mm is where it prints."""

    number: int
    index: int                      # 0-based position in the file
    z: float
    lines: list
    start: State
    end: State
    body_end: int                   # lines[:body_end] ends with the layer's last extrusion
    extruded: float
    time_elapsed: float | None
    move_time: float
    first_z_set: int
    first_extrusion: int

    @property
    def has_extrusion(self) -> bool:
        return self.body_end > 0

    def body_state(self) -> State:
        """State right after the layer's last extrusion."""
        if self.end is not None and self.body_end == len(self.lines):
            return self.end.copy()
        st = self.start.copy()
        advance(self.lines[: self.body_end], st)
        return st

    def marker_and_body(self, end: int | None = None) -> tuple:
        """(the marker line, the text of ``lines[1:end]``)."""
        lines = self.lines
        return lines[0], "".join(lines[1:end])


class TextLayer(Layer):
    """A layer of a text-only pass (``parse=False``): its ``lines`` are split from ``text`` only
    when asked for, so layers copied whole (or skipped) are never cut into lines."""

    def __init__(self, index: int, text: str):
        self.number = self.index = index
        self.z = float("nan")
        self.text = text
        self._lines = None
        self.start = self.end = self.time_elapsed = None
        self.body_end = self.first_z_set = self.first_extrusion = -1
        self.extruded = self.move_time = 0.0

    @property
    def lines(self) -> list:
        if self._lines is None:
            self._lines = self.text.splitlines(True)
        return self._lines

    def marker_and_body(self, end: int | None = None) -> tuple:
        if end is None and self._lines is None:
            cut = self.text.find("\n") + 1
            marker = self.text[:cut]
            if cut > 0 and len(marker.splitlines()) == 1:  # no other line break (\f, \x1c, ...) inside
                return marker, self.text[cut:]
        return Layer.marker_and_body(self, end)


def _line_blocks(lines: Iterable[str], size: int = 1 << 15) -> Iterator[str]:
    """Group lines (newlines added where missing) into blocks that end at a line end."""
    group, total = [], 0
    for line in lines:
        if not line.endswith("\n"):
            line += "\n"
        group.append(line)
        total += len(line)
        if total >= size:
            yield "".join(group)
            group, total = [], 0
    if group:
        yield "".join(group)


def _chunk_blocks(chunks: Iterable[str]) -> Iterator[str]:
    for chunk in chunks:
        if chunk:
            yield chunk if chunk.endswith("\n") else chunk + "\n"


MARKERS = {"cura": ";LAYER:", "prusa": ";LAYER_CHANGE"}


class GcodeStream:
    """Reads G-code lazily from text blocks that each end at a line end. ``preamble`` and ``info``
    are ready on construction; ``layers()`` yields each ``Layer``; ``epilogue`` is filled when the
    layers are exhausted. Use ``read_layers``, ``read_chunks`` or ``open_gcode`` to make one."""

    def __init__(self, blocks: Iterable[str], name: str = "G-code", timing: bool = False, on_close=None,
                 parse: bool = True, last_split: int | None = None):
        self.name = name
        self.timing = timing
        self.parse = parse              # False: layers carry their lines only (no states, no z)
        self.last_split = last_split    # text mode: lines of the last layer (the rest is the epilogue)
        self._chunks = self._split(iter(blocks))
        self._on_close = on_close
        self.state = State()
        self.learned = Learned()
        self.info = SliceInfo()
        self.preamble: list = []
        self.epilogue: list = []
        self.layer_total = 0
        self._started = False
        self._read_preamble()

    # --- splitting text into chunks -------------------------------------------------------------
    def _split(self, blocks: Iterator[str]) -> Iterator[str]:
        """The preamble's text, then one text per layer (starting with its marker)."""
        pending = []
        marker = None
        seen = 0
        for block in blocks:
            start = 0
            if marker is None:
                best = None
                for style, m in MARKERS.items():
                    pos = 0 if block.startswith(m) else block.find("\n" + m) + 1
                    if (pos > 0 or block.startswith(m)) and (best is None or pos < best[0]):
                        best = (pos, style)
                if best is None:
                    pending.append(block)
                    seen += len(block)
                    if seen > MAX_PREAMBLE_CHARS:
                        break
                    continue
                start, style = best
                self.info.style = style
                marker = MARKERS[style]
                pending.append(block[:start])
                yield "".join(pending)
                pending = []
            elif block.startswith(marker):
                yield "".join(pending)
                pending = []
            needle = "\n" + marker
            pos = block.find(needle, start)
            while pos >= 0:
                pending.append(block[start: pos + 1])
                yield "".join(pending)
                pending = []
                start = pos + 1
                pos = block.find(needle, start)
            pending.append(block[start:])
        yield "".join(pending)

    def close(self) -> None:
        if self._on_close is not None:
            self._on_close()
            self._on_close = None

    # --- preamble -----------------------------------------------------------------------------
    def _read_preamble(self) -> None:
        text = next(self._chunks, "")
        self.preamble = text.splitlines(True)
        if not self.info.style:
            self.close()
            raise LayerCodeError(
                f"{self.name} has no layer markers (;LAYER:n or ;LAYER_CHANGE)",
                "give G-code written by Cura/CuraEngine or PrusaSlicer (layer comments on)",
            )
        try:
            advance(self.preamble, self.state, self.learned)
        except ValueError as exc:
            self.close()
            raise malformed(self.name, "before the first layer", exc) from None
        try:
            self._parse_header()
        except LayerCodeError:
            self.close()
            raise

    def _parse_header(self) -> None:
        info = self.info
        for line in self.preamble[:400]:
            if line.startswith(";FLAVOR:"):
                info.flavor = line[8:].strip()
            elif line.startswith(";Layer height:"):
                info.layer_height = _float(line[14:])
            elif line.startswith(";LAYER_COUNT:"):
                info.layer_count = int(_float(line[13:]) or 0)
            elif line.startswith(";Generated with Cura_SteamEngine"):
                info.slicer = "cura"
                info.version = line.split()[-1].strip()
            elif line.startswith(";EXTRUDER_TRAIN.0.MATERIAL.DIAMETER:"):
                info.filament_diameter = _float(line.split(":", 1)[1])
            elif line.lower().startswith("; generated by prusaslicer") or line.startswith("; generated by "):
                info.slicer = "prusaslicer" if "prusaslicer" in line.lower() else line[15:].split()[0].lower()
                info.version = line.split()[4] if len(line.split()) > 4 else None
        if info.flavor is not None:
            info.slicer = "cura" if info.slicer == "unknown" else info.slicer
            if info.flavor not in CURA_FLAVORS:
                raise LayerCodeError(
                    f"{self.name}: unknown G-code flavour {info.flavor!r}",
                    f"slice with one of {', '.join(CURA_FLAVORS)}",
                )
            info.volumetric = CURA_FLAVORS[info.flavor]

    def _parse_footer(self) -> None:
        info = self.info
        for line in self.epilogue:
            if line.startswith("; ") and " = " in line:
                key, _, value = line[2:].partition(" = ")
                if key in PRUSA_KEYS:
                    info.config[key] = value.strip()
        cfg = info.config
        if "gcode_flavor" in cfg:
            info.flavor = cfg["gcode_flavor"]
            if info.flavor not in PRUSA_FLAVORS:
                raise LayerCodeError(f"{self.name}: unsupported G-code flavour {info.flavor!r}",
                                     f"use one of {', '.join(PRUSA_FLAVORS)}")
        if cfg.get("use_volumetric_e") == "1":
            info.volumetric = True
        if "filament_diameter" in cfg:
            info.filament_diameter = _float(cfg["filament_diameter"].split(",")[0])
        if "layer_height" in cfg and info.layer_height is None:
            info.layer_height = _float(cfg["layer_height"])

    # --- layers ------------------------------------------------------------------------------
    def _make_layer(self, chunk: list, index: int) -> Layer:
        if not self.parse:
            return Layer(index, index, float("nan"), chunk, None, None, -1, 0.0, None, 0.0, -1, -1)
        start = self.state.copy()
        try:
            stats = advance(chunk, self.state, self.learned, self.timing)
        except ValueError as exc:
            raise malformed(self.name, f"in layer {index}", exc) from None
        marker = chunk[0]
        number = index
        if marker.startswith(";LAYER:"):
            try:
                number = int(marker[7:])
            except ValueError:
                raise LayerCodeError(f"{self.name}: malformed layer marker {marker.strip()!r}") from None
        z = stats.first_z
        if z is None:
            z = stats.z_comment if stats.z_comment is not None else self.state.z
        return Layer(number, index, z, chunk, start, self.state.copy(), stats.last_extrusion + 1, stats.extruded,
                     stats.time_elapsed, stats.move_time, stats.first_z_set, stats.first_extrusion)

    def layers(self) -> Iterator[Layer]:
        if self._started:
            raise RuntimeError("a GcodeStream's layers can be read once")
        self._started = True
        try:
            index = 0
            previous = None
            for text in self._chunks:
                if previous is not None:
                    yield self._make_layer(previous.splitlines(True), index) if self.parse else TextLayer(index, previous)
                    index += 1
                previous = text
            chunk = previous.splitlines(True) if previous else []
            if not chunk:
                raise LayerCodeError(f"{self.name} holds no layers")
            if not chunk[-1].endswith("\n"):
                chunk[-1] += "\n"
            if self.parse or self.last_split is None:
                last, self.epilogue = self._split_last(chunk)
            else:
                last, self.epilogue = chunk[: self.last_split], chunk[self.last_split:]
            layer = self._make_layer(last, index)
            self.layer_total = index + 1
            if self.parse:
                try:
                    advance(self.epilogue, self.state)
                except ValueError as exc:
                    raise malformed(self.name, "after the last layer", exc) from None
                self._parse_footer()
                self._check_complete(layer)
            yield layer
        finally:
            self.close()

    def _split_last(self, chunk: list):
        if self.info.style == "cura":
            for i in range(len(chunk) - 1, 0, -1):
                if chunk[i].startswith(";TIME_ELAPSED:"):
                    return chunk[: i + 1], chunk[i + 1:]
        st = self.state.copy()
        try:
            stats = advance(chunk, st)
        except ValueError as exc:
            raise malformed(self.name, "in the last layer", exc) from None
        cut = stats.last_extrusion + 1 if stats.last_extrusion >= 0 else len(chunk)
        return chunk[:cut], chunk[cut:]

    def _check_complete(self, last: Layer) -> None:
        count = self.info.layer_count
        if count is not None and self.layer_total < count:
            raise LayerCodeError(
                f"{self.name} is truncated: ;LAYER_COUNT:{count} but only {self.layer_total} layers",
                "slice again or copy the whole file",
            )
        if self.info.slicer == "cura" and count is not None and last.time_elapsed is None:
            raise LayerCodeError(f"{self.name} is truncated: its last layer ends without ;TIME_ELAPSED",
                                 "slice again or copy the whole file")
        if self.info.slicer == "prusaslicer" and not any(l.startswith("; filament used") for l in self.epilogue):
            raise LayerCodeError(f"{self.name} is truncated: no '; filament used' footer after the last layer",
                                 "slice again or copy the whole file")


def malformed(name: str, where: str, exc: ValueError) -> LayerCodeError:
    """The error for a number G-code cannot hold (``float()`` refused it)."""
    return LayerCodeError(f"{name}: a malformed number {where} ({exc})",
                          "export the G-code again from the slicer; the file may be damaged")


def _float(text: str):
    try:
        return float(text.strip().rstrip("m"))
    except ValueError:
        return None


def read_layers(lines: Iterable[str], name: str = "G-code", timing: bool = False, **options) -> GcodeStream:
    """A ``GcodeStream`` over any iterable of lines (newlines added where missing)."""
    return GcodeStream(_line_blocks(lines), name=name, timing=timing, **options)


def read_chunks(chunks: Iterable[str], name: str = "G-code", timing: bool = False, **options) -> GcodeStream:
    """A ``GcodeStream`` over Cura-style chunks (strings of whole lines, e.g. ``gcode_dict``)."""
    return GcodeStream(_chunk_blocks(chunks), name=name, timing=timing, **options)


def lines_of_chunks(chunks: Iterable[str]) -> Iterator[str]:
    """Lines of Cura-style G-code chunks (each chunk a string of several lines)."""
    for chunk in chunks:
        for line in chunk.splitlines(True):
            yield line if line.endswith("\n") else line + "\n"


def check_gcode_file(path) -> None:
    """Refuse missing, empty or binary files before reading them as text."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(65536)
    except FileNotFoundError:
        raise LayerCodeError(f"G-code file {path} does not exist", "check the path") from None
    except OSError as exc:
        raise LayerCodeError(f"cannot read {path}: {exc.strerror}") from None
    if not head.strip():
        raise LayerCodeError(f"{path} is empty", "slice the part again")
    if head.startswith(b"PK") or head.startswith(b"\x1f\x8b") or head.startswith(b"GCDE") or b"\0" in head:
        raise LayerCodeError(
            f"{path} is not a text G-code file (binary data: compressed, UFP or binary G-code?)",
            "export plain-text .gcode",
        )


def _file_blocks(handle, size: int = 1 << 20) -> Iterator[str]:
    while True:
        block = handle.read(size)
        if not block:
            return
        if not block.endswith("\n"):
            block += handle.readline()
        yield block


def open_gcode(path, timing: bool = False, **options) -> GcodeStream:
    """A ``GcodeStream`` reading the file at ``path`` (closed when the layers are exhausted).
    ``options``: ``parse=False`` for a text-only pass (see ``GcodeStream``)."""
    check_gcode_file(path)
    handle = open(path, encoding="utf-8", errors="replace", newline=None)
    return GcodeStream(_file_blocks(handle), name=os.fspath(path), timing=timing, on_close=handle.close, **options)
