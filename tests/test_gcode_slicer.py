"""The CuraEngine helper (layercode.slicers.curaengine) with the real CuraEngine."""

from __future__ import annotations

import json

import pytest

from test_gcode_support import CACHE, FIRST, H0, mesh, need_cura, pair

from layercode.errors import LayerCodeError
from layercode.gcode import open_gcode


def test_derived_settings_follow_the_layer_height():
    from layercode.slicers.curaengine import definition_defaults, definition_path, derived_settings

    defaults = definition_defaults(definition_path("ultimaker2"))
    assert defaults["machine_gcode_flavor"] == "UltiGCode" and defaults["machine_width"] == 223
    fine = derived_settings(defaults, 0.1, 0.3, {})
    coarse = derived_settings(defaults, 0.3, 0.3, {"infill_sparse_density": 100})
    assert fine["top_layers"] == 8 and fine["bottom_layers"] == 8 and fine["infill_sparse_thickness"] == 0.1
    assert coarse["top_layers"] == 0 and coarse["bottom_layers"] == 999999  # Cura's formulas at 100 % infill
    assert fine["machine_firmware_retract"] is True  # UltiGCode
    assert derived_settings(defaults, 0.2, 0.3, {"top_layers": 2})["top_layers"] == 2


def test_mesh_is_centred_and_stands_on_the_bed():
    need_cura()
    fine, coarse = pair("shape:box-20", "absolute")
    stream = open_gcode(fine)
    first = next(stream.layers())
    assert first.z == pytest.approx(FIRST)
    from layercode.gcode.engine import extrusion_bbox

    lo_x, lo_y, hi_x, hi_y = extrusion_bbox(first)
    # fdmprinter's bed is 100 mm wide and not centre-origin: the part's centre lands at 50, 50.
    assert (lo_x + hi_x) / 2 == pytest.approx(50.0, abs=0.5) and (lo_y + hi_y) / 2 == pytest.approx(50.0, abs=0.5)
    assert stream.info.layer_count == round((20.0 - FIRST) / H0) + 1


def test_offset_mesh_is_moved_and_the_heights_come_out_right(tmp_path):
    need_cura()
    from layercode.slicers import slice_mesh

    part = mesh("shape:box-20").copy()
    part.apply_translation((30.0, -12.0, 7.5))
    result = slice_mesh(part, tmp_path / "moved.gcode", layer_height=0.2, first_layer=0.3, machine="fdmprinter",
                        settings={"infill_sparse_density": 0, "adhesion_type": "none"})
    assert result.offset == pytest.approx((-30.0, 12.0, -7.5))
    layers = [layer.z for layer in open_gcode(result.gcode).layers()]
    assert layers[0] == pytest.approx(0.3) and layers[-1] == pytest.approx(20.1, abs=0.11)
    assert ";MESH:part.stl" in result.gcode.read_text()
    assert result.settings["layer_height"] == 0.2 and result.settings["top_layers"] == 4


def test_failures_are_clear(tmp_path):
    need_cura()
    from layercode.slicers import slice_mesh

    part = mesh("shape:box-20")
    with pytest.raises(LayerCodeError, match="no Cura machine definition"):
        slice_mesh(part, tmp_path / "x.gcode", layer_height=0.2, machine="no_such_printer")
    broken = CACHE / "broken.def.json"
    broken.write_text(json.dumps({"name": "broken", "version": 2, "settings": {
        "machine": {"children": {"layer_height": {"type": "float", "default_value": 0.1}}}}}))
    with pytest.raises(LayerCodeError, match=r"CuraEngine failed \(exit [1-9]"):
        slice_mesh(part, tmp_path / "x.gcode", layer_height=0.2, machine=str(broken))
    with pytest.raises(LayerCodeError, match="wrote no layers"):
        slice_mesh(part, tmp_path / "x.gcode", layer_height=0.2, machine="fdmprinter",
                   settings={"layer_height_0": "not-a-number"})
    with pytest.raises(LayerCodeError, match="positive"):
        slice_mesh(part, tmp_path / "x.gcode", layer_height=0.0)
    assert not (tmp_path / "x.gcode").exists()
