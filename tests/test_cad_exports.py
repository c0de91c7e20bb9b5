"""`python -m hardware_cad.build`: STEP, STL, layered DXF, drawing; refusal leaves nothing behind."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `pytest` run without `python -m`
    sys.path.insert(0, str(ROOT))

cq = pytest.importorskip("cadquery")
ezdxf = pytest.importorskip("ezdxf")

from hardware_cad import checks  # noqa: E402
from hardware_cad.build import OUTPUTS  # noqa: E402
from hardware_cad.params import PlateParams  # noqa: E402
from hardware_cad.plate import make_plate, operations  # noqa: E402

PYTHON = ROOT / ".venv" / "bin" / "python"


def run_build(out: Path, *settings: str):
    python = str(PYTHON) if PYTHON.exists() else sys.executable
    args = [python, "-m", "hardware_cad.build", "--out", str(out)]
    for s in settings:
        args += ["--set", s]
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("cad") / "build" / "cad"
    result = run_build(out)
    assert result.returncode == 0, result.stderr
    p = PlateParams()
    return p, out, make_plate(p)


def test_writes_every_output(built):
    _, out, _ = built
    assert sorted(f.name for f in out.iterdir()) == sorted(OUTPUTS)
    report = json.loads((out / "report.json").read_text())
    assert report["solid"]["bodies"] == 1 and report["bending"]["within_limit"]


def test_step_reimports_with_same_volume(built):
    _, out, solid = built
    again = cq.importers.importStep(str(out / "plate.step")).val()
    assert len(again.Solids()) == 1 and again.isValid()
    assert again.Volume() == pytest.approx(solid.Volume(), rel=1e-6)
    from hardware_cad.assembly import make_parts

    expected = make_parts(PlateParams(), plate=solid)
    imported = [s for v in cq.importers.importStep(str(out / "assembly.step")).vals() for s in v.Solids()]
    assert len(imported) == sum(len(part.Solids()) for part in expected.values())
    assert sum(s.Volume() for s in imported) == pytest.approx(sum(part.Volume() for part in expected.values()), rel=1e-6)


def test_stl_in_mm_axis_on_z(built):
    import trimesh

    p, out, solid = built
    mesh = trimesh.load(out / "plate.stl")
    assert mesh.is_watertight and mesh.body_count == 1
    assert mesh.volume == pytest.approx(solid.Volume(), rel=2e-3)
    assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-4) and mesh.bounds[1][2] == pytest.approx(p.thickness, abs=1e-4)
    centre = checks.measure_interface(mesh)["bore_centre"]
    assert abs(centre[0]) < 0.01 and abs(centre[1]) < 0.01


def _entities_by_layer(doc):
    layers = {}
    for e in doc.modelspace():
        layers.setdefault(e.dxf.layer, []).append(e)
    return layers


def test_dxf_has_one_layer_per_operation(built):
    p, out, _ = built
    doc = ezdxf.readfile(out / "plate.dxf")
    assert doc.header["$INSUNITS"] == 4  # millimetres
    layers = _entities_by_layer(doc)
    assert set(layers) == {op.layer for op in operations(p)} == {
        "THROUGH_CUT", "OUTLINE", "DRILL_3.5MM", "POCKET_2.0MM_BOTTOM"}
    drills = layers["DRILL_3.5MM"]
    assert [e.dxftype() for e in drills] == ["CIRCLE"] * p.bolt_count
    for e in drills:
        assert e.dxf.radius == pytest.approx(p.bolt_hole_diameter / 2)
        assert abs(e.dxf.center) == pytest.approx(p.bolt_circle_diameter / 2)
    bores = [e for e in layers["THROUGH_CUT"] if e.dxftype() == "CIRCLE"]
    assert [round(e.dxf.radius, 6) for e in bores] == [p.bore_diameter / 2]
    assert {e.dxftype() for e in layers["OUTLINE"]} <= {"LINE", "ARC"}


def test_dxf_layers_agree_with_the_solid(built):
    """Each pocket layer's depth (from its name) and each through cut are what the solid has."""
    p, out, solid = built
    layers = _entities_by_layer(ezdxf.readfile(out / "plate.dxf"))
    pockets = [name for name in layers if name.startswith("POCKET_")]
    assert pockets
    for name in pockets:
        depth = float(re.match(r"POCKET_([0-9.]+)MM", name).group(1))
        arcs = [e for e in layers[name] if e.dxftype() == "ARC"]
        assert len(arcs) == 2 * sum(p.flag_counts)
        for a, b in zip(arcs[::2], arcs[1::2]):
            x, y = (a.dxf.center.x + b.dxf.center.x) / 2, (a.dxf.center.y + b.dxf.center.y) / 2
            from_bottom = name.endswith("_BOTTOM")
            z_in = depth - 0.2 if from_bottom else p.thickness - depth + 0.2
            z_solid = depth + 0.2 if from_bottom else p.thickness - depth - 0.2
            assert not solid.isInside(cq.Vector(x, y, z_in))
            assert solid.isInside(cq.Vector(x, y, z_solid))
    for e in layers["DRILL_3.5MM"]:
        c = e.dxf.center
        assert not any(solid.isInside(cq.Vector(c.x, c.y, z)) for z in (0.2, p.thickness / 2, p.thickness - 0.2))
        assert solid.isInside(cq.Vector(c.x + e.dxf.radius + 0.3, c.y, p.thickness / 2)) or \
            solid.isInside(cq.Vector(c.x - e.dxf.radius - 0.3, c.y, p.thickness / 2))


def test_drawing_has_dimensions_and_setup_sheet(built):
    from lxml import etree

    p, out, _ = built
    tree = etree.parse(str(out / "plate-drawing.svg"))
    text = " ".join(t.text or "" for t in tree.iter("{http://www.w3.org/2000/svg}text"))
    for expected in (f"Ø{p.diameter:.1f}", f"Ø{p.bore_diameter:.2f}", f"Ø{p.bolt_circle_diameter:.2f} PCD",
                     f"{p.window_width:.2f} window", f"{p.window_length:.2f} window", f"{p.window_radius:.2f}",
                     "Stock:", p.material, "Tools:", "Operations", "Inside corner radii", f"R{p.window_corner_radius:.2f}",
                     *[op.layer for op in operations(p)]):
        assert expected in text, expected
    assert len(list(tree.iter("{http://www.w3.org/2000/svg}path"))) > 50


def test_refused_parameters_write_nothing(tmp_path):
    out = tmp_path / "cad"
    result = run_build(out, "window_length=100")
    assert result.returncode == 2
    assert result.stderr.startswith("error: ") and "bore" in result.stderr and "hint: " in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists() or list(out.iterdir()) == []
    bad = run_build(out, "no_such=1")
    assert bad.returncode == 2 and "unknown plate parameter" in bad.stderr
