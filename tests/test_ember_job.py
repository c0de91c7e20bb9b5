import gzip
import io
import json
import re
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

from layercode.ember.inspect import inspect_job, png_header
from layercode.ember.job import build_job, ember_plan
from layercode.ember.schedule import runs
from layercode.ember.settings import known_settings
from layercode.errors import LayerCodeError
from layercode.mesh import orient_for_print
from layercode.payload import PayloadFormat

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def cylinder_with_hole(height=12.0):
    import manifold3d

    outer = manifold3d.Manifold.cylinder(height, 8.0, 8.0, 64)
    inner = manifold3d.Manifold.cylinder(height + 2, 3.0, 3.0, 64).translate((0, 0, -1))
    mesh = (outer - inner).to_mesh()
    return trimesh.Trimesh(mesh.vert_properties[:, :3], mesh.tri_verts)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("ember") / "job.tar.gz"
    mesh = orient_for_print(cylinder_with_hole(), "z")
    plan = ember_plan(12.0, 37, PayloadFormat(bits=6, check="crc4"), 50, copies=1)
    summary = build_job(mesh, plan, out, 50)
    return out, plan, summary, mesh


def members(path):
    with tarfile.open(path) as tar:
        return {m.name: tar.extractfile(m).read() for m in tar}


def test_job_layout_and_strict_types(built):
    path, plan, summary, _ = built
    files = members(path)
    assert summary.layers == 240
    assert sorted(n for n in files if n.endswith(".png")) == sorted(f"slice_{i}.png" for i in range(1, 241))
    assert png_header(files["slice_1.png"]) == (1280, 800, 8, 0)
    text = files["printsettings"].decode()
    settings = json.loads(text)["Settings"]
    assert settings["LayerThicknessMicrons"] == 50
    # integer settings without a decimal point, ...Sec settings with one
    assert re.search(r'"LayerThicknessMicrons": 50[,\n]', text)
    known = known_settings(patched=True)
    for key, default in known.items():
        if key in settings and isinstance(default, float):
            assert re.search(rf'"{key}": \d+\.\d+', text), key
        elif key in settings and isinstance(default, int):
            assert re.search(rf'"{key}": -?\d+[,\n]', text), key
    assert {"FirstExposureSec", "ModelExposureSec"} <= set(settings)
    assert "TraySwapLiftMicrons" in settings


def test_trays_follow_the_plan(built):
    path, plan, summary, _ = built
    rows = members(path)["layersettings.csv"].decode().splitlines()
    assert rows[0] == "Layer,TrayIndex"
    trays = [int(r.split(",")[1]) for r in rows[1:]]
    assert trays == summary.trays and trays[0] == 0
    # each run of trays is one coding layer: its thickness matches the plan's
    thick = [(last - first + 1) * 0.05 for first, last, _ in runs(trays)]
    planned = [layer.thickness for layer in plan.layers]
    assert len(thick) == len(planned)
    assert np.allclose(thick, planned, atol=1e-6)
    assert summary.swaps == len(planned) - 1


def test_slices_match_the_cross_section(built):
    path, _, _, mesh = built
    files = members(path)
    import cv2

    image = cv2.imdecode(np.frombuffer(files["slice_100.png"], np.uint8), cv2.IMREAD_UNCHANGED)
    area_mm2 = (image > 127).sum() * 0.05 ** 2
    assert area_mm2 == pytest.approx(np.pi * (8 ** 2 - 3 ** 2), rel=0.02)
    assert image[400, 640] == 0  # the hole in the middle


def test_inspect_accepts_and_reports(built):
    path, _, summary, _ = built
    report = inspect_job(path)
    assert report.ok, report.errors
    assert report.trays == summary.trays and report.swaps == summary.swaps
    assert report.swap_seconds > 0
    out = subprocess.run([sys.executable, "-m", "layercode", "ember", "inspect", str(path), "--json"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and json.loads(out.stdout)["swaps"] == summary.swaps


def test_stock_firmware_mode(tmp_path):
    mesh = orient_for_print(cylinder_with_hole(6.0), "z")
    plan = ember_plan(6.0, 5, PayloadFormat.raw(4), 100, copies=1)
    out = tmp_path / "stock.tar.gz"
    build_job(mesh, plan, out, 100, stock_firmware=True)
    assert inspect_job(out, patched=False).ok
    patched_job = tmp_path / "patched.tar.gz"
    build_job(mesh, plan, patched_job, 100)
    report = inspect_job(patched_job, patched=False)
    assert not report.ok and any("TraySwap" in e for e in report.errors)


def test_too_large_part_refused(tmp_path):
    box = trimesh.creation.box((70, 30, 20))
    plan = ember_plan(20.0, 1, PayloadFormat.raw(4), 50)
    out = tmp_path / "big.tar.gz"
    with pytest.raises(LayerCodeError, match="exceeds the Ember's 64 mm"):
        build_job(orient_for_print(box, "z"), plan, out, 50)
    assert not out.exists() and not list(tmp_path.iterdir())


def _tar(path, entries, kind=tarfile.REGTYPE):
    with tarfile.open(path, "w:gz") as tar:
        for name, data in entries:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            info.type = kind
            if kind == tarfile.SYMTYPE:
                info.linkname = "/etc/passwd"
                info.size = 0
            tar.addfile(info, io.BytesIO(data) if kind == tarfile.REGTYPE else None)


def _png(width=1280, height=800):
    import cv2

    return cv2.imencode(".png", np.zeros((height, width), np.uint8))[1].tobytes()


@pytest.mark.parametrize("entries, message", [
    ([("../slice_1.png", b"x")], "has a path"),
    ([("/tmp/slice_1.png", b"x")], "has a path"),
    ([("slice_1.png", _png()), ("slice_3.png", _png())], "not contiguous"),
    ([("slice_1.png", _png(640, 480))], "the Ember projects 1280×800"),
    ([("slice_1.png", b"not a png")], "not a PNG"),
    ([("slice_1.png", _png()), ("printsettings", b'{"Settings": {"LayerThicknessMicrons": 50.0}}')],
     "must be int"),
    ([("slice_1.png", _png()), ("printsettings", b'{"Settings": {"Bogus": 1}}')], "unknown setting"),
    ([("slice_1.png", _png()), ("layersettings.csv", b"Layer,TrayIndex\n1,1\n")], "first layer must be on tray 0"),
    ([("slice_1.png", _png()), ("layersettings.csv", b"Layer,TrayIndex,TrayIndex\n1,0,0\n")], "duplicate column"),
    ([("slice_1.png", _png()), ("layersettings.csv", b"Layer,TrayIndex\n1,0\n1,0\n")], "appears twice"),
])
def test_inspect_refuses_bad_jobs(tmp_path, entries, message):
    path = tmp_path / "bad.tar.gz"
    _tar(path, entries)
    try:
        report = inspect_job(path)
    except LayerCodeError as exc:
        assert message in str(exc)
        return
    assert not report.ok
    assert any(message in e for e in report.errors), report.errors


def test_inspect_refuses_links_and_oversized_members(tmp_path, monkeypatch):
    link = tmp_path / "link.tar.gz"
    _tar(link, [("slice_1.png", b"")], kind=tarfile.SYMTYPE)
    with pytest.raises(LayerCodeError, match="link or device"):
        inspect_job(link)
    import layercode.ember.inspect as insp

    monkeypatch.setattr(insp, "MAX_MEMBER_BYTES", 1000)
    big = tmp_path / "big.tar.gz"
    _tar(big, [("slice_1.png", b"\0" * 5000)])
    with pytest.raises(LayerCodeError, match="limit"):
        inspect_job(big)


def test_not_a_job(tmp_path):
    path = tmp_path / "x.tar.gz"
    path.write_bytes(b"hello")
    with pytest.raises(LayerCodeError, match="not a readable"):
        inspect_job(path)


def test_real_mesh(tmp_path):
    meshes = DATA / "meshes"
    if not meshes.is_dir():
        pytest.skip(f"shared data absent: {meshes}")
    name = "VoronDesign__Voron-0__STLs__Display__Display_Knob_x1.ply.gz"
    path = meshes / name
    if not path.exists():
        pytest.skip(f"{name} absent from shared data")
    out = tmp_path / "knob.tar.gz"
    res = subprocess.run([sys.executable, "-m", "layercode", "ember", "build", str(path), "--id", "9", "--bits", "8",
                          "--check", "crc4", "--layer-um", "50", "-o", str(out)], cwd=ROOT, capture_output=True, text=True)
    if res.returncode == 2 and "too" in res.stderr:
        pytest.fail(res.stderr)
    assert res.returncode == 0, res.stderr
    report = inspect_job(out)
    assert report.ok and report.swaps > 0
