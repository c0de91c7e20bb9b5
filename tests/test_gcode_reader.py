"""Reading Cura and PrusaSlicer G-code into layers (real slices), and refusing bad files."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from test_gcode_support import CACHE, FIRST, H0, mesh, pair

from layercode.errors import LayerCodeError
from layercode.gcode import lines_of_chunks, open_gcode, read_layers
from layercode.gcode.state import State, advance


def heights(path):
    stream = open_gcode(path)
    return stream, [(layer.number, layer.z) for layer in stream.layers()]


@pytest.mark.parametrize("mode", ["absolute", "relative", "ultigcode", "volumetric", "firmware", "zhop"])
def test_cura_layers_in_every_mode(mode):
    fine, coarse = pair("shape:box-20", mode)
    stream, layers = heights(fine)
    assert stream.info.slicer == "cura" and stream.info.style == "cura"
    assert layers[0] == (0, pytest.approx(FIRST))
    assert [n for n, _ in layers] == list(range(len(layers))) and len(layers) == stream.info.layer_count
    steps = {round(b - a, 4) for (_, a), (_, b) in zip(layers, layers[1:])}
    assert steps == {H0}, steps
    assert layers[-1][1] == pytest.approx(20.0, abs=0.11)
    assert stream.info.volumetric == (mode in ("ultigcode", "volumetric"))
    assert stream.learned.firmware_retraction == (mode in ("ultigcode", "volumetric", "firmware"))
    _, coarse_layers = heights(coarse)
    assert {round(b - a, 4) for (_, a), (_, b) in zip(coarse_layers, coarse_layers[1:])} == {0.3}


def test_relative_e_and_layer_states():
    fine, _ = pair("shape:box-20", "relative")
    stream = open_gcode(fine)
    assert stream.state.absolute_e is False  # M83 before the first layer
    total = 0.0
    for layer in stream.layers():
        assert layer.start.absolute_e is False or layer.index == stream.layer_total - 1
        total += layer.extruded
        body = layer.body_state()
        assert body.retracted == 0.0  # the last extrusion happens primed
    assert total > 100  # mm of filament, summed from relative moves


def test_zhop_layer_z_is_the_print_height():
    fine, _ = pair("shape:box-20", "zhop")
    text = fine.read_text()
    assert "G1 F600 Z1.3" in text or "Z1.3" in text  # CuraEngine's hop of 1 mm over the first layer
    _, layers = heights(fine)
    assert layers[0][1] == pytest.approx(FIRST) and layers[1][1] == pytest.approx(FIRST + H0)


def test_streaming_from_an_iterator_and_chunks():
    fine, _ = pair("shape:box-20", "absolute")
    consumed = []

    def lines():
        with open(fine) as handle:
            for line in handle:
                consumed.append(1)
                yield line

    stream = read_layers(lines())
    layers = stream.layers()
    first = next(layers)
    total = sum(1 for _ in open(fine))
    assert len(consumed) < total / 3  # only a block around the preamble and the first layer was read
    assert first.number == 0
    text = fine.read_text()
    cut = text.index(";LAYER:3\n")
    chunked = read_layers(lines_of_chunks([text[:cut], text[cut:]]))
    assert [l.z for l in chunked.layers()] == [l.z for l in open_gcode(fine).layers()]


def test_state_interpreter():
    st = State()
    stats = advance(["G1 F1800 X10 Y0 E1\n", "G1 F1500 E-5\n", "G0 F3000 X20 Z0.4\n", "G1 F1500 E1\n",
                     "G1 X30 E2 ; comment\n", "M106 S128\n", "M104 S205\n", "G92 E0\n", "M204 S500\n"], st)
    assert (st.x, st.z, st.e, st.f) == (30.0, 0.4, 0.0, 1500.0)
    assert st.retracted == 0.0 and st.fan == 128 and st.hotend == 205 and st.sticky["M204"] == "M204 S500"
    assert stats.first_z == 0.0 and stats.last_extrusion == 4 and stats.extruded == pytest.approx(2.0)
    advance(["G10\n", "M83\n", "G1 E-2\n"], st)
    assert st.fw_retracted and not st.absolute_e and st.retracted == 2.0


@pytest.mark.skipif(not shutil.which("prusa-slicer"), reason="prusa-slicer absent")
def test_prusaslicer_gcode():
    stl = CACHE / "prusa-box.stl"
    mesh("shape:box-20").export(stl)
    out = CACHE / "prusa-box.gcode"
    if not out.exists():
        subprocess.run(["prusa-slicer", "--export-gcode", "--layer-height", "0.2", "--first-layer-height", "0.3",
                        "--fill-density", "10%", "-o", str(out), str(stl)], check=True, capture_output=True,
                       timeout=120)
    stream = open_gcode(out)
    layers = [(layer.z, layer.extruded) for layer in stream.layers()]
    assert stream.info.slicer == "prusaslicer" and stream.info.style == "prusa"
    assert stream.info.flavor == "reprap" and stream.info.filament_diameter == 1.75
    assert layers[0][0] == pytest.approx(0.3)
    assert {round(b[0] - a[0], 4) for a, b in zip(layers, layers[1:])} == {0.2}
    assert layers[-1][0] == pytest.approx(20.0, abs=0.21)
    footer = next(l for l in stream.epilogue if l.startswith("; filament used [mm]"))
    assert sum(e for _, e in layers) == pytest.approx(float(footer.split("=")[1]), rel=0.01)


# --- bad input ---------------------------------------------------------------------------------

def bad(tmp_path, name, data, *words):
    path = tmp_path / name
    path.write_bytes(data) if isinstance(data, bytes) else path.write_text(data)
    with pytest.raises(LayerCodeError) as err:
        for _ in open_gcode(path).layers():
            pass
    assert any(w in str(err.value) for w in words), str(err.value)


def test_bad_files(tmp_path):
    fine, _ = pair("shape:box-20", "absolute")
    text = fine.read_text()
    bad(tmp_path, "truncated.gcode", text[: len(text) // 2], "truncated")
    bad(tmp_path, "cut-in-last-layer.gcode", text[: text.rindex(";TIME_ELAPSED")], "truncated")
    bad(tmp_path, "notes.gcode", "just some notes\nno G-code here\n", "no layer markers")
    bad(tmp_path, "nolayers.gcode", "G28\nG1 X10 Y10 E1\nG1 X20 E2\n", "no layer markers")
    bad(tmp_path, "mesh.gcode", (CACHE / "prusa-box.stl").read_bytes() if (CACHE / "prusa-box.stl").exists()
        else b"\x00\x01binary" * 100, "not a text G-code", "no layer markers")
    bad(tmp_path, "zip.gcode", b"PK\x03\x04" + b"\x00" * 100, "not a text G-code")
    bad(tmp_path, "empty.gcode", "", "empty")
    bad(tmp_path, "flavour.gcode", text.replace(";FLAVOR:Marlin", ";FLAVOR:Makerbot", 1), "unknown G-code flavour")
    bad(tmp_path, "marker.gcode", text.replace(";LAYER:7\n", ";LAYER:seven\n", 1), "malformed layer marker")


@pytest.mark.parametrize("mode", ["absolute", "relative", "zhop", "ultigcode"])
def test_fast_and_general_interpreters_agree(mode):
    """The fast path (X/Y/F compared as text) gives what the general interpreter gives."""
    fine, _ = pair("shape:box-20", mode)
    fast = list(open_gcode(fine).layers())
    slow = list(open_gcode(fine, timing=True).layers())  # timing forces the general interpreter
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow):
        assert (a.z, a.body_end, a.first_extrusion, a.first_z_set) == (b.z, b.body_end, b.first_extrusion,
                                                                       b.first_z_set)
        assert a.extruded == pytest.approx(b.extruded, abs=1e-9)
        for name in ("x", "y", "z", "e", "f", "retracted", "fw_retracted", "fan", "absolute_e"):
            assert getattr(a.end, name) == pytest.approx(getattr(b.end, name), abs=1e-9), (a.index, name)
    assert any(layer.move_time > 0 for layer in slow)
