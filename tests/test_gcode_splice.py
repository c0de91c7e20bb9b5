"""Splicing real CuraEngine slices (fine h0 = 0.1, coarse h1 = 0.3) along a layer plan."""

from __future__ import annotations

import pytest

from test_gcode_support import FIRST, H0, K, MODES, REAL_MESHES, pair, part_height, plan_for, replay, sliced

from layercode.errors import LayerCodeError
from layercode.gcode import open_gcode, splice_chunks, splice_files, splice_lines, verify_file
from layercode.gcode.engine import index_slice


def spliced(tmp_path, mesh_name, mode, **plan_args):
    fine, coarse = pair(mesh_name, mode)
    plan = plan_for(mesh_name, **plan_args)
    out = tmp_path / f"{mode}.gcode"
    report = splice_files(fine, coarse, plan, out)
    return plan, out, report, (fine, coarse)


def check_physics(out, sources, plan, report):
    r = replay(out)
    assert r.problems == [], r.problems[:5]
    source_ratio = max(replay(p).max_ratio for p in sources)
    assert r.max_ratio <= source_ratio * 1.0001, "an extrusion jump (E not re-synced)"
    # Every output layer extrudes what its source layer extruded (E continuity through G92s).
    fine_idx = index_slice(open_gcode(sources[0]))
    coarse_idx = index_slice(open_gcode(sources[1]))
    expected = {}
    for z, e in zip(fine_idx.z, fine_idx.extruded):
        expected.setdefault(round(z, 3), []).append(e)
    for z, e in zip(coarse_idx.z, coarse_idx.extruded):
        expected.setdefault(round(z, 3), []).append(e)
    for number, z, e in r.layers:
        assert any(abs(e - want) <= 1e-3 * max(1.0, want) for want in expected[round(z, 3)]), (number, z, e)
    # Layers renumbered 0..n-1, heights rise, thickness fine in black and coarse in white coding layers.
    assert [n for n, _, _ in r.layers] == list(range(report.layers))
    zs = [z for _, z, _ in r.layers]
    assert all(b > a for a, b in zip(zs, zs[1:]))
    for a, b in zip(zs, zs[1:]):
        want = H0 if plan.color_at((a + b) / 2) == "black" else H0 * K
        assert abs((b - a) - want) < 2e-3, (a, b, want)
    assert r.switches == report.switches == len(plan.layers) - 1
    text = out.read_text()
    assert f";LAYER_COUNT:{report.layers}\n" in text
    assert ";TIME:6666" not in text


@pytest.mark.parametrize("mode", list(MODES))
def test_splice_every_extrusion_mode(tmp_path, mode):
    plan, out, report, sources = spliced(tmp_path, "shape:box-20", mode)
    check_physics(out, sources, plan, report)
    result = verify_file(out)
    assert result.found and result.id == plan.payload["id"] and result.check == "ok"
    assert result.bits == plan.code_bits
    assert result.time_s < result.fine_time_s  # coarse layers print faster
    if mode == "zhop":  # switches hop like the slices do: 1 mm over the travel, then down to the layer
        lines = out.read_text().splitlines()
        starts = [i for i, line in enumerate(lines) if "LayerCode switch: retract" in line]
        for i in starts:
            zs = [float(w[1:]) for line in lines[i + 1: i + 5] for w in line.split() if w.startswith("Z")]
            assert len(zs) == 2 and zs[0] == pytest.approx(zs[1] + 1.0), lines[i: i + 5]
    if mode in ("firmware", "ultigcode", "volumetric"):
        assert "G10 ; LayerCode switch" in out.read_text()
    else:
        assert "LayerCode switch: retract" in out.read_text()


def test_splice_two_copies_on_a_vase(tmp_path):
    plan, out, report, sources = spliced(tmp_path, "shape:vase-22", "absolute", h=0.3, payload_id=0x3C)
    assert plan.copies == 2
    check_physics(out, sources, plan, report)
    result = verify_file(out)
    assert result.found and result.id == 0x3C
    assert [c["id"] for c in result.copies] == [0x3C, 0x3C]


@pytest.mark.parametrize("name", REAL_MESHES)
def test_splice_real_meshes(tmp_path, name):
    height = part_height(name)
    h = 0.6 if height >= 18 else 0.3
    plan, out, report, sources = spliced(tmp_path, name, "absolute", h=h, payload_id=0x5A)
    check_physics(out, sources, plan, report)
    assert verify_file(out).id == 0x5A


def test_splice_chunks_matches_the_file(tmp_path):
    plan, out, report, (fine, coarse) = spliced(tmp_path, "shape:box-20", "absolute")

    def chunks(path):
        """Cura's gcode_dict layout: header, start G-code + ;LAYER_COUNT, one chunk per layer."""
        parts, current = [], []
        for line in path.read_text().splitlines(True):
            if line.startswith(";LAYER:") or (len(parts) == 0 and current and current[-1].startswith(";Generated")):
                parts.append("".join(current))
                current = []
            current.append(line)
        parts.append("".join(current))
        assert parts[0].startswith(";FLAVOR") and parts[2].startswith(";LAYER:0")
        return parts

    got = splice_chunks(chunks(fine), chunks(coarse), plan)
    assert "".join(got) == out.read_text()
    lines = list(splice_lines(fine.read_text().splitlines(), coarse.read_text().splitlines(True), plan))
    assert all(line.endswith("\n") and line.count("\n") == 1 for line in lines)
    assert "".join(lines) == out.read_text()
    assert got[0].startswith(";FLAVOR:") and ";LAYERCODE:splice" in got[0]
    assert got[1].rstrip().endswith(f";LAYER_COUNT:{report.layers}")
    assert len(got) == 2 + report.layers + 1
    assert all(chunk.startswith(f";LAYER:{n}\n") for n, chunk in enumerate(got[2:-1]))


def test_header_figures(tmp_path):
    plan, out, report, (fine, _) = spliced(tmp_path, "shape:box-20", "absolute")
    header = out.read_text().split(";LAYER:0", 1)[0]
    time_line = next(l for l in header.splitlines() if l.startswith(";TIME:"))
    assert abs(int(time_line[6:]) - report.seconds) <= 1
    filament = next(l for l in header.splitlines() if l.startswith(";Filament used:"))
    assert abs(float(filament.split(":")[1].strip().rstrip("m")) - report.extruded / 1000) < 1e-4
    fine_layers = sum(1 for _ in open_gcode(fine).layers())
    assert report.fine_layers + report.coarse_layers * K < fine_layers + K
    assert f";MAXZ:{report.max_z:g}" in header


# --- refusals ---------------------------------------------------------------------------------

def refuse(tmp_path, fine, coarse, plan, *words):
    out = tmp_path / "out.gcode"
    with pytest.raises(LayerCodeError) as err:
        splice_files(fine, coarse, plan, out)
    assert not out.exists() and not list(tmp_path.glob(".out.gcode*"))
    message = str(err.value).lower()
    assert any(w in message for w in words), message
    return message


def test_refuses_mismatched_slices(tmp_path):
    plan = plan_for("shape:box-20")
    fine, coarse = pair("shape:box-20", "absolute")
    _, rel_coarse = pair("shape:box-20", "relative")
    refuse(tmp_path, fine, rel_coarse, plan, "extrusion mode")
    _, um2_coarse = pair("shape:box-20", "ultigcode")
    refuse(tmp_path, fine, um2_coarse, plan, "flavour")
    _, fw_coarse = pair("shape:box-20", "firmware")
    refuse(tmp_path, fine, fw_coarse, plan, "firmware retraction")
    other_first = sliced("shape:box-20", "absolute", 0.3, 0.2)
    refuse(tmp_path, fine, other_first, plan, "first layer")
    refuse(tmp_path, coarse, fine, plan, "not thicker", "fine layer height")


def test_refuses_unrelated_slices(tmp_path):
    plan = plan_for("shape:box-20")
    fine, _ = pair("shape:box-20", "absolute")
    _, vase_coarse = pair("shape:vase-22", "absolute")
    refuse(tmp_path, fine, vase_coarse, plan, "different parts", "tall")


def test_refuses_switches_off_the_grid(tmp_path):
    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan

    fine, coarse = pair("shape:box-20", "absolute")
    # A plan for k = 2 puts boundaries at 0.2 mm steps: many are not on the 0.3 mm grid.
    off = make_plan(20.0, 0xA5, PayloadFormat(bits=8, check="crc4"), h=0.4, printing=Printing(0.1, 2, FIRST))
    refuse(tmp_path, fine, coarse, off, "not a layer top", "coarse layer height")
    off.printing = None
    refuse(tmp_path, fine, coarse, off, "not a layer top")


def test_refuses_a_model_too_short(tmp_path):
    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan

    with pytest.raises(LayerCodeError, match="short"):
        make_plan(4.0, 0xA5, PayloadFormat(bits=8, check="crc4"), h=0.6, printing=Printing(H0, K, FIRST))
    tall_plan = plan_for("shape:box-30")
    fine, coarse = pair("shape:box-20", "absolute")
    refuse(tmp_path, fine, coarse, tall_plan, "too short")


def test_refuses_a_plan_for_another_height(tmp_path):
    plan = plan_for("shape:box-20")
    fine, coarse = pair("shape:box-30", "absolute")
    refuse(tmp_path, fine, coarse, plan, "plan is for a part")


def test_never_overwrites_an_input(tmp_path):
    fine, coarse = pair("shape:box-20", "absolute")
    copy = tmp_path / "fine.gcode"
    copy.write_bytes(fine.read_bytes())
    with pytest.raises(LayerCodeError, match="input"):
        splice_files(copy, coarse, plan_for("shape:box-20"), copy)
    assert copy.read_bytes() == fine.read_bytes()


def test_splice_prusaslicer_slices(tmp_path):
    from test_gcode_support import prusa_sliced

    fine, coarse = prusa_sliced("shape:box-20", H0), prusa_sliced("shape:box-20", H0 * K)
    plan = plan_for("shape:box-20", payload_id=0x4B)
    out = tmp_path / "prusa.gcode"
    report = splice_files(fine, coarse, plan, out)
    r = replay(out)
    assert r.problems == [], r.problems[:5]
    assert r.max_ratio <= max(replay(fine).max_ratio, replay(coarse).max_ratio) * 1.0001
    assert r.switches == report.switches == len(plan.layers) - 1
    result = verify_file(out)
    assert result.found and result.id == 0x4B
    footer = [line for line in out.read_text().splitlines() if line.startswith("; filament used [mm]")]
    assert footer and abs(float(footer[0].split("=")[1]) - report.extruded) < 0.01
