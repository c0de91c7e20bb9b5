"""The `layercode` command on bad input: exit 2, ``error: …`` plus a hint, no traceback, no stray files.

Also: ``--help`` loads no heavy module, an interrupted write leaves nothing behind, an existing
output is replaced only after success, and ``plan`` prints a readable table and valid JSON.
All inputs are tiny files written here with the standard library.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import random
import signal
import struct
import subprocess
import sys
import tarfile
import time
import zlib
from pathlib import Path

import pytest

from layercode.atomic import atomic_open, check_not_input, check_writable
from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat
from layercode.plan import LayerPlan, Printing, make_plan

ROOT = Path(__file__).resolve().parents[1]
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
PYTHON = str(VENV_PYTHON) if VENV_PYTHON.exists() else sys.executable
HEAVY = ("numpy", "cv2", "trimesh", "scipy", "PIL", "serial", "usb", "manifold3d", "embreex", "shapely")


def cli(*args, timeout: float = 120):
    return subprocess.run([PYTHON, "-m", "layercode", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def expect_error(done, words: str, usage: bool = False) -> None:
    """Exit 2, no traceback, the problem named (any of ``words``, "|"-separated, case-insensitive)."""
    err = done.stderr
    assert "Traceback" not in err, err
    assert done.returncode == 2, (done.returncode, err)
    if usage:  # argparse's own check: usage, then "layercode CMD: error: …"
        assert err.startswith("usage: layercode") and ": error: " in err.strip().splitlines()[-1], err
    else:
        assert err.startswith("error: "), err
        assert "\nhint: " in err, f"no hint (what to do): {err}"
    assert any(w.lower() in err.lower() for w in words.split("|")), err


def snapshot(folder: Path) -> dict[str, str]:
    """Every file and folder below ``folder`` (hidden temporary files included) with a content hash."""
    found = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        found[key] = "<dir>" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return found


# --- small inputs, standard library only ----------------------------------------------------

def cube_stl(size: float = 20.0) -> bytes:
    """A closed binary STL cube, ``size`` mm, standing on z = 0."""
    triangles = []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0.0, size):
            corners = []
            for a, b in ((0, 0), (size, 0), (size, size), (0, size)):
                point = [0.0, 0.0, 0.0]
                point[axis], point[u], point[v] = side, a, b
                corners.append(point)
            if side == 0.0:
                corners.reverse()
            triangles += [(corners[0], corners[1], corners[2]), (corners[0], corners[2], corners[3])]
    body = b"".join(struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *p) for p in tri) + b"\0\0"
                    for tri in triangles)
    return b"cube".ljust(80, b" ") + struct.pack("<I", len(triangles)) + body


def noise_png(width: int = 64, height: int = 64, seed: int = 1) -> bytes:
    """An 8-bit grey PNG of random pixels (incompressible, so a cut file is missing image data)."""
    rng = random.Random(seed)
    raw = b"".join(b"\0" + rng.randbytes(width) for _ in range(height))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def cura_gcode(first: float, step: float, top: float) -> str:
    """A plain Cura-style G-code: one square perimeter per layer, ;TIME_ELAPSED after each."""
    heights = [first]
    while heights[-1] < top - 1e-9:
        heights.append(round(heights[-1] + step, 4))
    lines = [";FLAVOR:Marlin", ";Generated with Cura_SteamEngine 5.0.0", "G21", "G90", "M82", "G92 E0",
             f";LAYER_COUNT:{len(heights)}"]
    e = seconds = 0.0
    for i, z in enumerate(heights):
        lines += [f";LAYER:{i}", f"G0 F3000 X10 Y10 Z{z:.3f}", ";TYPE:WALL-OUTER"]
        for x, y in ((30, 10), (30, 30), (10, 30), (10, 10)):
            e += 0.5 * step / 0.1
            lines.append(f"G1 F1200 X{x} Y{y} E{e:.5f}")
        seconds += 2.0
        lines.append(f";TIME_ELAPSED:{seconds:.6f}")
    return "\n".join(lines + [";End of Gcode"]) + "\n"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """``good``: valid small inputs; ``bad``: missing, folder, empty, junk and truncated ones."""
    good = tmp_path_factory.mktemp("good")
    bad = tmp_path_factory.mktemp("bad")
    (good / "cube.stl").write_bytes(cube_stl())
    (good / "photo.png").write_bytes(noise_png())
    make_plan(20.0, 0xA5, PayloadFormat(bits=8, check="crc4"), copies=1,
              printing=Printing(0.1, 3, 0.3)).save(good / "plan.json")
    (good / "fine.gcode").write_text(cura_gcode(0.3, 0.1, 20.0))
    (good / "coarse.gcode").write_text(cura_gcode(0.3, 0.3, 20.0))

    junk = b"\0\x9c" + random.Random(7).randbytes(3000)  # starts with NUL: binary by any test
    for name in ("junk.stl", "junk.ply.gz", "junk.3mf", "junk.obj", "junk.png", "junk.gcode", "junk.tar.gz",
                 "junk.json"):
        (bad / name).write_bytes(junk)
    for name in ("empty.stl", "empty.png", "empty.gcode", "empty.tar.gz", "empty.json"):
        (bad / name).write_bytes(b"")
    (bad / "folder.stl").mkdir()
    ascii_cube = b"solid cube\n" + b"".join(
        b"facet normal 0 0 1\nouter loop\n" + b"".join(b"vertex %g %g %g\n" % (i, j, k) for i, j, k in
                                                        ((0, 0, n), (1, 0, n), (1, 1, n)))
        + b"endloop\nendfacet\n" for n in range(400)) + b"endsolid cube\n"
    packed = gzip.compress(ascii_cube)
    (bad / "cut.stl.gz").write_bytes(packed[: len(packed) // 2])
    png = noise_png()
    (bad / "cut.png").write_bytes(png[: len(png) * 3 // 5])
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for i in range(1, 4):
            data = random.Random(i).randbytes(20000)
            info = tarfile.TarInfo(f"slice_{i}.png")
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    job = buffer.getvalue()
    (bad / "cut.tar.gz").write_bytes(job[: len(job) // 2])
    before = snapshot(good), snapshot(bad)
    yield {"good": good, "bad": bad}
    assert (snapshot(good), snapshot(bad)) == before, "an input was changed"


def run_case(files, tmp_path, template: str, setup: tuple = ()):
    """Run ``template`` ({good}, {bad}, {out} filled in) with ``setup`` files made in {out} first."""
    out = tmp_path / "out"
    out.mkdir()
    for name in setup:
        source = files["good"] / name
        if name.endswith("/"):
            (out / name.rstrip("/")).mkdir()
        elif source.exists():
            (out / name).write_bytes(source.read_bytes())
        else:
            (out / name).write_bytes((files["bad"] / "junk.3mf").read_bytes())
    before = snapshot(out)
    args = [part.format(good=files["good"], bad=files["bad"], out=out) for part in template.split()]
    done = cli(*args)
    return done, out, before


# --- --help -----------------------------------------------------------------------------------

HELP_PROBE = r"""
import argparse, contextlib, io, json, sys, time
from layercode.cli import build_parser, main

def paths(parser, prefix=()):
    yield prefix
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from paths(child, prefix + (name,))

started = time.perf_counter()
report = {}
for argv in list(paths(build_parser())):
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        try:
            main([*argv, "--help"])
            code = None
        except SystemExit as exc:
            code = exc.code
    report[" ".join(argv)] = {"code": code, "text": text.getvalue()}
print(json.dumps({"help": report, "modules": sorted(sys.modules), "seconds": time.perf_counter() - started}))
"""


def test_every_help_text_loads_no_heavy_module():
    done = subprocess.run([PYTHON, "-c", HELP_PROBE], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    probe = json.loads(done.stdout)
    helps = probe["help"]
    expected = {"", "plan", "encode", "render", "decode", "gcode splice", "gcode merge", "gcode verify",
                "ember build", "ember inspect", "ember upload", "ember status", "print", "demo"}
    assert expected <= set(helps), sorted(helps)
    for command, result in helps.items():
        assert result["code"] == 0 and result["text"].startswith("usage: layercode"), command
    loaded = sorted({name.split(".")[0] for name in probe["modules"]} & set(HEAVY))
    assert loaded == [], f"--help imported {loaded}"
    from layercode.shapes import SHAPES  # the render help lists every generated shape
    render_help = " ".join(helps["render"]["text"].split())
    for name, (_, description) in SHAPES.items():
        assert f"{name}: {' '.join(description.split())}" in render_help
    print(f"\n{len(helps)} help texts in {probe['seconds']:.2f} s")


def test_import_time_of_help_names_no_heavy_module():
    started = time.perf_counter()
    done = subprocess.run([PYTHON, "-X", "importtime", "-m", "layercode", "render", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    seconds = time.perf_counter() - started
    assert done.returncode == 0 and "shape:NAME" in done.stdout
    imported = [line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()
                if line.startswith("import time:")]
    assert "layercode.shapes" in imported  # render's own import (import_module calls are not listed)
    heavy = sorted({name.split(".")[0] for name in imported} & set(HEAVY))
    assert heavy == [], heavy
    print(f"\nlayercode render --help: {seconds:.2f} s wall, {len(imported)} modules")


# --- bad input files ------------------------------------------------------------------------

BAD_INPUTS = [
    ("plan {bad}/missing.stl --id 5", "does not exist"),
    ("plan {bad}/folder.stl --id 5", "not a file"),
    ("plan {bad}/empty.stl --id 5", "empty"),
    ("plan {bad}/junk.stl --id 5", "not binary STL"),
    ("plan {bad}/junk.ply.gz --id 5", "gzip"),
    ("plan {bad}/cut.stl.gz --id 5", "truncated"),
    ("plan {bad}/junk.3mf --id 5", "3MF"),
    ("plan {bad}/junk.obj --id 5", "binary data"),
    ("render {good}/cube.stl --plan {bad}/junk.json --size 32 -o {out}/photo.png", "not a text file"),
    ("ember inspect {bad}/empty.tar.gz", "empty"),
    ("ember inspect {bad}/junk.tar.gz", "neither"),
    ("ember inspect {bad}/cut.tar.gz", "ended before|truncated"),
    ("ember upload {bad}/junk.tar.gz --host 127.0.0.1:9 --via http --timeout 1", "not a gzip"),
    ("print {bad}/junk.gcode --port /dev/null", "binary"),
    ("decode {bad}/junk.png", "not an image"),
    ("decode {bad}/cut.png", "truncated"),
    ("gcode merge {good}/fine.gcode --plan {bad}/empty.json -o {out}/tagged.gcode", "empty"),
    ("gcode splice --fine {bad}/missing.gcode --coarse {good}/coarse.gcode --plan {good}/plan.json "
     "-o {out}/tagged.gcode", "does not exist"),
]


@pytest.mark.parametrize("template,words", BAD_INPUTS, ids=[t.split(" -")[0] for t, _ in BAD_INPUTS])
def test_bad_input_files(files, tmp_path, template, words):
    done, out, before = run_case(files, tmp_path, template)
    expect_error(done, words)
    assert snapshot(out) == before == {}


# --- outputs: missing folder, a folder, an input ----------------------------------------------

BAD_OUTPUTS = [
    ("plan {good}/cube.stl --id 5 -o {out}/missing/plan.json", (), "does not exist"),
    ("plan {good}/cube.stl --id 5 -o {out}/plan.json", ("plan.json/",), "folder"),
    ("plan {out}/cube.stl --id 5 -o {out}/cube.stl", ("cube.stl",), "same file"),
    ("encode {good}/cube.stl --id 5 -o {out}/part.3mf", ("part.3mf/",), "folder"),
    ("encode {out}/part.3mf --id 5 -o {out}/part.3mf", ("part.3mf",), "input"),
    ("encode shape:box --id 5 -o {out}/part.3mf --save-plan {out}/part.3mf", (), "same file"),
    ("render {good}/cube.stl --id 5 --size 32 -o {out}/missing/photo.png", (), "does not exist"),
    ("ember build {good}/cube.stl --id 5 -o {out}/job.zip", (), ".tar.gz"),
    ("ember build {good}/cube.stl --id 5 -o {out}/job.tar.gz --plan {out}/job.tar.gz", (), "same file"),
    ("decode {out}/photo.png --overlay {out}/photo.png", ("photo.png",), "same file"),
    ("decode {good}/photo.png --overlay {out}/overlay.png", ("overlay.png/",), "folder"),
    ("gcode merge {out}/fine.gcode --plan {good}/plan.json -o {out}/fine.gcode", ("fine.gcode",), "same file"),
]


@pytest.mark.parametrize("template,setup,words", BAD_OUTPUTS,
                         ids=[t.split(" -")[0] + " " + w for t, _, w in BAD_OUTPUTS])
def test_bad_outputs_write_nothing(files, tmp_path, template, setup, words):
    done, out, before = run_case(files, tmp_path, template, setup)
    expect_error(done, words)
    assert snapshot(out) == before  # nothing new, nothing changed


def test_gcode_merge_writes_with_these_inputs(files, tmp_path):
    """The G-code and plan above are valid: the refusals above and below are about the paths."""
    done = cli("gcode", "merge", files["good"] / "fine.gcode", "--plan", files["good"] / "plan.json",
               "-o", tmp_path / "tagged.gcode")
    assert done.returncode == 0, done.stderr
    assert sorted(os.listdir(tmp_path)) == ["tagged.gcode"]


@pytest.mark.parametrize("action", ["merge", "splice"])
def test_gcode_output_equal_to_the_plan_is_refused(files, tmp_path, action):
    template = ("gcode merge {good}/fine.gcode --plan {out}/plan.json -o {out}/plan.json" if action == "merge" else
                "gcode splice --fine {good}/fine.gcode --coarse {good}/coarse.gcode --plan {out}/plan.json "
                "-o {out}/plan.json")
    done, out, before = run_case(files, tmp_path, template, ("plan.json",))
    assert snapshot(out) == before, "the plan was overwritten"
    expect_error(done, "same file|input")


def test_decode_refuses_an_odd_ecc(files):
    expect_error(cli("decode", files["good"] / "photo.png", "--ecc", 3), "even")


# --- invalid numbers and conflicting options --------------------------------------------------

BAD_OPTIONS = [
    ("plan {good}/cube.stl --id 5 --h nan", "positive number"),
    ("plan {good}/cube.stl --id 5 --h 0.001", "thinner"),
    ("plan {good}/cube.stl --id 5 --copies 0", "at least 1"),
    ("plan {good}/cube.stl --id 5 --copies 1000", "thinner"),
    ("plan {good}/cube.stl --id 300 --bits 8", "needs 9 bits"),
    ("plan {good}/cube.stl --id 5 --bits 100000", "at most 128"),
    ("plan {good}/cube.stl --id -1", "non-negative"),
    ("plan {good}/cube.stl --id 5 -N inf", "finite"),
    ("plan {good}/cube.stl --id 5 --raw --check crc8", "--raw"),
    ("encode shape:box --id 5 --h0 0 -o {out}/part.3mf", "--h0"),
    ("encode shape:box --id 5 --method two-color --slicer cura -o {out}/plan.json", "two-color"),
    ("render shape:box --id 5 --fov 0 -o {out}/photo.png", "field of view"),
    ("render shape:box --id 5 --plan {good}/plan.json -o {out}/photo.png", "either --plan or --id"),
    ("ember build shape:box --id 5 --copies 0 -o {out}/job.tar.gz", "at least 1"),
    ("print {good}/fine.gcode --port /dev/null --timeout nan", "--timeout"),
    ("ember status --host 127.0.0.1:9 --watch 0", "--watch"),
    ("demo --out {out}/demo --view abc", "--view"),
]


@pytest.mark.parametrize("template,words", BAD_OPTIONS, ids=[t.split(" -o")[0] for t, _ in BAD_OPTIONS])
def test_bad_options(files, tmp_path, template, words):
    done, out, before = run_case(files, tmp_path, template)
    expect_error(done, words)
    assert snapshot(out) == before == {}


@pytest.mark.parametrize("template,words", [
    ("plan {good}/cube.stl --id 5 --h 0.4 --copies 2", "not allowed with"),
    ("render shape:box --id 5 --size 0 -o {out}/photo.png", "--size"),
])
def test_argparse_refusals(files, tmp_path, template, words):
    done, out, before = run_case(files, tmp_path, template)
    expect_error(done, words)
    assert snapshot(out) == before == {}


# --- atomic outputs ---------------------------------------------------------------------------

@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_write_leaves_the_old_output(tmp_path, sig, code):
    target = tmp_path / "job.tar.gz"
    target.write_bytes(b"the previous job")
    # a suite started in the background inherits SIGINT ignored, and Python keeps it ignored
    process = subprocess.Popen([PYTHON, "-m", "layercode", "ember", "build", "shape:box", "--id", "5",
                                "--layer-um", "25", "-o", str(target)], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not any(p.name.endswith(".part") for p in tmp_path.iterdir()):
            assert process.poll() is None and time.monotonic() < deadline, process.communicate()
            time.sleep(0.02)
        time.sleep(0.3)  # well inside the write: 1600 slices take seconds
        assert process.poll() is None, "the build ended before it could be interrupted"
        process.send_signal(sig)
        _, err = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == code, err
    assert "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["job.tar.gz"]
    assert target.read_bytes() == b"the previous job"


def test_a_failed_run_keeps_the_output_and_a_good_one_replaces_it(files, tmp_path):
    target = tmp_path / "plan.json"
    target.write_text("old")
    failed = cli("plan", files["good"] / "cube.stl", "--id", 5, "--copies", 1000, "-o", target)
    expect_error(failed, "thinner")
    assert target.read_text() == "old"
    done = cli("plan", files["good"] / "cube.stl", "--id", 1234, "--bits", 12, "--check", "crc4", "--json",
               "-o", target)
    assert done.returncode == 0, done.stderr
    assert json.loads(target.read_text()) == json.loads(done.stdout)
    assert sorted(os.listdir(tmp_path)) == ["plan.json"]


def test_atomic_open_in_process(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(target) as handle:
            handle.write("half")
            raise RuntimeError("stop")
    assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["out.txt"]
    with atomic_open(target) as handle:
        handle.write("new")
    assert target.read_text() == "new" and sorted(os.listdir(tmp_path)) == ["out.txt"]
    with pytest.raises(LayerCodeError, match="folder"):
        check_writable(tmp_path)
    os.link(target, tmp_path / "alias.txt")
    with pytest.raises(LayerCodeError, match="same file"):
        check_not_input(tmp_path / "alias.txt", target)


# --- plan output ------------------------------------------------------------------------------

def test_plan_prints_a_table_matching_its_json(files):
    args = ("plan", files["good"] / "cube.stl", "--id", 1234, "--bits", 12, "--check", "crc4", "--copies", 2)
    text, as_json = cli(*args), cli(*args, "--json")
    assert text.returncode == as_json.returncode == 0, text.stderr + as_json.stderr
    plan = LayerPlan.from_json(as_json.stdout)
    assert plan.payload["id"] == 1234 and plan.copies == 2 and plan.height_mm == pytest.approx(20.0)
    lines = text.stdout.splitlines()
    assert "ID 1234" in lines[0] and "2 copies" in lines[0] and "20.000 mm" in lines[0]
    assert lines[1] == f"code bits: {plan.code_bits}"
    assert lines[2].split() == ["#", "start", "end", "units", "colour", "role"]
    rows = [line.split() for line in lines[3:]]
    assert len(rows) == len(plan.layers)
    for i, (row, layer) in enumerate(zip(rows, plan.layers)):
        assert row[0] == str(i) and row[4:] == [layer.color, layer.role]
        assert float(row[1]) == pytest.approx(layer.start, abs=5e-4)
        assert float(row[2]) == pytest.approx(layer.end, abs=5e-4)
        assert float(row[3]) == pytest.approx(layer.units, abs=5e-3)


def test_cad_build_refuses_a_file_as_its_output_folder(tmp_path):
    target = tmp_path / "plate.step"
    target.write_text("not a folder")
    done = subprocess.run([PYTHON, "-m", "hardware_cad.build", "--out", str(target)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    expect_error(done, "not a folder")
    assert sorted(os.listdir(tmp_path)) == ["plate.step"] and target.read_text() == "not a folder"


def test_decode_overlays_must_not_collide(tmp_path):
    import cv2
    import numpy as np

    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        cv2.imwrite(str(tmp_path / folder / "x.png"), np.zeros((20, 20, 3), np.uint8))
    (tmp_path / "out").mkdir()
    done = cli("decode", tmp_path / "a" / "x.png", tmp_path / "b" / "x.png", "--overlay",
               str(tmp_path / "out" / "{stem}.png"))
    expect_error(done, "same overlay")
    assert os.listdir(tmp_path / "out") == []
