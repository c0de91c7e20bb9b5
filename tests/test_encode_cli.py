"""`layercode encode`: the Cura plan JSON and clear errors that leave no output behind."""

import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from layercode.plan import LayerPlan, check_printing_grid

ROOT = Path(__file__).resolve().parents[1]


def encode(*args):
    return subprocess.run([sys.executable, "-m", "layercode", "encode", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.fixture
def tall_box(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 10.0, 30.0))
    box.export(tmp_path / "box.stl")
    return tmp_path / "box.stl"


def test_cura_plan_json(tmp_path, tall_box):
    out = tmp_path / "plan.json"
    result = encode(tall_box, "--id", 4242, "--bits", 16, "--slicer", "cura", "--h0", 0.08, "--k", 3,
                    "--copies", 1, "-o", out)
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(out)
    assert plan.payload["id"] == 4242 and plan.copies == 1
    assert plan.printing.h0 == 0.08 and plan.printing.k == 3
    assert plan.printing.first_layer == pytest.approx(0.24)  # default: h1
    assert plan.height_mm == pytest.approx(30.0)
    assert plan.h_mm / plan.printing.h1 == pytest.approx(round(plan.h_mm / plan.printing.h1))
    check_printing_grid(plan)
    assert "first layer 0.24 mm" in result.stdout


def test_cura_first_layer_and_h(tmp_path, tall_box):
    out = tmp_path / "plan.json"
    result = encode(tall_box, "--id", 5, "--bits", 8, "--raw", "--slicer", "cura", "--h0", 0.1, "--k", 2,
                    "--first-layer", 0.3, "--h", 0.4, "-o", out)
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(out)
    assert plan.printing.first_layer == 0.3 and plan.h_mm == 0.4 and plan.anchor_mm == 0.3
    assert plan.layers[1].start == pytest.approx(0.3 + 4 * 0.4)


def test_thick_layers_get_a_note(tmp_path, tall_box):
    result = encode(tall_box, "--id", 5, "--bits", 8, "--raw", "--h0", 0.1, "--k", 5, "-o", tmp_path / "p.3mf")
    assert result.returncode == 0 and "note: layers of 0.5 mm" in result.stderr
    assert (tmp_path / "p.3mf").exists()
    quiet = encode(tall_box, "--id", 5, "--bits", 8, "--raw", "-o", tmp_path / "q.3mf")
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_generated_shape_spec(tmp_path):
    out = tmp_path / "plan.json"
    result = encode("shape:box", "--id", 1, "--slicer", "cura", "-o", out)
    assert result.returncode == 0, result.stderr
    assert LayerPlan.load(out).height_mm == pytest.approx(40.0)


def garbage_mesh(tmp_path):
    path = tmp_path / "broken.stl"
    path.write_bytes(b"solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0")
    return path


def tiny_box(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 10.0, 2.0))
    box.export(tmp_path / "tiny.stl")
    return tmp_path / "tiny.stl"


def open_box(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 10.0, 30.0))
    box.update_faces(list(range(1, len(box.faces))))
    box.export(tmp_path / "open.stl")
    return tmp_path / "open.stl"


BAD = {
    "two-colour open mesh": (open_box, ["--id", 1, "--method", "two-color"], "closed solid"),
    "too short": (tiny_box, ["--id", 1234], "short"),
    "unreadable mesh": (garbage_mesh, ["--id", 1], "broken.stl"),
    "missing mesh": (lambda tmp: tmp / "nothing.stl", ["--id", 1], "does not exist"),
    "k below 2": (None, ["--id", 1, "--k", 1], "--k"),
    "h0 zero": (None, ["--id", 1, "--h0", 0], "--h0"),
    "h off the coarse grid": (None, ["--id", 1, "--h0", 0.1, "--k", 3, "--h", 0.4], "multiple"),
    "M not whole": (None, ["--id", 1, "-M", 2.5], "whole number"),
    "N not whole": (None, ["--id", 1, "-N", 4.5], "whole number"),
    "first layer negative": (None, ["--id", 1, "--first-layer", -0.2], "--first-layer"),
    "layer height with layer-height method": (None, ["--id", 1, "--layer-height", 0.2], "two-color"),
    "two-colour h off the layer grid": (None, ["--id", 1, "--method", "two-color", "--layer-height", 0.2,
                                               "--h", 0.3], "multiple of --layer-height"),
    "id too large": (None, ["--id", 1 << 30, "--bits", 8], "bits"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_input_clear_error_no_output(tmp_path, tall_box, case):
    make_mesh, args, words = BAD[case]
    mesh = make_mesh(tmp_path) if make_mesh else tall_box
    before = set(tmp_path.iterdir())
    result = encode(mesh, *args, "-o", tmp_path / "part.3mf", "--save-plan", tmp_path / "plan.json")
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.startswith("error: ") and "Traceback" not in result.stderr
    assert words.lower() in result.stderr.lower()
    assert set(tmp_path.iterdir()) == before


@pytest.mark.parametrize("args, words", [
    (["--slicer", "cura", "-o", "{tmp}/part.3mf"], "plan JSON"),
    (["-o", "{tmp}/part.json"], ".3mf"),
    (["--method", "two-color", "-o", "{tmp}/part.gcode"], ".3mf"),
    (["--save-plan", "{tmp}/no/such/plan.json", "-o", "{tmp}/part.3mf"], "does not exist"),
    (["--method", "two-color", "--slicer", "cura", "-o", "{tmp}/part.3mf"], "--slicer cura"),
    (["--method", "two-color", "--first-layer", "0.3", "-o", "{tmp}/part.3mf"], "--layer-height"),
])
def test_bad_output_options(tmp_path, tall_box, args, words):
    before = set(tmp_path.iterdir())
    result = encode(tall_box, "--id", 3, *[a.format(tmp=tmp_path) for a in args])
    assert result.returncode == 2 and words in result.stderr, result.stderr
    assert set(tmp_path.iterdir()) == before


def test_input_is_never_overwritten(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 10.0, 30.0))
    path = tmp_path / "box.3mf"
    box.export(path)
    original = path.read_bytes()
    result = encode(path, "--id", 3, "-o", path)
    assert result.returncode == 2 and "input" in result.stderr
    assert path.read_bytes() == original


def test_cura_plan_for_a_real_mesh_along_y(tmp_path):
    mesh_path = ROOT.parent / "shared" / "data" / "meshes" / "AngelLM__Thor__stl__Art3TensionerPulley.ply.gz"
    if not mesh_path.exists():
        pytest.skip(f"real mesh {mesh_path.name} is absent (shared data not present)")
    import gzip

    with gzip.open(mesh_path) as handle:
        mesh = trimesh.load(handle, file_type="ply")
    out = tmp_path / "plan.json"
    result = encode(mesh_path, "--id", 300, "--bits", 12, "--check", "crc4", "--slicer", "cura", "--axis", "y",
                    "--h0", 0.06, "--k", 2, "--first-layer", 0.2, "-o", out)
    assert result.returncode == 0, result.stderr
    plan = LayerPlan.load(out)
    assert plan.axis == "y" and plan.height_mm == pytest.approx(mesh.extents[1], abs=1e-9)
    assert plan.printing.first_layer == 0.2 and plan.anchor_mm == 0.2
    check_printing_grid(plan)
