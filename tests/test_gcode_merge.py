"""Coarse layers built from the fine slice alone (`merge`), on real CuraEngine slices."""

from __future__ import annotations

import math

import pytest

from test_gcode_support import K, pair, plan_for, replay

from layercode.errors import LayerCodeError
from layercode.gcode import merge_chunks, merge_file, open_gcode, verify_file
from layercode.gcode.engine import index_slice
from layercode.gcode.merge import pick_fine_layers


@pytest.mark.parametrize("mode", ["absolute", "relative", "ultigcode"])
def test_merge_decodes_and_keeps_the_physics(tmp_path, mode):
    fine, _ = pair("shape:box-20", mode)
    plan = plan_for("shape:box-20")
    out = tmp_path / "merged.gcode"
    report = merge_file(fine, plan, out, max_flow=None)
    r = replay(out)
    assert r.problems == [], r.problems[:5]
    source = replay(fine)
    # Coarse layers carry k times the extrusion per mm of the fine layer they copy, no more.
    assert r.max_ratio <= source.max_ratio * K * 1.0001
    idx = index_slice(open_gcode(fine))
    zs = [z for _, z, _ in r.layers]
    for (number, z, e), bottom in zip(r.layers, [0.0] + zs[:-1]):
        thickness = z - bottom
        if number > 0 and abs(thickness - 0.3) < 2e-3:
            assert any(abs(e - K * fe) < 1e-3 * max(1.0, fe) for fe in idx.extruded), (number, z, e)
    result = verify_file(out)
    assert result.found and result.id == plan.payload["id"]
    assert report.coarse_layers == result.layers["coarse"]
    assert abs(report.extruded - sum(e for _, _, e in r.layers)) < 1e-2 * report.extruded


def test_the_flow_limit_slows_coarse_extrusions(tmp_path):
    fine, _ = pair("shape:box-20", "absolute")
    plan = plan_for("shape:box-20")
    out = tmp_path / "capped.gcode"
    merge_file(fine, plan, out, max_flow=5.0, filament_diameter=2.85)
    area = math.pi * 2.85 ** 2 / 4
    x = y = e = f = 0.0
    flows = []
    for line in out.read_text().splitlines():
        if line.startswith(("G0 ", "G1 ")):
            w = {t[0]: float(t[1:]) for t in line.split(";")[0].split()[1:]}
            f = w.get("F", f)
            nx, ny = w.get("X", x), w.get("Y", y)
            if "E" in w:
                de = w["E"] - e
                e = w["E"]
                length = math.hypot(nx - x, ny - y)
                if de > 0 and length > 0.5:
                    flows.append(de * area / (length / (f / 60)))
            x, y = nx, ny
        elif line.startswith("G92 E"):
            e = float(line.split()[1][1:])
    assert 4.9 < max(flows) <= 5.0 * 1.01  # fine layers run at about 3.6 mm³/s, coarse ones would at 3×
    uncapped = tmp_path / "free.gcode"
    merge_file(fine, plan, uncapped, max_flow=None)
    assert verify_file(out).time_s > verify_file(uncapped).time_s


def test_pick_uses_the_fine_layer_nearest_the_middle():
    plan = plan_for("shape:box-20")
    tops = [round(0.3 + 0.1 * i, 6) for i in range(198)]
    picks = pick_fine_layers(tops, plan, 0.1, 3)
    white = [(i, top) for kind, i, top in picks if kind == "coarse"]
    assert white
    for i, top in white:
        assert abs(tops[i] - (top - 0.1)) < 1e-6  # middle of three: one below the coarse top
    black = [i for kind, i, _ in picks if kind == "fine"]
    assert len(set(black)) == len(black)


def test_merge_chunks_and_refusals(tmp_path):
    fine, _ = pair("shape:box-20", "absolute")
    plan = plan_for("shape:box-20")
    text = fine.read_text()
    chunks = [text[: text.index(";LAYER:0")], text[text.index(";LAYER:0"):]]
    out = tmp_path / "m.gcode"
    merge_file(fine, plan, out)
    assert "".join(merge_chunks(chunks, plan)) == out.read_text()
    plan.printing = None
    with pytest.raises(LayerCodeError, match="printing heights"):
        merge_file(fine, plan, tmp_path / "x.gcode")
    assert not (tmp_path / "x.gcode").exists()
    _, coarse = pair("shape:box-20", "absolute")
    with pytest.raises(LayerCodeError, match="fine layer height"):
        merge_file(coarse, plan_for("shape:box-20"), tmp_path / "x.gcode")
    with pytest.raises(LayerCodeError, match="max-flow"):
        merge_file(fine, plan_for("shape:box-20"), tmp_path / "x.gcode", max_flow=-1)
    assert not (tmp_path / "x.gcode").exists()


def test_white_first_and_last_coding_layers(tmp_path):
    """A plan starting (and ending) white: the first layer is kept as it is, the rebuilt last
    layer hands the end G-code the state it expects."""
    from layercode.gcode import splice_files
    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan

    plan = make_plan(20.0, 0x33, PayloadFormat(bits=8, check="crc4"), h=0.6, printing=Printing(0.1, 3, 0.3),
                     first_color="white")
    assert plan.layers[0].color == "white" and plan.layers[-1].color == "white"
    fine, coarse = pair("shape:box-20", "absolute")
    for name, run in (("merged", lambda out: merge_file(fine, plan, out)),
                      ("spliced", lambda out: splice_files(fine, coarse, plan, out))):
        out = tmp_path / f"{name}.gcode"
        run(out)
        r = replay(out)
        assert r.problems == [], (name, r.problems[:3])
        assert r.layers[0][1] == pytest.approx(0.3) and r.layers[1][1] == pytest.approx(0.6)
        result = verify_file(out)
        assert result.found and result.id == 0x33, name
        assert result.coding_layers[0][1] == "coarse"
