"""Assembly fit: plate, both trays and the hub envelope without interference."""

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `pytest` run without `python -m`
    sys.path.insert(0, str(ROOT))

cq = pytest.importorskip("cadquery")

from hardware_cad import checks  # noqa: E402
from hardware_cad.assembly import make_assembly, make_hub_envelope, make_parts  # noqa: E402
from hardware_cad.build import analyse  # noqa: E402
from hardware_cad.params import HubParams, PlateParams, TrayParams  # noqa: E402
from hardware_cad.plate import make_plate  # noqa: E402
from hardware_cad.trays import footprint_reach, make_tray  # noqa: E402
from layercode.errors import LayerCodeError  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    p = PlateParams()
    plate = make_plate(p)
    return p, plate, make_parts(p, plate=plate)


def test_no_interference_between_plate_trays_and_hub(setup):
    _, _, parts = setup
    shared = checks.interference(parts)
    assert set(shared) == {"plate/tray0", "plate/tray1", "plate/hub", "tray0/tray1", "tray0/hub", "tray1/hub"}
    assert max(shared.values()) < 1e-6


def test_trays_sit_on_the_seats_and_inside_the_rim(setup):
    p, _, parts = setup
    tp = TrayParams()
    for name in ("tray0", "tray1"):
        box = parts[name].BoundingBox()
        assert box.zmin == pytest.approx(p.thickness - tp.tab_depth)
        assert box.zmax == pytest.approx(p.thickness + tp.base_thickness + tp.wall_height)
        reach = max(math.hypot(v.X, v.Y) for v in parts[name].Vertices())
        assert reach <= p.radius
    assert footprint_reach(p, tp) <= p.radius
    assert len(make_assembly(parts).children) == 4


def test_tabs_wider_than_slots_are_caught(setup):
    p, plate, _ = setup
    tp = TrayParams(tab_clearance=-0.2)
    overlap = checks.interference({"plate": plate, "tray": make_tray(p, tp, 0)})["plate/tray"]
    # two tabs, 0.2 mm too wide each side, over (slot length - 2 end clearances) x tab depth
    expected = 2 * 2 * 0.2 * (p.slot_length - p.slot_width - 2 * tp.tab_end_clearance) * tp.tab_depth
    assert overlap == pytest.approx(expected, rel=0.25)
    with pytest.raises(LayerCodeError, match="interfere"):
        analyse(p, tp)


def test_hub_boss_larger_than_bore_is_caught(setup):
    p, plate, _ = setup
    hub = make_hub_envelope(p, HubParams(boss_clearance=-0.3))
    overlap = checks.interference({"plate": plate, "hub": hub})["plate/hub"]
    assert overlap == pytest.approx(math.pi * p.bore_diameter * 0.3 * p.thickness, rel=0.05)
