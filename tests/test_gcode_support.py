"""Shared helpers of the G-code tests: real CuraEngine slices cached per session, and an
independent replay of G-code that checks the physical invariants of a spliced file.

The replay here does not use layercode.gcode (so a bug there cannot hide itself).
"""

from __future__ import annotations

import atexit
import functools
import math
import shutil
import tempfile
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
MESHES = DATA / "meshes"
REAL_MESHES = ("mikedh__trimesh__models__20mm-xyz-cube.ply.gz",
               "prusa3d__Original-Prusa-i3__Printed-Parts__STL__endstop-block.ply.gz")
CACHE = Path(tempfile.mkdtemp(prefix="layercode-gcode-tests-"))
atexit.register(shutil.rmtree, CACHE, True)

H0, K, FIRST = 0.1, 3, 0.3
COMMON = {"infill_sparse_density": 10, "adhesion_type": "skirt", "skirt_line_count": 1}
MODES = {
    # name: (machine, settings)
    "absolute": ("fdmprinter", {"machine_gcode_flavor": "RepRap (Marlin/Sprinter)"}),
    "relative": ("fdmprinter", {"machine_gcode_flavor": "RepRap (Marlin/Sprinter)", "relative_extrusion": True}),
    "zhop": ("fdmprinter", {"machine_gcode_flavor": "RepRap (Marlin/Sprinter)", "retraction_hop_enabled": True}),
    "firmware": ("fdmprinter", {"machine_gcode_flavor": "RepRap (Marlin/Sprinter)", "machine_firmware_retract": True}),
    "ultigcode": ("ultimaker2", {}),
    "volumetric": ("fdmprinter", {"machine_gcode_flavor": "RepRap (Volumetric)"}),
}


def need_cura():
    if not shutil.which("CuraEngine") or not Path("/usr/share/cura/resources/definitions").is_dir():
        pytest.skip("CuraEngine or the Cura definitions are absent (apt-get install cura-engine cura)")


@functools.lru_cache(maxsize=None)
def mesh(name: str):
    if name.startswith("shape:"):
        from layercode.shapes import make_shape

        kind, _, size = name[6:].partition("-")
        if kind == "box":
            return make_shape("box", size=(16.0, 16.0, float(size or 20)))
        if kind == "vase":
            return make_shape("vase", height=float(size or 22), radius=8.0, rings=60, segments=90)
        raise ValueError(name)
    path = MESHES / name
    if not path.is_file():
        pytest.skip(f"real mesh {name} absent from {MESHES}")
    from layercode.mesh import load_mesh

    return load_mesh(path)


@functools.lru_cache(maxsize=None)
def sliced(mesh_name: str, mode: str, layer_height: float, first_layer: float = FIRST) -> Path:
    """A real CuraEngine slice (cached for the session)."""
    need_cura()
    from layercode.slicers import slice_mesh

    machine, settings = MODES[mode]
    out = CACHE / f"{abs(hash(mesh_name))}-{mode}-{layer_height}-{first_layer}.gcode"
    slice_mesh(mesh(mesh_name), out, layer_height=layer_height, first_layer=first_layer, machine=machine,
               settings={**COMMON, **settings})
    return out


def pair(mesh_name: str, mode: str) -> tuple:
    return sliced(mesh_name, mode, H0), sliced(mesh_name, mode, round(H0 * K, 6))


def part_height(mesh_name: str) -> float:
    m = mesh(mesh_name)
    return float(m.bounds[1][2] - m.bounds[0][2])


def plan_for(mesh_name: str, payload_id: int = 0xA5, bits: int = 8, check: str = "crc4", h: float = 0.6):
    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan

    return make_plan(part_height(mesh_name), payload_id, PayloadFormat(bits=bits, check=check), h=h,
                     printing=Printing(H0, K, FIRST))


# --- independent replay ------------------------------------------------------------------------

class Replay:
    """Physical replay: positions, E (through G92, M82/M83), retraction level, per-layer figures."""

    def __init__(self):
        self.x = self.y = self.z = self.e = 0.0
        self.absolute_e = True
        self.relative_xyz = False
        self.retract = 0.0
        self.fw = False
        self.layer_z = 0.0
        self.layers = []          # (marker number, print z, extruded)
        self.problems = []
        self.max_ratio = 0.0      # E per mm of XY of extrusions
        self.in_switch = False
        self.switches = 0

    def run(self, lines):
        for n, raw in enumerate(lines, 1):
            line = raw.strip()
            if line.startswith(";LAYER:") or line.startswith(";LAYER_CHANGE"):
                number = int(line[7:]) if line.startswith(";LAYER:") else len(self.layers)
                self.layers.append([number, None, 0.0])
                self.in_switch = False
                continue
            if "LayerCode switch: retract" in line:
                self.in_switch = True
                self.switches += 1
            code = line.split(";")[0].split()
            if not code:
                continue
            op, words = code[0], {w[0]: float(w[1:]) for w in code[1:] if len(w) > 1}
            if op in ("G0", "G1"):
                self._move(n, words)
            elif op == "G92" and "E" in words:
                self.e = words["E"]
            elif op in ("G90", "G91"):
                self.relative_xyz = op == "G91"
            elif op == "M82":
                self.absolute_e = True
            elif op == "M83":
                self.absolute_e = False
            elif op == "G10" and not words:
                self.fw = True
            elif op == "G11" and not words:
                self.fw = False
        return self

    def _move(self, n, w):
        if self.relative_xyz:
            nx, ny, nz = self.x + w.get("X", 0.0), self.y + w.get("Y", 0.0), self.z + w.get("Z", 0.0)
        else:
            nx, ny, nz = w.get("X", self.x), w.get("Y", self.y), w.get("Z", self.z)
        de = 0.0
        if "E" in w:
            de = w["E"] - self.e if self.absolute_e else w["E"]
            self.e = w["E"] if self.absolute_e else self.e + w["E"]
        length = math.hypot(nx - self.x, ny - self.y)
        if self.layers and nz < self.z - 1e-6 and nz < self.layer_z - 1e-6:
            self.problems.append(f"line {n}: Z goes down from {self.z} to {nz} below the layer at {self.layer_z}")
        if de > 1e-9 and length > 0:
            if self.in_switch:
                self.problems.append(f"line {n}: extrusion during a switch")
            if self.retract > 1e-4 or self.fw:
                self.problems.append(f"line {n}: extrusion while retracted ({self.retract:.4f}, fw={self.fw})")
            self.max_ratio = max(self.max_ratio, de / length)
            if self.layers:
                layer = self.layers[-1]
                if layer[1] is None:
                    layer[1] = nz
                layer[2] += de
                self.layer_z = max(self.layer_z, nz)
        elif de < 0:
            self.retract -= de
        elif de > 0:
            self.retract = max(0.0, self.retract - de)
        self.x, self.y, self.z = nx, ny, nz


@functools.lru_cache(maxsize=None)
def prusa_sliced(mesh_name: str, layer_height: float, first_layer: float = FIRST) -> Path:
    """A real PrusaSlicer slice (cached for the session)."""
    if not shutil.which("prusa-slicer"):
        pytest.skip("prusa-slicer absent")
    import subprocess

    stl = CACHE / f"{abs(hash(mesh_name))}.stl"
    mesh(mesh_name).export(stl)
    out = CACHE / f"{abs(hash(mesh_name))}-prusa-{layer_height}-{first_layer}.gcode"
    subprocess.run(["prusa-slicer", "--export-gcode", "--layer-height", str(layer_height), "--first-layer-height",
                    str(first_layer), "--fill-density", "10%", "-o", str(out), str(stl)], check=True,
                   capture_output=True, timeout=120)
    return out


def replay(path) -> Replay:
    with open(path, encoding="utf-8") as handle:
        return Replay().run(handle)


def test_replay_accepts_the_slicer_own_files():
    """The invariants hold for CuraEngine's own output, so they can be asked of a splice."""
    for mode in ("absolute", "relative", "zhop", "ultigcode"):
        fine, coarse = pair("shape:box-20", mode)
        for path in (fine, coarse):
            r = replay(path)
            assert r.problems == [], (mode, r.problems[:3])
            assert len(r.layers) > 50


def test_replay_catches_a_bad_g92(tmp_path):
    fine, _ = pair("shape:box-20", "absolute")
    lines = fine.read_text().splitlines(True)
    at = next(i for i, line in enumerate(lines) if line.startswith(";LAYER:5"))
    lines.insert(at + 1, "G92 E0\n")
    bad = tmp_path / "bad.gcode"
    bad.write_text("".join(lines))
    good, broken = replay(fine), replay(bad)
    assert broken.max_ratio > 10 * good.max_ratio or broken.layers[5][2] > 10 * good.layers[5][2] or \
        broken.layers[5][2] < 0.5 * good.layers[5][2] or broken.problems
