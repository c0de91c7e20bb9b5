"""The plugin's Cura-free part (cura_plugin/LayerCode/tagging.py): settings, plan, CuraEngine, chunks."""

import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from layercode.errors import LayerCodeError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cura_plugin" / "LayerCode"))
import tagging  # noqa: E402

DEFINITIONS = Path("/usr/share/cura/resources/definitions")
EXTRUDERS = Path("/usr/share/cura/resources/extruders")

VALUES = {"layercode_enabled": True, "layercode_id": 77, "layercode_bits": 12, "layercode_check": "crc4",
          "layercode_ecc": 0, "layercode_h0": 0.1, "layercode_k": 3, "layercode_M": 2.0, "layercode_N": 4.0,
          "layercode_layout": "copies", "layercode_copies": 1, "layercode_h": 0.6}


def settings(**changes):
    values = dict(VALUES)
    values.update({f"layercode_{k}": v for k, v in changes.items()})
    return tagging.read_tag_settings(values.get)


def test_read_tag_settings_types_and_errors():
    tag = tagging.read_tag_settings({**VALUES, "layercode_enabled": "False", "layercode_id": "12"}.get)
    assert tag.enabled is False and tag.id == 12 and tag.payload_format().bits == 12
    with pytest.raises(LayerCodeError, match="layercode_k is missing"):
        tagging.read_tag_settings({k: v for k, v in VALUES.items() if k != "layercode_k"}.get)
    with pytest.raises(LayerCodeError, match="layercode_bits"):
        tagging.read_tag_settings({**VALUES, "layercode_bits": "many"}.get)


def test_plan_lands_on_both_printing_grids():
    plan = tagging.tag_plan(settings(), 36.0, 0.1, 0.3)
    assert plan.printing.h1 == pytest.approx(0.3)
    for z in plan.boundaries():
        for step in (0.1, 0.3):
            n = (z - 0.3) / step
            assert abs(n - round(n)) < 1e-6
    assert plan.payload["id"] == 77 and plan.copies == 1
    by_h = tagging.tag_plan(settings(layout="h", h=0.3), 36.0, 0.1, 0.3)
    assert by_h.h_mm == pytest.approx(0.3) and by_h.copies >= 2


def test_plan_refuses_a_layer_height_other_than_h0():
    with pytest.raises(LayerCodeError) as error:
        tagging.tag_plan(settings(), 36.0, 0.2, 0.3)
    assert "0.2" in error.value.message and "Layer Height to 0.1" in error.value.hint


def test_too_short_a_part_says_what_fits():
    with pytest.raises(LayerCodeError) as error:
        tagging.tag_plan(settings(bits=24, check="crc8"), 6.0, 0.1, 0.3)
    assert "short" in error.value.message
    assert "fits" in error.value.hint and "code bits" in error.value.hint


def test_unsupported_settings_are_named():
    assert tagging.unsupported_reason({"adhesion_type": "skirt"}) is None
    assert "raft" in tagging.unsupported_reason({"adhesion_type": "raft"})
    assert "Adaptive" in tagging.unsupported_reason({"adaptive_layer_height_enabled": True})
    assert "one-at-a-time" in tagging.unsupported_reason({"print_sequence": "one_at_a_time"})


def test_engine_command_orders_global_extruder_and_mesh_settings():
    args = tagging.engine_command("CuraEngine", "fdm.json", {"layer_height": 0.3, "support_enable": False},
                                  [{"material_print_temperature": 210}], [("m.stl", {"extruder_nr": "0"})], "o.gcode")
    assert args[:5] == ["CuraEngine", "slice", "-v", "-j", "fdm.json"]
    assert args.index("layer_height=0.3") < args.index("-e0") < args.index("material_print_temperature=210")
    assert args[-7:] == ["-e0", "-l", "m.stl", "-s", "extruder_nr=0", "-o", "o.gcode"]
    assert "support_enable=False" in args


def test_binary_stl_round_trip():
    tri = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 2.5)]
    data = tagging.binary_stl(tri * 2)
    assert len(data) == 84 + 2 * 50
    assert struct.unpack("<I", data[80:84])[0] == 2
    assert struct.unpack("<12f", data[84:132])[3:] == (0, 0, 0, 1, 0, 0, 0, 1, 2.5)


def box_stl(path, sx, sy, sz):
    corners = [(x, y, z) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (0, sz)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    rows = []
    for a, b, c, d in faces:
        rows += [corners[i] for i in (a, b, c, a, c, d)]
    path.write_bytes(tagging.binary_stl(rows))
    return path


needs_engine = pytest.mark.skipif(shutil.which("CuraEngine") is None or not DEFINITIONS.is_dir(),
                                  reason="CuraEngine or Cura's definitions (Debian cura-engine, cura) are absent")


@needs_engine
def test_coarse_slice_with_curaengine_cuts_into_cura_chunks(tmp_path):
    stl = box_stl(tmp_path / "box.stl", 10, 10, 6).read_bytes()
    chunks = tagging.coarse_slice("CuraEngine", str(DEFINITIONS / "fdmprinter.def.json"),
                                  [str(DEFINITIONS), str(EXTRUDERS)],
                                  {"layer_height": 0.3, "layer_height_0": 0.3}, [{}], [(stl, {"extruder_nr": 0})])
    layers = [c for c in chunks if c.startswith(";LAYER:")]
    assert len(layers) == 20  # 6 mm at 0.3 mm
    assert chunks[0].startswith(";FLAVOR:") and ";LAYER_COUNT:20" in chunks[1]
    assert all(c.count(";LAYER:") == 1 for c in layers)
    assert ";TIME_ELAPSED:" in layers[-1].splitlines()[-1]
    assert ";LAYER:" not in chunks[-1] and chunks[-1].strip()


@needs_engine
def test_engine_failure_is_a_clear_error(tmp_path):
    with pytest.raises(LayerCodeError, match="CuraEngine failed"):
        tagging.coarse_slice("CuraEngine", str(tmp_path / "missing.def.json"), [], {}, [{}], [(b"", {})])
    with pytest.raises(LayerCodeError, match="not found"):
        tagging.coarse_slice(str(tmp_path / "no-engine"), "x.json", [], {}, [{}], [])


def test_marking_makes_the_splice_idempotent():
    chunks = [";FLAVOR:Marlin\n", "G28\n", ";LAYER:0\n"]
    plan = tagging.tag_plan(settings(), 36.0, 0.1, 0.3)
    marked = tagging.mark(chunks, plan)
    assert tagging.is_marked(marked) and not tagging.is_marked(chunks)
    assert "id=77" in marked[0] and marked[1:] == chunks[1:]
