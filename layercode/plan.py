"""The layer plan: which coding layer each height of the part belongs to (standard library only).

Heights are millimetres in part-local coordinates along the print axis: 0 is the part's lowest
point. Copies of the string are stacked from the bottom and share their markers:
``[N] 1 1 <data> <guard> [N] 1 1 <data> <guard> [N]``; the boundaries sit on the grid
``anchor_mm + u·h`` and the last marker is stretched to the top of the part.
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import asdict, dataclass, field

from layercode import codec
from layercode.atomic import write_text
from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat, encode_payload

FORMAT = "layercode-plan"
VERSION = 2  # 2: the CRCs invert part of their result (layercode.payload)
AXES = ("x", "y", "z")
COLORS = ("black", "white")
GRID_TOL = 1e-6  # mm
MIN_H_MM = 0.01  # no printer prints layers thinner than 10 µm


@dataclass(frozen=True)
class CodingLayer:
    """One coding layer: ``start``/``end`` in mm, its colour, thickness in units of h and role."""

    start: float
    end: float
    color: str
    units: float
    role: str  # "marker", "guard" or "data"

    @property
    def thickness(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class Printing:
    """Printing layer heights: fine ``h0`` (black), coarse ``h1 = k·h0`` (white), first layer."""

    h0: float
    k: int
    first_layer: float

    @property
    def h1(self) -> float:
        return self.h0 * self.k


@dataclass
class LayerPlan:
    axis: str
    height_mm: float
    h_mm: float
    M: float
    N: float
    anchor_mm: float
    payload: dict
    code_bits: str
    copies: int
    first_color: str
    layers: list[CodingLayer]
    printing: Printing | None = None
    _starts: list[float] = field(default_factory=list, repr=False, compare=False)

    def __post_init__(self):
        self._starts = [layer.start for layer in self.layers]

    # --- queries ---------------------------------------------------------------------------
    def layer_index_at(self, z: float) -> int:
        """Index of the coding layer holding height ``z`` (clamped to the part)."""
        return max(0, min(len(self.layers) - 1, bisect.bisect_right(self._starts, z) - 1))

    def color_at(self, z: float) -> str:
        return self.layers[self.layer_index_at(z)].color

    def boundaries(self) -> list[float]:
        """Heights (mm) where the colour changes, bottom to top."""
        return [layer.end for layer in self.layers[:-1]]

    def payload_format(self) -> PayloadFormat:
        return PayloadFormat(**self.payload_format_fields())

    def payload_format_fields(self) -> dict:
        return {k: self.payload[k] for k in ("bits", "check", "ecc_symbols")}

    def decode_options(self) -> dict:
        """What a decoder may take from the plan: the payload format (its length is then a
        hint) and N; M is left to be measured."""
        return {**self.payload_format_fields(), "N": self.N}

    # --- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "axis": self.axis,
            "height_mm": self.height_mm,
            "h_mm": self.h_mm,
            "M": self.M,
            "N": self.N,
            "anchor_mm": self.anchor_mm,
            "payload": dict(self.payload),
            "code_bits": self.code_bits,
            "copies": self.copies,
            "first_color": self.first_color,
            "printing": asdict(self.printing) if self.printing else None,
            "layers": [asdict(layer) for layer in self.layers],
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    def save(self, path) -> None:
        write_text(path, self.to_json() + "\n")

    @classmethod
    def from_dict(cls, data: dict) -> "LayerPlan":
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise LayerCodeError("not a LayerCode plan (no \"format\": \"layercode-plan\")",
                                 "make one with `layercode plan MESH --id N --json` or `layercode encode`")
        if data.get("version") != VERSION:
            raise LayerCodeError(f"plan version {data.get('version')} is not supported (this is version {VERSION})",
                                 "make the plan again with this version of layercode")
        try:
            printing = Printing(**data["printing"]) if data.get("printing") else None
            layers = [CodingLayer(**layer) for layer in data["layers"]]
            plan = cls(
                axis=data["axis"], height_mm=float(data["height_mm"]), h_mm=float(data["h_mm"]),
                M=float(data["M"]), N=float(data["N"]), anchor_mm=float(data["anchor_mm"]),
                payload=dict(data["payload"]), code_bits=str(data["code_bits"]), copies=int(data["copies"]),
                first_color=data["first_color"], layers=layers, printing=printing,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise LayerCodeError(f"the plan is incomplete or malformed ({type(exc).__name__}: {exc})",
                                 "make it again with `layercode plan MESH --id N -o PLAN.json`") from None
        validate(plan)
        return plan

    @classmethod
    def from_json(cls, text: str) -> "LayerPlan":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LayerCodeError(f"the plan is not valid JSON ({exc})", "give a plan written by "
                                 "`layercode plan … -o PLAN.json` or `layercode encode`") from None
        return cls.from_dict(data)

    @classmethod
    def load(cls, path) -> "LayerPlan":
        hint = "give a plan written by `layercode plan … -o PLAN.json` or `layercode encode`"
        try:
            with open(path, encoding="utf-8") as handle:
                text = handle.read()
        except FileNotFoundError:
            raise LayerCodeError(f"plan file {path} does not exist", "check the path") from None
        except IsADirectoryError:
            raise LayerCodeError(f"plan {path} is a folder, not a file", hint) from None
        except OSError as exc:
            raise LayerCodeError(f"cannot read plan {path}: {exc.strerror}", hint) from None
        except UnicodeDecodeError:
            raise LayerCodeError(f"plan {path} is not a text file (binary data)", hint) from None
        if not text.strip():
            raise LayerCodeError(f"plan {path} is empty", hint)
        try:
            return cls.from_json(text)
        except LayerCodeError as exc:
            raise LayerCodeError(f"plan {path}: {exc.message}", exc.hint) from None


def validate(plan: LayerPlan) -> None:
    """Check a plan's layers are contiguous, alternate colours and cover the part."""
    if plan.axis not in AXES:
        raise LayerCodeError(f"unknown axis {plan.axis!r}", "use x, y or z")
    if not plan.layers:
        raise LayerCodeError("the plan has no layers")
    if abs(plan.layers[0].start) > GRID_TOL or abs(plan.layers[-1].end - plan.height_mm) > GRID_TOL:
        raise LayerCodeError("the plan's layers do not cover the part from 0 to its height")
    for a, b in zip(plan.layers, plan.layers[1:]):
        if abs(a.end - b.start) > GRID_TOL or a.color == b.color:
            raise LayerCodeError(f"the plan's layers at {a.end:.4f} mm are not contiguous and alternating")
    for layer in plan.layers:
        if layer.color not in COLORS or layer.end <= layer.start:
            raise LayerCodeError(f"bad coding layer {layer}")


def check_h(h: float) -> None:
    """Refuse a baseline thickness ``h`` (mm) that is not a number, not positive or unprintably thin."""
    if not (h > 0 and math.isfinite(h)):
        raise LayerCodeError(f"h must be a positive number of mm (got {h})", "e.g. --h 0.4")
    if h < MIN_H_MM:
        raise LayerCodeError(f"h = {h:g} mm is thinner than any printer's layers (at least {MIN_H_MM} mm)",
                             "give a larger h, or --copies to let h follow from the part's height")


def check_copies(copies: int) -> None:
    if copies < 1:
        raise LayerCodeError(f"copies must be at least 1 (got {copies})", "e.g. --copies 2")


def copy_layout(code_bits: str, M: float, N: float) -> list[tuple[float, str]]:
    """(units, role) of one copy without its end marker (copies share markers)."""
    units = codec.encode_units(code_bits, M, N)[:-1]
    roles = ["marker", "guard", "guard"] + ["data"] * len(code_bits) + ["guard"]
    return list(zip(units, roles))


def _shortfall(height: float, need_units: float, h: float, bits: int, M: float, N: float,
               anchor: float, quantum: float | None) -> LayerCodeError:
    need = anchor + need_units * h
    fit_h = (height - anchor) / need_units
    if quantum:
        fit_h = math.floor(fit_h / quantum + 1e-9) * quantum
    fit_bits = codec.capacity_bits(max(height - anchor, 1e-9), h, M, N)
    what = f"h ≤ {fit_h:.4g} mm" if fit_h > 0 else "no h on this printing grid"
    return LayerCodeError(
        f"the part is {height:.3f} mm along the print axis but this {bits}-bit tag at "
        f"h = {h:.4g} mm needs {need:.3f} mm ({need - height:.3f} mm short)",
        f"at this height {what} fits the tag, or at h = {h:.4g} mm at most {fit_bits} code bits",
    )


def make_plan(
    height_mm: float,
    payload_id: int,
    fmt: PayloadFormat = PayloadFormat(),
    *,
    h: float | None = None,
    copies: int | None = None,
    M: float = codec.DEFAULT_M,
    N: float = codec.DEFAULT_N,
    axis: str = "z",
    anchor_mm: float = 0.0,
    printing: Printing | None = None,
    first_color: str = "black",
) -> LayerPlan:
    """Plan coding layers for a part ``height_mm`` tall along ``axis``.

    Give either ``h`` (baseline thickness, mm; as many copies as fit) or ``copies`` (h as large
    as fits). With ``printing``, boundaries must land on both printing grids: h becomes a
    multiple of h1 and the grid is anchored at the first layer's top.
    """
    codec.check_parameters(M, N)
    if axis not in AXES:
        raise LayerCodeError(f"unknown axis {axis!r}", "use x, y or z")
    if first_color not in COLORS:
        raise LayerCodeError(f"first colour must be black or white (got {first_color!r})")
    if not (height_mm > 0 and math.isfinite(height_mm)):
        raise LayerCodeError(f"the part has no finite extent along {axis} ({height_mm} mm)",
                             "check the mesh: it must have a size along the print axis")
    if (h is None) == (copies is None):
        raise LayerCodeError("give either h or a number of copies")
    quantum = None
    if printing:
        if not (MIN_H_MM <= printing.h0 < math.inf and printing.k >= 2 and 0 < printing.first_layer < math.inf):
            raise LayerCodeError(
                f"printing heights must be finite with h0 ≥ {MIN_H_MM} mm, k ≥ 2 and a positive first layer "
                f"(got h0 = {printing.h0}, k = {printing.k}, first layer {printing.first_layer})",
                "e.g. h0 = 0.1 mm, k = 3, first layer 0.3 mm")
        anchor_mm = printing.first_layer
        quantum = printing.h1
    code_bits = encode_payload(payload_id, fmt)
    layout = copy_layout(code_bits, M, N)
    unit_per_copy = sum(u for u, _ in layout)
    usable = height_mm - anchor_mm
    if copies is not None:
        check_copies(copies)
        h = usable / (copies * unit_per_copy + N)
        if quantum:
            h = math.floor(h / quantum + 1e-9) * quantum
        if h <= 0 or usable <= 0:
            raise _shortfall(height_mm, copies * unit_per_copy + N, quantum or h or 1.0, len(code_bits),
                             M, N, anchor_mm, quantum)
        if h < MIN_H_MM:
            fit = max(0, math.floor((usable / MIN_H_MM - N) / unit_per_copy + 1e-9))
            raise LayerCodeError(
                f"{copies} copies of this {len(code_bits)}-bit tag need coding layers of h = {h * 1000:.3g} µm, "
                f"thinner than any printer's layers (at least {MIN_H_MM} mm)",
                f"at most {fit} copies fit this {height_mm:.3f} mm part" if fit else
                "the part is too short for this tag; use fewer ID bits or a taller part")
    else:
        check_h(h)
        if quantum:
            ratio = h / quantum
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise LayerCodeError(
                    f"h = {h} mm is not a multiple of the coarse layer height h1 = {quantum:.4g} mm",
                    f"coding-layer boundaries must land on both printing grids; try h = "
                    f"{max(1, round(ratio)) * quantum:.4g} mm",
                )
        copies = math.floor((usable / h - N) / unit_per_copy + 1e-9)
        if copies < 1:
            raise _shortfall(height_mm, unit_per_copy + N, h, len(code_bits), M, N, anchor_mm, quantum)
    for u, _ in layout:
        if printing and abs(u * h / quantum - round(u * h / quantum)) > 1e-6:
            raise LayerCodeError(
                f"M = {M} and N = {N} make layers of {u}·h, off the printing grid of h1 = {quantum:.4g} mm",
                "use whole-number M and N with the layer-height method",
            )

    layers: list[CodingLayer] = []
    color = first_color
    position = 0.0  # units of h above the anchor
    other = {"black": "white", "white": "black"}
    for _ in range(copies):
        for u, role in layout:
            start = 0.0 if not layers else layers[-1].end
            end = anchor_mm + (position + u) * h
            layers.append(CodingLayer(round(start, 9), round(end, 9), color, u, role))
            position += u
            color = other[color]
    start = layers[-1].end
    layers.append(CodingLayer(round(start, 9), round(height_mm, 9), color, (height_mm - start) / h, "marker"))
    plan = LayerPlan(
        axis=axis, height_mm=height_mm, h_mm=h, M=M, N=N, anchor_mm=anchor_mm,
        payload={"id": payload_id, **fmt.to_dict()}, code_bits=code_bits, copies=copies,
        first_color=first_color, layers=layers, printing=printing,
    )
    validate(plan)
    if printing:
        check_printing_grid(plan)
    return plan


def check_printing_grid(plan: LayerPlan) -> None:
    """Every boundary must land on the fine and the coarse printing grid."""
    p = plan.printing
    if p is None:
        return
    for z in plan.boundaries():
        for step, name in ((p.h0, "fine"), (p.h1, "coarse")):
            n = (z - p.first_layer) / step
            if n < -GRID_TOL or abs(n - round(n)) > 1e-6:
                raise LayerCodeError(
                    f"the boundary at {z:.4f} mm is not on the {name} printing grid "
                    f"(first layer {p.first_layer} mm + n × {step:.4g} mm)",
                    "choose h as a multiple of h1 = k·h0",
                )
