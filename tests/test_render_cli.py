import subprocess
import sys
from pathlib import Path

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def layercode(*args):
    return subprocess.run([sys.executable, "-m", "layercode", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_renders_a_generated_shape_to_png(tmp_path):
    out = tmp_path / "vase.png"
    done = layercode("render", "shape:vase", "--id", 1234, "--view", "30,10", "--size", "160x120", "-o", out)
    assert done.returncode == 0, done.stderr
    image = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert image.shape == (120, 160, 4)
    alpha = image[..., 3]
    assert alpha[0, 0] == 0 and alpha[60, 80] == 255
    bgr = image[alpha == 255][:, :3].astype(int)
    assert (bgr[:, 2] > bgr[:, 0] + 20).sum() > 500 and (bgr[:, 0] > bgr[:, 2] + 10).sum() > 500
    assert "3 copies" in done.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["vase.png"]


def test_real_mesh_with_plan_file_background_and_noise(tmp_path):
    mesh = DATA / "meshes" / "mikedh__trimesh__models__20mm-xyz-cube.ply.gz"
    if not mesh.is_file():
        pytest.skip("shared/data/meshes is absent")
    plan = tmp_path / "plan.json"
    made = layercode("plan", mesh, "--id", 5, "--bits", 8, "--check", "none", "--copies", 1, "-o", plan)
    assert made.returncode == 0, made.stderr
    out = tmp_path / "cube.jpg"
    args = ["render", mesh, "--plan", plan, "--size", 96, "--background", "#ffffff", "--noise", 3, "--seed", 2]
    done = layercode(*args, "-o", out)
    assert done.returncode == 0, done.stderr
    assert cv2.imread(str(out)).shape == (96, 96, 3)
    png_a, png_b = tmp_path / "a.png", tmp_path / "b.png"
    assert layercode(*args, "-o", png_a).returncode == 0 and layercode(*args, "-o", png_b).returncode == 0
    assert png_a.read_bytes() == png_b.read_bytes()


@pytest.mark.parametrize("args,words", [
    (["shape:teapot", "--id", 1], "unknown shape"),
    (["shape:box", "--id", 1, "--view", "30"], "AZIMUTH,ELEVATION"),
    (["shape:box", "--id", 1, "--view", "0,120"], "elevation"),
    (["shape:box", "--id", 1, "--size", "0"], "size"),
    (["shape:box"], "no tag"),
    (["shape:box", "--id", 1, "--background", "pink"], "colour"),
    (["shape:box", "--id", 1, "--h", 5], "short"),
    (["missing.stl", "--id", 1], "does not exist"),
])
def test_bad_input_gives_an_error_and_no_file(tmp_path, args, words):
    out = tmp_path / "x.png"
    done = layercode("render", *args, "--size", 32, "-o", out) if "--size" not in args else layercode("render", *args, "-o", out)
    assert done.returncode == 2
    assert words in done.stderr and "Traceback" not in done.stderr
    assert not out.exists()


def test_jpeg_needs_a_background_and_other_suffixes_are_refused(tmp_path):
    done = layercode("render", "shape:box", "--id", 1, "--size", 32, "-o", tmp_path / "x.jpg")
    assert done.returncode == 2 and "transparency" in done.stderr
    done = layercode("render", "shape:box", "--id", 1, "--size", 32, "-o", tmp_path / "x.stl")
    assert done.returncode == 2 and ".png or .jpg" in done.stderr
    assert not list(tmp_path.iterdir())


def test_help_lists_shapes():
    done = layercode("render", "--help")
    assert done.returncode == 0
    for name in ("sphere", "vase", "bracket", "cheese", "knot"):
        assert f"{name}:" in done.stdout
