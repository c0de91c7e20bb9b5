"""What the plugin does between Cura and the G-code engine, without Cura (standard library only).

Everything here is a plain function of plain values, so it is tested outside Cura: reading the
LayerCode settings, making the layer plan, building and running the CuraEngine command line for
the coarse slice, cutting its G-code into Cura's list of chunks and splicing.
Lengths are millimetres.
"""

from __future__ import annotations

import os
import struct
import subprocess
import tempfile
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat
from layercode.plan import LayerPlan, Printing, make_plan

MARKER = ";LAYERCODE_EMBEDDED"
GRID_TOL = 1e-6
ENGINE_TIMEOUT_S = 600


@dataclass(frozen=True)
class TagSettings:
    """The values of the plugin's ``layercode_*`` settings."""

    enabled: bool
    id: int
    bits: int
    check: str
    ecc: int
    h0: float
    k: int
    M: float
    N: float
    layout: str  # "copies" or "h"
    copies: int
    h: float

    def payload_format(self) -> PayloadFormat:
        return PayloadFormat(bits=self.bits, check=self.check, ecc_symbols=self.ecc)


SETTING_KEYS = {
    "enabled": "layercode_enabled", "id": "layercode_id", "bits": "layercode_bits",
    "check": "layercode_check", "ecc": "layercode_ecc", "h0": "layercode_h0", "k": "layercode_k",
    "M": "layercode_M", "N": "layercode_N", "layout": "layercode_layout",
    "copies": "layercode_copies", "h": "layercode_h",
}
_TYPES = {"enabled": bool, "id": int, "bits": int, "check": str, "ecc": int, "h0": float, "k": int,
          "M": float, "N": float, "layout": str, "copies": int, "h": float}


def read_tag_settings(get: Callable[[str], Any]) -> TagSettings:
    """Read the settings through ``get(setting_key) -> value`` (e.g. a Cura stack's getProperty)."""
    values = {}
    for field, key in SETTING_KEYS.items():
        raw = get(key)
        if raw is None:
            raise LayerCodeError(f"the setting {key} is missing",
                                 "re-install the LayerCode plugin and restart Cura")
        try:
            values[field] = _TYPES[field](raw) if _TYPES[field] is not bool else _as_bool(raw)
        except (TypeError, ValueError):
            raise LayerCodeError(f"the setting {key} has the value {raw!r}, not a {_TYPES[field].__name__}") from None
    return TagSettings(**values)


def _as_bool(value: Any) -> bool:
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes", "on")
    return bool(value)


def tag_plan(tag: TagSettings, height_mm: float, layer_height: float, first_layer: float) -> LayerPlan:
    """The layer plan for a part ``height_mm`` tall sliced at ``layer_height`` (first layer ``first_layer``).

    Raises LayerCodeError saying what fits when the part is too short for the tag.
    """
    if abs(tag.h0 - layer_height) > GRID_TOL:
        raise LayerCodeError(
            f"the model was sliced at a layer height of {layer_height:g} mm but LayerCode's h0 is {tag.h0:g} mm",
            f"set Layer Height to {tag.h0:g} mm (or h0 to {layer_height:g} mm) and slice again",
        )
    if tag.k < 2:
        raise LayerCodeError(f"the coarse multiple k must be at least 2 (got {tag.k})")
    printing = Printing(h0=tag.h0, k=tag.k, first_layer=first_layer)
    fmt = tag.payload_format()
    common = dict(M=tag.M, N=tag.N, printing=printing)
    if tag.layout == "h":
        return make_plan(height_mm, tag.id, fmt, h=tag.h, **common)
    if tag.layout != "copies":
        raise LayerCodeError(f"unknown layout {tag.layout!r}", "choose copies or h")
    return make_plan(height_mm, tag.id, fmt, copies=tag.copies, **common)


def describe_plan(plan: LayerPlan) -> str:
    """One line for the user: what was embedded."""
    p = plan.payload
    copies = f"{plan.copies} cop{'y' if plan.copies == 1 else 'ies'}"
    return (f"tag {p['id']} ({p['bits']} ID bits, check {p['check']}, {len(plan.code_bits)} code bits), "
            f"{copies}, h = {plan.h_mm:g} mm, {len(plan.layers)} coding layers")


def unsupported_reason(values: Dict[str, Any]) -> Optional[str]:
    """Why the layer-height method cannot work with these (evaluated global) settings, or None."""
    if _as_bool(values.get("adaptive_layer_height_enabled", False)):
        return "Adaptive Layers is on; LayerCode needs a fixed layer height (turn Adaptive Layers off)"
    if str(values.get("adhesion_type", "")) == "raft":
        return "the build plate adhesion is a raft, which moves the part off the layer grid (use a brim or skirt)"
    if str(values.get("print_sequence", "")) == "one_at_a_time":
        return "Print Sequence is one-at-a-time; LayerCode needs all models printed together"
    if _as_bool(values.get("magic_spiralize", False)):
        return "Spiralize Outer Contour (vase mode) has no separate layers to code"
    return None


# --- the coarse slice with the CuraEngine command line --------------------------------------------

def setting_text(value: Any) -> str:
    """A setting value as Cura sends it to CuraEngine (``str(value)``)."""
    return str(value)


def engine_command(engine: str, definition: str, global_settings: Dict[str, Any],
                   extruder_settings: Sequence[Dict[str, Any]],
                   meshes: Sequence[Tuple[str, Dict[str, Any]]], output: str) -> List[str]:
    """``CuraEngine slice`` arguments: global settings, then each extruder's, then each mesh and its own.

    ``definition`` is fdmprinter.def.json (defaults for anything not given), ``meshes`` are
    (STL path, per-mesh settings) in CuraEngine coordinates.
    """
    args = [engine, "slice", "-v", "-j", definition]
    for key, value in global_settings.items():
        args += ["-s", f"{key}={setting_text(value)}"]
    for nr, settings in enumerate(extruder_settings):
        args.append(f"-e{nr}")
        for key, value in settings.items():
            args += ["-s", f"{key}={setting_text(value)}"]
    for path, settings in meshes:
        nr = int(float(settings.get("extruder_nr", 0) or 0))
        args += [f"-e{nr}", "-l", path]
        for key, value in settings.items():
            args += ["-s", f"{key}={setting_text(value)}"]
    args += ["-o", output]
    return args


def engine_environment(definition_dirs: Iterable[str]) -> Dict[str, str]:
    """The environment CuraEngine needs to find the extruder definitions (``CURA_ENGINE_SEARCH_PATH``)."""
    env = dict(os.environ)
    env["CURA_ENGINE_SEARCH_PATH"] = os.pathsep.join(d for d in definition_dirs if d)
    return env


def run_engine(args: List[str], env: Dict[str, str], timeout_s: float = ENGINE_TIMEOUT_S) -> str:
    """Run CuraEngine; return the G-code it wrote to the ``-o`` file."""
    output = args[args.index("-o") + 1]
    try:
        done = subprocess.run(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              timeout=timeout_s, check=False)
    except FileNotFoundError:
        raise LayerCodeError(f"CuraEngine was not found at {args[0]}",
                             "check Preferences > General > backend location, or reinstall Cura") from None
    except subprocess.TimeoutExpired:
        raise LayerCodeError(f"the coarse slice took longer than {timeout_s:g} s and was stopped") from None
    if done.returncode != 0 or not os.path.isfile(output) or os.path.getsize(output) == 0:
        tail = done.stderr.decode("utf-8", "replace").strip().splitlines()[-5:]
        raise LayerCodeError(f"CuraEngine failed on the coarse slice (exit {done.returncode}): " + " | ".join(tail))
    with open(output, encoding="utf-8", errors="replace") as handle:
        return handle.read()


def binary_stl(triangles: Sequence[Sequence[float]]) -> bytes:
    """A binary STL of triangles given as flat vertex rows (x, y, z), three rows per triangle."""
    count = len(triangles) // 3
    parts = [b"LayerCode coarse slice".ljust(80, b"\0"), struct.pack("<I", count)]
    for i in range(count):
        a, b, c = triangles[3 * i: 3 * i + 3]
        parts.append(struct.pack("<12fH", 0.0, 0.0, 0.0, *a, *b, *c, 0))
    return b"".join(parts)


def gcode_chunks(text: str) -> List[str]:
    """Cut a G-code file CuraEngine wrote into Cura's chunk layout.

    ``[header, start G-code up to ;LAYER_COUNT, one chunk per ;LAYER:, end]``; the end chunk
    starts after the last layer's ``;TIME_ELAPSED:`` line.
    """
    lines = text.splitlines(keepends=True)
    if not any(line.startswith(";LAYER:") for line in lines):
        raise LayerCodeError("the coarse slice has no ;LAYER: markers (is the model on the build plate?)")
    header_end = 0
    while header_end < len(lines) and lines[header_end].startswith(";"):
        header_end += 1
    chunks = ["".join(lines[:header_end])]
    current: List[str] = []
    for line in lines[header_end:]:
        if line.startswith(";LAYER:") and current:
            chunks.append("".join(current))
            current = []
        current.append(line)
    last = current
    cut = max((i for i, line in enumerate(last) if line.startswith(";TIME_ELAPSED:")), default=len(last) - 1)
    chunks.append("".join(last[: cut + 1]))
    chunks.append("".join(last[cut + 1:]))
    return chunks


def coarse_slice(engine: str, definition: str, definition_dirs: Iterable[str],
                 global_settings: Dict[str, Any], extruder_settings: Sequence[Dict[str, Any]],
                 meshes: Sequence[Tuple[bytes, Dict[str, Any]]], timeout_s: float = ENGINE_TIMEOUT_S) -> List[str]:
    """Slice ``meshes`` (binary STL bytes, per-mesh settings) with CuraEngine; Cura's list of chunks."""
    with tempfile.TemporaryDirectory(prefix="layercode-cura-") as tmp:
        mesh_args = []
        for i, (stl, settings) in enumerate(meshes):
            path = os.path.join(tmp, f"mesh{i}.stl")
            with open(path, "wb") as handle:
                handle.write(stl)
            mesh_args.append((path, settings))
        output = os.path.join(tmp, "coarse.gcode")
        args = engine_command(engine, definition, global_settings, extruder_settings, mesh_args, output)
        return gcode_chunks(run_engine(args, engine_environment(definition_dirs), timeout_s))


def splice(fine_chunks: List[str], coarse_chunks: List[str], plan: LayerPlan) -> List[str]:
    """Splice with the G-code engine and mark the result as embedded (in chunk [0])."""
    from layercode.gcode import splice_chunks

    spliced = splice_chunks(fine_chunks, coarse_chunks, plan)
    return mark(spliced, plan)


def mark(chunks: List[str], plan: LayerPlan) -> List[str]:
    p = plan.payload
    line = (f"{MARKER} id={p['id']} bits={p['bits']} check={p['check']} ecc={p['ecc_symbols']} "
            f"M={plan.M:g} N={plan.N:g} h={plan.h_mm:g} copies={plan.copies}\n")
    out = list(chunks)
    out[0] = out[0] + line if out else line
    return out


def is_marked(chunks: List[str]) -> bool:
    return bool(chunks) and MARKER in chunks[0]
