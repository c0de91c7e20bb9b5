"""Slice a mesh with the real CuraEngine command line (``CuraEngine slice``).

The mesh is centred on XY and stood on z = 0 (what Cura does), written to a temporary STL, and
sliced with a Cura machine definition. The CLI reads only ``default_value`` from definitions and
ignores every ``"value"`` formula, so the settings Cura would derive from the layer heights are
computed here and passed explicitly (``derived_settings``):

- ``layer_height``, ``layer_height_0``; ``infill_sparse_thickness`` and
  ``support_infill_sparse_thickness`` = ``layer_height``;
- ``top_layers`` / ``bottom_layers`` / ``initial_bottom_layers`` = ⌈thickness / layer_height⌉
  (0 / 999999 at 100 % infill), ``skin_edge_support_layers`` likewise;
- ``cool_fan_full_layer`` from ``cool_fan_full_at_height``;
- ``machine_firmware_retract`` true for the UltiGCode, RepRap (Volumetric) and BFB flavours,
  ``relative_extrusion`` false (Cura's formulas).

Any setting given in ``settings`` wins over these. Extruder settings go after ``-e0``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from layercode.errors import LayerCodeError

CURA_RESOURCES = Path("/usr/share/cura/resources")
FIRMWARE_RETRACT_FLAVORS = ("UltiGCode", "RepRap (Volumetric)", "BFB")


@dataclass
class SliceResult:
    """A finished slice: the G-code path, CuraEngine's stderr, the settings passed, seconds taken."""

    gcode: Path
    stderr: str
    settings: dict
    seconds: float
    offset: tuple  # translation applied to the mesh (mm)


def find_engine() -> str:
    engine = shutil.which("CuraEngine")
    if not engine:
        raise LayerCodeError("CuraEngine is not installed", "apt-get install cura-engine (and cura for the definitions)")
    return engine


def definition_path(machine: str, resources: Path = CURA_RESOURCES) -> Path:
    path = Path(machine)
    if path.suffix == ".json" and path.is_file():
        return path
    candidate = resources / "definitions" / f"{machine}.def.json"
    if not candidate.is_file():
        raise LayerCodeError(f"no Cura machine definition {machine!r} in {resources / 'definitions'}",
                             "use e.g. ultimaker2 or fdmprinter (apt-get install cura)")
    return candidate


def definition_defaults(path: Path) -> dict:
    """``default_value`` of every setting along the definition's inheritance chain."""
    chain = []
    current = path
    while current is not None:
        try:
            data = json.loads(current.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise LayerCodeError(f"cannot read Cura definition {current}: {exc}") from None
        chain.append(data)
        parent = data.get("inherits")
        current = current.parent / f"{parent}.def.json" if parent else None
    values = {}

    def walk(node):
        for key, item in node.items():
            if isinstance(item, dict):
                if "default_value" in item:
                    values[key] = item["default_value"]
                walk(item.get("children", {}))

    for data in reversed(chain):
        for category in data.get("settings", {}).values():
            walk(category.get("children", {}))
        for key, item in data.get("overrides", {}).items():
            if isinstance(item, dict) and "default_value" in item:
                values[key] = item["default_value"]
    return values


def derived_settings(defaults: dict, layer_height: float, first_layer: float, settings: dict) -> dict:
    """The settings Cura's formulas would derive from the layer heights (see the module docstring)."""
    merged = {**defaults, **settings}

    def get(key, fallback):
        return float(merged.get(key, fallback))

    infill = get("infill_sparse_density", 20)
    top_bottom = get("top_bottom_thickness", 0.8)
    top = get("top_thickness", top_bottom) if "top_thickness" in settings else top_bottom
    bottom = get("bottom_thickness", top_bottom) if "bottom_thickness" in settings else top_bottom
    layers = lambda thickness: math.ceil(round(thickness / layer_height, 4))
    flavor = str(merged.get("machine_gcode_flavor", "RepRap (Marlin/Sprinter)"))
    derived = {
        "layer_height": layer_height,
        "layer_height_0": first_layer,
        "infill_sparse_thickness": layer_height,
        "support_infill_sparse_thickness": layer_height,
        "top_layers": 0 if infill >= 100 else layers(top),
        "bottom_layers": 999999 if infill >= 100 else layers(bottom),
        "skin_edge_support_layers": layers(get("skin_edge_support_thickness", 0.8)),
        "cool_fan_full_layer": max(1, int(math.floor((get("cool_fan_full_at_height", 0.5) - first_layer)
                                                     / layer_height) + 2)),
        "machine_firmware_retract": flavor in FIRMWARE_RETRACT_FLAVORS,
        "relative_extrusion": False,
    }
    derived["initial_bottom_layers"] = derived["bottom_layers"]
    derived.update(settings)
    return derived


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def place_mesh(mesh):
    """A copy of ``mesh`` centred on XY with its bottom at z = 0, and the translation used."""
    import numpy as np

    placed = mesh.copy()
    lo, hi = placed.bounds
    offset = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    placed.apply_translation(offset)
    return placed, tuple(float(v) for v in offset)


def slice_mesh(mesh, output, *, layer_height: float, first_layer: float | None = None, machine: str = "ultimaker2",
               settings: dict | None = None, extruder_settings: dict | None = None,
               resources: Path = CURA_RESOURCES, timeout: float = 300.0, mesh_name: str = "part.stl") -> SliceResult:
    """Slice ``mesh`` (a ``trimesh.Trimesh`` or a mesh path) into ``output`` (G-code) with CuraEngine.

    ``layer_height`` / ``first_layer`` in mm (first layer defaults to the definition's
    ``layer_height_0``); ``settings``: extra global ``-s key=value`` (strings, numbers or bools);
    ``mesh_name``: what the G-code's ``;MESH:`` comments call the part.
    Raises ``LayerCodeError`` if CuraEngine is missing, fails or writes no G-code.
    """
    import time

    if not layer_height > 0:
        raise LayerCodeError(f"layer height must be positive (got {layer_height})")
    if not isinstance(mesh, (str, os.PathLike)) and not hasattr(mesh, "bounds"):
        raise LayerCodeError("slice_mesh needs a trimesh mesh or a mesh file")
    if isinstance(mesh, (str, os.PathLike)):
        from layercode.mesh import load_mesh

        mesh = load_mesh(mesh)
    if len(mesh.faces) == 0:
        raise LayerCodeError("the mesh has no faces")
    engine = find_engine()
    definition = definition_path(machine, resources)
    defaults = definition_defaults(definition)
    first = first_layer if first_layer is not None else float(defaults.get("layer_height_0", layer_height))
    values = derived_settings(defaults, layer_height, first, dict(settings or {}))
    placed, offset = place_mesh(mesh)
    output = Path(output)
    env = dict(os.environ)
    env["CURA_ENGINE_SEARCH_PATH"] = os.pathsep.join(
        [str(resources / "definitions"), str(resources / "extruders")])
    with tempfile.TemporaryDirectory(prefix="layercode-cura-") as tmp:
        stl = Path(tmp) / (Path(mesh_name).name or "part.stl")
        placed.export(stl)
        gcode_tmp = Path(tmp) / "out.gcode"
        cmd = [engine, "slice", "-j", str(definition)]
        for key, value in values.items():
            cmd += ["-s", f"{key}={_text(value)}"]
        if extruder_settings:
            cmd += ["-e0"]
            for key, value in extruder_settings.items():
                cmd += ["-s", f"{key}={_text(value)}"]
        cmd += ["-l", stl.name, "-o", str(gcode_tmp)]
        started = time.monotonic()
        try:
            proc = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise LayerCodeError(f"CuraEngine took longer than {timeout:g} s", "slice a smaller or simpler part") from None
        seconds = time.monotonic() - started
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines()
            tail = "; ".join(([l for l in lines if "[ERROR]" in l] or lines)[-3:])
            raise LayerCodeError(f"CuraEngine failed (exit {proc.returncode}): {tail}",
                                 "check the settings passed and the mesh")
        data = gcode_tmp.read_bytes() if gcode_tmp.is_file() else b""
        if b";LAYER:" not in data:
            raise LayerCodeError("CuraEngine wrote no layers", "is the mesh empty, or outside the build volume?")
        from layercode.atomic import write_bytes

        write_bytes(output, data)
    return SliceResult(output, proc.stderr, values, seconds, offset)
