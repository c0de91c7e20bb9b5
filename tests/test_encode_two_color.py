"""`layercode encode --method two-color`: watertight black/white bodies, the 3MF, and a real 2-extruder slice."""

import gzip
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

from layercode.fabricate.two_color import split_two_color, to_manifold
from layercode.payload import PayloadFormat
from layercode.plan import LayerPlan, make_plan
from layercode.shapes import make_shape

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REAL_MESH = DATA / "meshes" / "VoronDesign__Voron-0__STLs__[a]_Z_Endstop_Mount_x1.ply.gz"
CORE = "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"
PRUSA = shutil.which("prusa-slicer")
needs_prusa = pytest.mark.skipif(PRUSA is None, reason="prusa-slicer is absent (apt-get install prusa-slicer)")


def encode(*args):
    return subprocess.run([sys.executable, "-m", "layercode", "encode", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def section_area(solid, z):
    return solid.slice(z).area()


def check_bodies(mesh, plan, bodies):
    """Watertight, volumes add up, and at every coding layer's middle only its colour's body is there."""
    assert bodies.black.is_watertight and bodies.white.is_watertight
    assert bodies.black.volume > 0 and bodies.white.volume > 0
    assert bodies.black.volume + bodies.white.volume == pytest.approx(mesh.volume, rel=1e-5)
    whole, black, white = to_manifold(mesh), to_manifold(bodies.black), to_manifold(bodies.white)
    assert black.volume() + white.volume() == pytest.approx(whole.volume(), rel=1e-5)
    for layer in plan.layers:
        for z in (layer.start + 0.1 * layer.thickness, (layer.start + layer.end) / 2, layer.end - 0.1 * layer.thickness):
            area = section_area(whole, z)
            ours, other = (black, white) if layer.color == "black" else (white, black)
            assert section_area(ours, z) == pytest.approx(area, rel=1e-4, abs=1e-6), (layer, z)
            assert section_area(other, z) == pytest.approx(0.0, abs=1e-6), (layer, z)
    for body in (bodies.black, bodies.white):
        assert body.bounds[0, 2] >= -1e-5 and body.bounds[1, 2] <= plan.height_mm + 1e-5


@pytest.mark.parametrize("name", ["cheese", "bracket", "knot"])
def test_split_generated_holed_shapes(name):
    mesh = make_shape(name)
    plan = make_plan(float(mesh.extents[2]), 0x3C, PayloadFormat(bits=8, check="crc4"), copies=1)
    check_bodies(mesh, plan, split_two_color(mesh, plan))


def read_two_color_3mf(path):
    """(volumes as trimesh, extruders) from the model and PrusaSlicer's volume ranges."""
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None
        model = ET.fromstring(archive.read("3D/3dmodel.model"))
        config = ET.fromstring(archive.read("Metadata/Slic3r_PE_model.config"))
        assert {"[Content_Types].xml", "_rels/.rels"} <= set(archive.namelist())
    assert model.get("unit") == "millimeter"
    vertices = np.array([[float(v.get(k)) for k in "xyz"] for v in model.iter(f"{CORE}vertex")])
    triangles = np.array([[int(t.get(k)) for k in ("v1", "v2", "v3")] for t in model.iter(f"{CORE}triangle")])
    volumes, extruders, expected_first = [], [], 0
    for volume in config.iter("volume"):
        first, last = int(volume.get("firstid")), int(volume.get("lastid"))
        assert first == expected_first
        expected_first = last + 1
        meta = {m.get("key"): m.get("value") for m in volume.iter("metadata")}
        extruders.append(int(meta["extruder"]))
        volumes.append(trimesh.Trimesh(vertices, triangles[first:last + 1], process=False))  # the file's own topology
    assert expected_first == len(triangles)
    return volumes, extruders


def tool_changes(gcode):
    """(tool, z of the layer it happens in) for each T<n> line, from PrusaSlicer's ;Z: comments."""
    z, changes = None, []
    for line in Path(gcode).read_text().splitlines():
        if line.startswith(";Z:"):
            z = float(line[3:])
        elif re.match(r"T\d+\s*$", line):
            changes.append((int(line[1:]), z))
    return changes


def slice_two_extruders(part, out, *options):
    result = subprocess.run([PRUSA, "--export-gcode", "--nozzle-diameter", "0.4,0.4", *map(str, options),
                             "-o", str(out), str(part)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return tool_changes(out)


def check_tool_changes(changes, plan, layer_height, exact=False):
    """T0 first, then one change per boundary; the first layer of the new colour starts within half a layer of it.

    PrusaSlicer slices each layer at its middle, so the printed boundary (the bottom of the layer
    with the tool change, z − layer height) is the plan's boundary rounded to the layer grid.
    """
    assert changes[0] == (0, None)
    boundaries = plan.boundaries()
    assert len(changes) - 1 == len(boundaries)
    for (tool, z), boundary, layer in zip(changes[1:], boundaries, plan.layers[1:]):
        assert tool == (0 if layer.color == "black" else 1)
        printed = z - layer_height
        assert abs(printed - boundary) <= (1e-4 if exact else layer_height / 2 + 1e-4), (tool, z, boundary)


def holed_tube(path, height=10.0):
    outer = trimesh.creation.cylinder(radius=6, height=height, sections=48)
    inner = trimesh.creation.cylinder(radius=2.5, height=height + 2, sections=32)
    tube = outer.difference(inner, engine="manifold")
    tube.export(path)
    return tube


def test_3mf_two_volumes_on_two_extruders(tmp_path):
    tube = holed_tube(tmp_path / "tube.stl")
    out = tmp_path / "tube.3mf"
    result = encode(tmp_path / "tube.stl", "--id", 77, "--bits", 8, "--raw", "--method", "two-color",
                    "-o", out, "--save-plan", tmp_path / "plan.json")
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(tmp_path / "plan.json")
    assert plan.printing is None
    (black, white), extruders = read_two_color_3mf(out)
    assert extruders == [1, 2]
    oriented = tube.copy()
    oriented.apply_translation(-oriented.bounds[0])
    oriented.apply_translation([-oriented.extents[0] / 2, -oriented.extents[1] / 2, 0])
    from layercode.fabricate.two_color import TwoColorBodies

    check_bodies(oriented, plan, TwoColorBodies(black=black, white=white))


@needs_prusa
def test_prusaslicer_changes_tool_at_the_boundaries(tmp_path):
    holed_tube(tmp_path / "tube.stl", height=11.0)
    out = tmp_path / "tube.3mf"
    assert encode(tmp_path / "tube.stl", "--id", 77, "--bits", 8, "--raw", "--method", "two-color", "--copies", 1,
                  "-o", out, "--save-plan", tmp_path / "plan.json").returncode == 0
    plan = LayerPlan.load(tmp_path / "plan.json")
    assert plan.h_mm > 0.4 and abs(plan.h_mm / 0.2 - round(plan.h_mm / 0.2)) > 0.05  # off the layer grid
    changes = slice_two_extruders(out, tmp_path / "tube.gcode", "--layer-height", 0.2, "--first-layer-height", 0.2)
    check_tool_changes(changes, plan, 0.2)


@needs_prusa
def test_layer_grid_puts_tool_changes_exactly_one_layer_up(tmp_path):
    holed_tube(tmp_path / "tube.stl")
    out = tmp_path / "tube.3mf"
    result = encode(tmp_path / "tube.stl", "--id", 77, "--bits", 8, "--raw", "--method", "two-color",
                    "--layer-height", 0.15, "--first-layer", 0.3, "-o", out, "--save-plan", tmp_path / "plan.json")
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(tmp_path / "plan.json")
    for boundary in plan.boundaries():
        assert (boundary - 0.3) / 0.15 == pytest.approx(round((boundary - 0.3) / 0.15), abs=1e-6)
    changes = slice_two_extruders(out, tmp_path / "tube.gcode")  # layer heights from the 3MF's settings
    check_tool_changes(changes, plan, 0.15, exact=True)


@needs_prusa
def test_real_mesh_two_color(tmp_path):
    if not REAL_MESH.exists():
        pytest.skip(f"real mesh {REAL_MESH.name} is absent (shared data not present)")
    out = tmp_path / "mount.3mf"
    result = encode(REAL_MESH, "--id", 2021, "--bits", 12, "--check", "crc4", "--method", "two-color",
                    "--layer-height", 0.2, "-o", out, "--save-plan", tmp_path / "plan.json")
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(tmp_path / "plan.json")
    with gzip.open(REAL_MESH) as handle:
        mesh = trimesh.load(handle, file_type="ply")
    (black, white), extruders = read_two_color_3mf(out)
    assert extruders == [1, 2]
    assert black.is_watertight and white.is_watertight
    assert black.volume + white.volume == pytest.approx(mesh.volume, rel=1e-5)
    changes = slice_two_extruders(out, tmp_path / "mount.gcode")
    check_tool_changes(changes, plan, 0.2, exact=True)
