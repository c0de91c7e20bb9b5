"""`layercode encode --method layer-height --slicer prusa`: the 3MF and what the real PrusaSlicer makes of it."""

import gzip
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

from layercode.fabricate.prusa3mf import PROFILE_PATH, layer_height_profile, profile_text
from layercode.payload import PayloadFormat
from layercode.plan import LayerPlan, Printing, make_plan

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REAL_MESH = DATA / "meshes" / "VoronDesign__Voron-0__STLs__[a]_Z_Endstop_Mount_x1.ply.gz"
CORE = "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"
PRUSA = shutil.which("prusa-slicer")
needs_prusa = pytest.mark.skipif(PRUSA is None, reason="prusa-slicer is absent (apt-get install prusa-slicer)")


def encode(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "layercode", "encode", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=120)


def holed_cylinder(path, height=16.0):
    """A tube (a hole through the part) standing on z = 0, written as STL."""
    outer = trimesh.creation.cylinder(radius=9, height=height, sections=64)
    inner = trimesh.creation.cylinder(radius=4, height=height + 2, sections=48)
    tube = outer.difference(inner, engine="manifold")
    tube.apply_translation([5, -3, 7])  # off-centre and lifted: encode must re-orient
    tube.export(path)
    return tube


def slice_prusa(part, out, *options):
    result = subprocess.run([PRUSA, "--export-gcode", *map(str, options), "-o", str(out), str(part)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return out


def printed_layers(gcode):
    """(top z, height) of each layer, from PrusaSlicer's ;LAYER_CHANGE / ;Z: / ;HEIGHT: comments."""
    layers, pending, z = [], False, None
    for line in Path(gcode).read_text().splitlines():
        if line.startswith(";LAYER_CHANGE"):
            pending, z = True, None
        elif pending and line.startswith(";Z:"):
            z = float(line[3:])
        elif pending and line.startswith(";HEIGHT:"):
            layers.append((z, float(line[8:])))
            pending = False
    return layers


def check_layers_follow_plan(layers, plan):
    """First layer, black fine / white coarse, and a layer top on every coding-layer boundary."""
    p = plan.printing
    assert layers[0] == pytest.approx((p.first_layer, p.first_layer), abs=1e-4)
    for (z_prev, _), (z, height) in zip(layers, layers[1:]):
        assert z - z_prev == pytest.approx(height, abs=1e-4)
        if z > plan.height_mm - p.h1:  # PrusaSlicer's own handling of the last layer
            continue
        expected = p.h0 if plan.color_at(z - height / 2) == "black" else p.h1
        assert height == pytest.approx(expected, abs=1e-4), f"layer at z = {z}"
    tops = np.array([z for z, _ in layers])
    for boundary in plan.boundaries():
        assert np.min(np.abs(tops - boundary)) < 1e-4, f"no layer ends on the boundary at {boundary}"
    assert tops[-1] == pytest.approx(plan.height_mm, abs=p.h1)


def check_verify(gcode, plan):
    """The G-code engine's verify (its CLI once registered, else its API) reads the same ID back."""
    fmt = plan.payload_format()
    if (ROOT / "layercode" / "commands" / "gcode.py").exists():
        result = subprocess.run(
            [sys.executable, "-m", "layercode", "gcode", "verify", str(gcode), "--json", "--bits", str(fmt.bits),
             "--check", fmt.check, "--ecc", str(fmt.ecc_symbols)],
            cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stdout + result.stderr
        report = json.loads(result.stdout)
    else:
        try:
            from layercode.gcode.verify import verify_file
        except ImportError:  # the G-code engine is not there yet; check_layers_follow_plan still ran
            return
        report = verify_file(gcode, fmt).to_dict()
    assert report["found"] and report["id"] == plan.payload["id"] and report["check"] in ("ok", "none")
    assert report["bits"] == plan.code_bits
    assert len(report["copies"]) == plan.copies


def read_3mf(path):
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None
        names = set(archive.namelist())
        files = {name: archive.read(name) for name in names}
    return files


def model_vertices(model_xml):
    root = ET.fromstring(model_xml)
    assert root.get("unit") == "millimeter"
    vertices = np.array([[float(v.get(k)) for k in "xyz"] for v in root.iter(f"{CORE}vertex")])
    triangles = np.array([[int(t.get(k)) for k in ("v1", "v2", "v3")] for t in root.iter(f"{CORE}triangle")])
    assert [item.get("objectid") for item in root.iter(f"{CORE}item")] == ["1"]
    return vertices, triangles


def test_profile_steps_at_every_boundary():
    plan = make_plan(20.0, 0xA5, PayloadFormat.raw(8), copies=1, printing=Printing(0.1, 3, 0.25))
    text = profile_text(plan)
    head, values = text.strip().split("|")
    assert head == "object_id=1"
    numbers = [float(v) for v in values.split(";")]
    assert len(numbers) % 2 == 0
    points = list(zip(numbers[::2], numbers[1::2]))
    assert points[0][0] == 0.0 and points[-1][0] == pytest.approx(20.0, abs=1e-6)
    assert all(b[0] >= a[0] for a, b in zip(points, points[1:]))
    steps = [a[0] for a, b in zip(points, points[1:]) if a[0] == b[0]]
    assert steps == pytest.approx(plan.boundaries(), abs=1e-6)
    for layer in plan.layers:
        mid = (layer.start + layer.end) / 2
        below = [h for z, h in points if z <= mid][-1]
        assert below == (0.1 if layer.color == "black" else pytest.approx(0.3))
    assert layer_height_profile(plan)[0] == (0.0, 0.1)


def test_3mf_is_valid_and_oriented(tmp_path):
    box = trimesh.creation.box(extents=(30.0, 12.0, 8.0))
    box.apply_translation([100, 50, -20])
    box.export(tmp_path / "bar.stl")
    out = tmp_path / "bar.3mf"
    result = encode(tmp_path / "bar.stl", "--id", 9, "--bits", 8, "--raw", "--axis", "x", "-o", out,
                    "--save-plan", tmp_path / "plan.json")
    assert result.returncode == 0, result.stderr
    files = read_3mf(out)
    assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model", PROFILE_PATH,
            "Metadata/Slic3r_PE.config"} <= set(files)
    rels = ET.fromstring(files["_rels/.rels"])
    assert [r.get("Target") for r in rels] == ["/3D/3dmodel.model"]
    ET.fromstring(files["[Content_Types].xml"])
    vertices, triangles = model_vertices(files["3D/3dmodel.model"])
    assert vertices.min(axis=0) == pytest.approx([-6.0, -4.0, 0.0], abs=1e-5)  # x -> z, y -> x, z -> y
    assert vertices.max(axis=0) == pytest.approx([6.0, 4.0, 30.0], abs=1e-5)
    back = trimesh.Trimesh(vertices, triangles)
    assert back.is_watertight and back.volume == pytest.approx(30 * 12 * 8, rel=1e-6)
    plan = LayerPlan.load(tmp_path / "plan.json")
    assert plan.axis == "x" and plan.height_mm == pytest.approx(30.0)
    assert files[PROFILE_PATH].decode() == profile_text(plan)
    config = files["Metadata/Slic3r_PE.config"].decode()
    assert "; first_layer_height = 0.3" in config and "; layer_height = 0.1" in config


@needs_prusa
@pytest.mark.parametrize("with_options", [True, False], ids=["cli-options", "3mf-settings"])
def test_prusaslicer_prints_the_plan(tmp_path, with_options):
    holed_cylinder(tmp_path / "tube.stl")
    part, plan_path = tmp_path / "tube.3mf", tmp_path / "plan.json"
    result = encode(tmp_path / "tube.stl", "--id", 0x5C, "--bits", 8, "--check", "crc4", "--h0", 0.1, "--k", 4,
                    "--first-layer", 0.25, "-o", part, "--save-plan", plan_path)
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(plan_path)
    assert plan.printing == Printing(0.1, 4, 0.25)
    options = ["--layer-height", 0.1, "--first-layer-height", 0.25, "--max-layer-height", 0.4] if with_options else []
    gcode = slice_prusa(part, tmp_path / "tube.gcode", *options)
    layers = printed_layers(gcode)
    check_layers_follow_plan(layers, plan)
    check_verify(gcode, plan)


@needs_prusa
def test_prusaslicer_ignores_a_profile_that_misses_the_top(tmp_path):
    """The check can fail: a profile whose last z is off by 0.01 mm gives uniform layers."""
    holed_cylinder(tmp_path / "tube.stl")
    part = tmp_path / "tube.3mf"
    assert encode(tmp_path / "tube.stl", "--id", 3, "--bits", 8, "--raw", "-o", part,
                  "--save-plan", tmp_path / "plan.json").returncode == 0
    plan = LayerPlan.load(tmp_path / "plan.json")
    files = read_3mf(part)
    head, values = files[PROFILE_PATH].decode().strip().split("|")
    numbers = values.split(";")
    numbers[-2] = f"{float(numbers[-2]) + 0.01:.4f}"
    files[PROFILE_PATH] = f"{head}|{';'.join(numbers)}\n".encode()
    broken = tmp_path / "broken.3mf"
    with zipfile.ZipFile(broken, "w") as archive:
        for name, data in files.items():
            archive.writestr(name, data)
    layers = printed_layers(slice_prusa(broken, tmp_path / "broken.gcode"))
    heights = {round(h, 4) for _, h in layers[1:-1]}
    assert heights == {plan.printing.h0}
    with pytest.raises(AssertionError):
        check_layers_follow_plan(layers, plan)


@needs_prusa
def test_real_mesh_through_prusaslicer(tmp_path):
    if not REAL_MESH.exists():
        pytest.skip(f"real mesh {REAL_MESH.name} is absent (shared data not present)")
    part, plan_path = tmp_path / "mount.3mf", tmp_path / "plan.json"
    result = encode(REAL_MESH, "--id", 2021, "--bits", 12, "--check", "crc4", "-o", part, "--save-plan", plan_path)
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(plan_path)
    with gzip.open(REAL_MESH) as handle:
        mesh = trimesh.load(handle, file_type="ply")
    assert plan.height_mm == pytest.approx(mesh.extents[2], abs=1e-6)
    vertices, triangles = model_vertices(read_3mf(part)["3D/3dmodel.model"])
    assert trimesh.Trimesh(vertices, triangles).volume == pytest.approx(mesh.volume, rel=1e-5)
    layers = printed_layers(slice_prusa(part, tmp_path / "mount.gcode"))
    check_layers_follow_plan(layers, plan)
    check_verify(tmp_path / "mount.gcode", plan)
