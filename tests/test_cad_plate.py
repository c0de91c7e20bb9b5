"""The plate solid: validity, interface dimensions vs the reference plate, corners, walls, seats."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `pytest` run without `python -m`
    sys.path.insert(0, str(ROOT))

cq = pytest.importorskip("cadquery")

from hardware_cad import checks  # noqa: E402
from hardware_cad.params import PlateParams  # noqa: E402
from hardware_cad.plate import make_plate, operations, seat_points  # noqa: E402
from layercode.errors import LayerCodeError  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
REFERENCE = DATA / "ember" / "DualResinTrayEmberPlate.stl"


@pytest.fixture(scope="module")
def built():
    p = PlateParams()
    solid = make_plate(p)
    return p, solid, checks.mesh_of(solid)


def test_solid_is_one_valid_watertight_body(built):
    p, solid, mesh = built
    summary = checks.solid_summary(solid)
    assert summary["valid"] and summary["bodies"] == 1 and summary["watertight"]
    assert summary["mesh_volume"] == pytest.approx(summary["volume"], rel=2e-3)


def test_volume_is_outline_less_every_cut(built):
    p, solid, _ = built
    expected = 0.0
    for op in operations(p):
        area = sum(f.Area() for f in op.faces)
        expected += area * p.thickness if op.kind == "outline" else -area * op.depth
    assert solid.Volume() == pytest.approx(expected, rel=1e-6)


def test_axis_on_z_through_origin_in_mm(built):
    p, _, mesh = built
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-6) and hi[2] == pytest.approx(p.thickness, abs=1e-6)
    measured = checks.measure_interface(mesh)
    assert abs(measured["bore_centre"][0]) < 0.01 and abs(measured["bore_centre"][1]) < 0.01
    assert max(hi[:2] - lo[:2]) == pytest.approx(p.diameter, abs=0.05)


def test_interface_matches_reference_plate(built):
    if not REFERENCE.exists():
        pytest.skip(f"reference plate absent: {REFERENCE}")
    import trimesh

    ref = checks.measure_interface(trimesh.load(REFERENCE))
    ours = checks.measure_interface(built[2])
    for key in ("bore_diameter", "bolt_circle_diameter", "bolt_hole_diameter"):
        assert ours[key] == pytest.approx(ref[key], abs=0.2), key
    assert ours["bolt_count"] == ref["bolt_count"] == 6
    assert len(ours["windows"]) == len(ref["windows"]) == 2
    for w_ours, w_ref in zip(ours["windows"], ref["windows"]):
        for key in ("centre_radius", "width", "length"):
            assert w_ours[key] == pytest.approx(w_ref[key], abs=0.2), key
        assert w_ours["angle_deg"] == pytest.approx(w_ref["angle_deg"], abs=0.1)
    assert abs(ours["windows"][1]["angle_deg"] - ours["windows"][0]["angle_deg"]) == pytest.approx(180, abs=0.01)


def test_inside_corners_at_least_tool_radius(built):
    p, solid, _ = built
    assert checks.corner_violations(solid, p.tool_radius, [p.bolt_hole_diameter]) == []
    radii = [c["radius"] for c in checks.inside_corners(solid) if not c["full_circle"]]
    assert min(radii) >= p.tool_radius
    assert p.window_corner_radius in [round(r, 6) for r in radii]


def test_corner_check_catches_sharp_and_tight_corners():
    sharp = cq.Workplane().box(20, 20, 5).cut(cq.Workplane().box(10, 10, 10).translate((5, 5, 0))).val()
    assert [c["radius"] for c in checks.corner_violations(sharp, 1.5)] == [0.0]
    pocket = cq.Workplane().box(40, 40, 5).faces(">Z").workplane().rect(10, 10).extrude(-2, combine=False)
    pocket = pocket.edges("|Z").fillet(1.0).val()
    tight = cq.Workplane().box(40, 40, 5).val().cut(pocket)
    found = checks.corner_violations(tight, 1.5)
    assert len(found) == 4 and all(c["radius"] == pytest.approx(1.0) for c in found)


def test_no_wall_thinner_than_minimum(built):
    p, _, mesh = built
    wall = checks.min_wall(mesh, [p.thickness / 2, p.flag_depth / 2])
    assert wall["wall"] >= p.min_wall
    web = p.bolt_circle_diameter / 2 - p.bolt_hole_diameter / 2 - p.bore_diameter / 2
    assert wall["wall"] == pytest.approx(web, abs=0.02)  # the bore-to-bolt web is the thinnest


def test_wall_check_measures_a_thin_web():
    p = PlateParams(slot_gap=0.8, min_wall=0.5)
    wall = checks.min_wall(checks.mesh_of(make_plate(p)), [p.thickness / 2])
    assert wall["wall"] == pytest.approx(0.8, abs=0.02)


def test_both_seats_are_one_plane(built):
    p, solid, _ = built
    heights = [z for k in (0, 1) for z in checks.seat_heights(solid, seat_points(p, k))]
    assert heights == pytest.approx([p.thickness] * len(heights), abs=1e-9)
    top = [f for f in solid.Faces() if f.geomType() == "PLANE" and abs(f.Center().z - p.thickness) < 1e-9]
    assert len(top) == 1  # both tray seats lie on a single face


def test_changed_window_rebuilds_valid_plate():
    p = PlateParams(window_width=70.0, window_length=55.0, thickness=6.0)
    solid = make_plate(p)
    mesh = checks.mesh_of(solid)
    assert solid.isValid() and len(solid.Solids()) == 1 and mesh.is_watertight
    windows = checks.measure_interface(mesh)["windows"]
    assert [round(w["width"], 3) for w in windows] == [70.0, 70.0]
    assert [round(w["length"], 3) for w in windows] == [55.0, 55.0]
    assert mesh.bounds[1][2] == pytest.approx(6.0)


@pytest.mark.parametrize("change, reason", [
    ({"window_length": 100.0}, "overlap the centre bore"),
    ({"window_radius": 110.0}, "rim"),
    ({"window_width": 98.0}, "notch"),
    ({"window_corner_radius": 1.0}, "smaller than the tool radius"),
    ({"bore_diameter": 88.0}, "bolt holes break into the bore"),
    ({"flag_depth": 4.0}, "min_wall"),
    ({"material": "unobtainium"}, "unknown plate material"),
])
def test_refuses_geometry_that_does_not_fit(change, reason):
    with pytest.raises(LayerCodeError, match=reason) as err:
        make_plate(PlateParams(**change))
    assert err.value.hint
