"""`layercode gcode verify|splice|merge` from the command line, and verify's decoding alone."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from test_gcode_support import pair, plan_for

from layercode.gcode.verify import coding_runs, decode_runs, thickness_classes

ROOT = Path(__file__).resolve().parents[1]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "layercode", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def spliced(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("verify")
    fine, coarse = pair("shape:box-20", "absolute")
    plan = plan_for("shape:box-20", payload_id=0x96)
    plan.save(tmp / "plan.json")
    out = tmp / "tagged.gcode"
    done = cli("gcode", "splice", "--fine", fine, "--coarse", coarse, "--plan", tmp / "plan.json", "-o", out)
    assert done.returncode == 0, done.stderr
    assert "switches" in done.stdout and "% vs the fine-only slice" in done.stdout
    return tmp, out, plan, fine


def test_verify_json_finds_the_id_without_the_plan(spliced):
    tmp, out, plan, fine = spliced
    done = cli("gcode", "verify", out, "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["found"] is True and result["id"] == 0x96 and result["check"] == "ok"
    assert result["bits"] == plan.code_bits
    assert result["layers"]["coarse"] > 0 and result["layers"]["fine"] > 0
    assert result["time_s"] < result["fine_time_s"]


def test_verify_text_and_formats(spliced):
    tmp, out, plan, fine = spliced
    done = cli("gcode", "verify", out)
    assert done.returncode == 0 and "tag found: ID 150" in done.stdout and "change -" in done.stdout
    assert cli("gcode", "verify", out, "--bits", "8", "--check", "crc4").returncode == 0
    wrong = cli("gcode", "verify", out, "--bits", "4", "--check", "crc8", "--json")
    assert wrong.returncode == 1 and json.loads(wrong.stdout)["found"] is False
    raw = json.loads(cli("gcode", "verify", out, "--raw", "--json").stdout)
    assert raw["found"] and raw["id"] == int(plan.code_bits, 2) and raw["check"] == "none"


def test_verify_untagged_and_bad_files(spliced, tmp_path):
    tmp, out, plan, fine = spliced
    untagged = cli("gcode", "verify", fine)
    assert untagged.returncode == 1 and "no tag found" in untagged.stdout
    (tmp_path / "notes.txt").write_text("hello\nworld\n")
    bad = cli("gcode", "verify", tmp_path / "notes.txt")
    assert bad.returncode == 2 and "no layer markers" in bad.stderr and "Traceback" not in bad.stderr
    missing = cli("gcode", "verify", tmp_path / "absent.gcode")
    assert missing.returncode == 2 and "does not exist" in missing.stderr


def test_merge_cli(spliced, tmp_path):
    tmp, out, plan, fine = spliced
    merged = tmp_path / "merged.gcode"
    done = cli("gcode", "merge", fine, "--plan", tmp / "plan.json", "-o", merged, "--max-flow", "8", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["coarse_layers"] > 0
    assert json.loads(cli("gcode", "verify", merged, "--json").stdout)["id"] == 0x96


def test_cli_errors_leave_no_output(spliced, tmp_path):
    tmp, out, plan, fine = spliced
    target = tmp_path / "never.gcode"
    done = cli("gcode", "splice", "--fine", fine, "--coarse", fine, "--plan", tmp / "plan.json", "-o", target)
    assert done.returncode == 2 and "error:" in done.stderr and "hint:" in done.stderr
    assert not target.exists() and list(tmp_path.iterdir()) == []


def test_decoding_from_thicknesses_alone():
    from layercode.payload import PayloadFormat
    from layercode.plan import Printing, make_plan

    plan = make_plan(30.0, 0x2D, PayloadFormat(bits=8, check="crc4"), h=0.3, printing=Printing(0.1, 3, 0.3))
    thickness = [0.3]
    z = 0.3
    while z < plan.height_mm - 1e-6:
        step = 0.1 if plan.color_at(z + 0.05) == "black" else 0.3
        thickness.append(step)
        z += step
    fine, coarse = thickness_classes(thickness)
    assert (fine, coarse) == (0.1, 0.3)
    runs = coding_runs(thickness, fine, coarse)
    assert len(runs) == len(plan.layers)
    copies, h = decode_runs(runs, None, 2.0, 4.0)
    assert abs(h - 0.3) < 1e-9 and len(copies) == plan.copies
    assert all(c["id"] == 0x2D and c["format"]["check"] == "crc4" for c in copies)
    thickness[12] = 0.3  # one wrong layer: a copy fails its check instead of giving a wrong ID
    copies, _ = decode_runs(coding_runs(thickness, fine, coarse), None, 2.0, 4.0)
    assert all(c["id"] in (0x2D, None) for c in copies)
