"""Mass and the beam-strip bending estimate under two full trays."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `pytest` run without `python -m`
    sys.path.insert(0, str(ROOT))

pytest.importorskip("cadquery")

from hardware_cad.bending import GRAVITY, bending_report, strip_deflection, tip_deflection  # noqa: E402
from hardware_cad.build import analyse  # noqa: E402
from hardware_cad.params import PlateParams, TrayParams, material_properties  # noqa: E402
from hardware_cad.plate import make_plate  # noqa: E402
from hardware_cad.trays import loaded_tray_mass, resin_volume  # noqa: E402
from layercode.errors import LayerCodeError  # noqa: E402


def test_strip_model_matches_cantilever_formulas():
    r = np.linspace(0.0, 100.0, 4001)
    b = np.full_like(r, 20.0)
    inertia = 20.0 * 5.0 ** 3 / 12
    assert strip_deflection(r, b, 5.0, 70e3, 0.0, 100.0, 10.0) == pytest.approx(10 * 100 ** 3 / (3 * 70e3 * inertia), rel=1e-5)
    assert strip_deflection(r, b, 5.0, 70e3, 0.0, 40.0, 10.0) == pytest.approx(10 * 40 ** 3 / (3 * 70e3 * inertia), rel=1e-4)
    w = 2.7e-6 * GRAVITY * 20.0 * 5.0
    assert strip_deflection(r, b, 5.0, 70e3, 2.7e-6, 100.0, 0.0) == pytest.approx(w * 100 ** 4 / (8 * 70e3 * inertia), rel=1e-5)


def test_aluminium_plate_within_limit_and_seats_level():
    p = PlateParams()
    plate = make_plate(p)
    report = bending_report(p, plate_volume=plate.Volume())
    assert report["within_limit"]
    assert 0 < report["deflection_tray1_mm"] < report["deflection_tray0_mm"] <= p.deflection_limit
    assert report["seat_height_difference_mm"] <= p.deflection_limit
    _, density = material_properties(p.material)
    assert report["plate_mass_kg"] == pytest.approx(plate.Volume() * density)
    assert 0.2 < report["plate_mass_kg"] < 0.6
    level = bending_report(p.replace(process_force_n=0.0))
    assert level["seat_height_difference_mm"] == 0.0


def test_full_tray_load():
    p, tp = PlateParams(), TrayParams()
    inner = (p.window_length + tp.margin_inner + tp.margin_outer - 2 * tp.wall_thickness) * (2 * tp.half_width - 2 * tp.wall_thickness)
    corners = (4 - np.pi) * (tp.corner_radius - tp.wall_thickness) ** 2
    assert resin_volume(p, tp) == pytest.approx((inner - corners) * tp.resin_fill_depth, rel=1e-6)
    assert loaded_tray_mass(p, tp) == pytest.approx(tp.empty_mass + resin_volume(p, tp) * tp.resin_density)


def test_abs_deflects_like_the_paper_says():
    p = PlateParams()
    al = tip_deflection(p, 10.0)
    abs_ = tip_deflection(p.replace(material="ABS"), 10.0)
    e_al, _ = material_properties(p.material)
    e_abs, _ = material_properties("ABS")
    assert abs_ / al == pytest.approx(e_al / e_abs, rel=0.05)
    assert not bending_report(p.replace(material="ABS"))["within_limit"]
    with pytest.raises(LayerCodeError, match="deflects"):
        analyse(p.replace(material="ABS"))


def test_thicker_plate_is_stiffer_by_the_cube():
    p = PlateParams()
    extra5 = tip_deflection(p, 20.0) - tip_deflection(p, 10.0)
    extra6 = tip_deflection(p.replace(thickness=6.0), 20.0) - tip_deflection(p.replace(thickness=6.0), 10.0)
    assert extra5 / extra6 == pytest.approx((6 / 5) ** 3, rel=1e-6)


def test_strip_width_matches_the_plate_section():
    """The beam model's width equals the material the solid has across the strip, at several radii."""
    from shapely.geometry import box

    from hardware_cad import checks
    from hardware_cad.bending import strip_width

    p = PlateParams()
    mesh = checks.mesh_of(make_plate(p))
    assert p.window_axis_deg == 90.0  # tray 0 axis along +Y: a section at y = r cuts across its strip
    for r in (50.0, 60.0, 75.0, p.window_radius, 100.0, 103.0):
        section = mesh.section(plane_origin=[0, r, 0], plane_normal=[0, 1, 0])
        path = section.to_2D(to_2D=np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float))
        path = path[0] if isinstance(path, tuple) else path
        strip = box(-p.notch_half_width, -1, p.notch_half_width, p.thickness + 1)
        area = sum(poly.intersection(strip).area for poly in path.polygons_full)
        assert area / p.thickness == pytest.approx(strip_width(p, np.array([r]))[0], abs=0.05), r
