"""Bad and unusual input to ``layercode decode``: clear messages and exit codes, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from layercode.decode import read_photo
from layercode.errors import LayerCodeError

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=ROOT):
    proc = subprocess.run([sys.executable, "-m", "layercode", "decode", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def _stripes() -> np.ndarray:
    sys.path.insert(0, str(Path(__file__).parent))
    from test_decode_synthetic import stripe_photo

    img, inside, _ = stripe_photo()
    return img, inside


def test_missing_file(tmp_path):
    proc = run_cli(tmp_path / "nope.png")
    assert proc.returncode == 2
    assert "no such file" in proc.stderr and "hint:" in proc.stderr


def test_not_an_image(tmp_path):
    bad = tmp_path / "notes.png"
    bad.write_text("hello, I am not a PNG")
    proc = run_cli(bad)
    assert proc.returncode == 2 and "not an image" in proc.stderr


def test_empty_file(tmp_path):
    bad = tmp_path / "empty.jpg"
    bad.write_bytes(b"")
    proc = run_cli(bad)
    assert proc.returncode == 2 and "empty" in proc.stderr


@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_truncated_file(tmp_path, fmt):
    img, _ = _stripes()
    full = tmp_path / f"full.{fmt.lower()}"
    Image.fromarray(img).save(full, fmt)
    cut = tmp_path / f"cut.{fmt.lower()}"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    proc = run_cli(cut)
    assert proc.returncode == 2
    assert "truncated" in proc.stderr or "cannot be read" in proc.stderr


def test_pixel_bomb_is_refused_from_the_header(tmp_path):
    bomb = tmp_path / "bomb.png"
    Image.new("1", (12000, 9000)).save(bomb)  # 108 Mpx, a few kB on disk
    assert bomb.stat().st_size < 200_000
    proc = run_cli(bomb)
    assert proc.returncode == 2 and "Mpx" in proc.stderr
    with pytest.raises(LayerCodeError, match="limit"):
        read_photo(bomb, max_pixels=50_000_000)


def test_a_folder_is_not_an_image(tmp_path):
    proc = run_cli(tmp_path)
    assert proc.returncode == 2 and "folder" in proc.stderr


@pytest.mark.parametrize("mode", ["RGB", "RGBA", "L", "I;16", "RGB16"])
def test_unusual_modes_are_read(tmp_path, mode):
    img, inside = _stripes()
    path = tmp_path / f"photo_{mode.replace(';', '')}.png"
    if mode == "RGBA":
        Image.fromarray(np.dstack([img, (inside * 255).astype(np.uint8)]), "RGBA").save(path)
    elif mode == "L":
        Image.fromarray(img).convert("L").save(path)
    elif mode == "I;16":
        grey = np.asarray(Image.fromarray(img).convert("L")).astype(np.uint16) * 257
        Image.fromarray(grey).save(path)
    else:  # 16-bit RGB, written with OpenCV (Pillow cannot write it)
        import cv2

        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR).astype(np.uint16) * 257)
    photo = read_photo(path)
    assert photo.rgb.dtype == np.uint8 and photo.rgb.shape == img.shape
    assert (photo.alpha is not None) == (mode == "RGBA")
    assert photo.grey == (mode in ("L", "I;16"))
    proc = run_cli("--raw", "--bits", "24", "--json", path)
    assert proc.returncode in (0, 1)
    out = json.loads(proc.stdout)
    assert out["file"] == str(path) and isinstance(out["found"], bool)
    if mode in ("RGB", "RGBA", "RGB16"):
        assert out["found"] and out["id"] == int("100111111010001100111110", 2)


def test_the_first_look_is_shrunk_once_and_kept_read_only():
    from layercode.decode.io import photo_from_array, resize_by

    rgb = np.random.default_rng(1).integers(0, 256, (300, 200, 3), np.uint8)
    alpha = np.zeros((300, 200), np.float32)
    alpha[50:250, 40:160] = 1
    photo = photo_from_array(rgb, alpha)
    small = photo.shrunk(0.5)
    assert np.array_equal(small, resize_by(photo.rgba, 0.5)) and small.shape == (150, 100, 4)
    assert photo.shrunk(0.5) is small and not small.flags.writeable
    assert photo.shrunk(0.25).shape == (75, 50, 4) and photo.shrunk(0.25) is not small
    whole = photo_from_array(rgb)
    assert whole.shrunk(1.0) is whole.rgb and whole.rgb.flags.writeable  # no copy, and the photo stays writable


def _good_and_blank(tmp_path):
    """A tagged stripe photo and a one-colour one."""
    img, _ = _stripes()
    good = tmp_path / "good.png"
    Image.fromarray(img).save(good)
    blank = tmp_path / "blank.png"
    Image.new("RGB", (200, 200), (120, 60, 60)).save(blank)
    return good, blank


def test_empty_scene_is_no_tag(tmp_path):
    path = tmp_path / "black.png"
    Image.new("RGB", (300, 300)).save(path)
    proc = run_cli(path)
    assert proc.returncode == 1 and "no tag found" in proc.stdout and "empty" in proc.stdout


def test_json_fields_and_exit_codes(tmp_path):
    good, blank = _good_and_blank(tmp_path)
    proc = run_cli("--raw", "--bits", "24", "--json", good, blank)
    assert proc.returncode == 1  # one image held no tag
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [x["file"] for x in lines] == [str(good), str(blank)]
    first, second = lines
    for key in ("file", "found", "bits", "id", "check", "confidence", "paths", "seconds"):
        assert key in first and key in second
    assert first["found"] is True and first["bits"] == "100111111010001100111110"
    assert first["id"] == int(first["bits"], 2) and first["check"] == "none"
    assert 0 < first["confidence"] <= 1 and first["paths"] >= 3 and first["seconds"] > 0
    assert second["found"] is False and second["id"] is None
    proc = run_cli("--raw", "--bits", "24", good)
    assert proc.returncode == 0 and "id 10462014" in proc.stdout


def test_overlay_is_written_and_inputs_are_protected(tmp_path):
    img, _ = _stripes()
    good = tmp_path / "good.png"
    Image.fromarray(img).save(good)
    out = tmp_path / "overlay.png"
    proc = run_cli("--raw", "--bits", "24", "--overlay", out, good)
    assert proc.returncode == 0, proc.stderr
    picture = np.asarray(Image.open(out))
    assert picture.shape == img.shape and not np.array_equal(picture, img)
    before = good.read_bytes()
    proc = run_cli("--raw", "--bits", "24", "--overlay", good, good)
    assert proc.returncode == 2 and "same file" in proc.stderr
    assert good.read_bytes() == before
    assert not list(tmp_path.glob(".*.part"))


def test_conflicting_options(tmp_path):
    img, _ = _stripes()
    good = tmp_path / "good.png"
    Image.fromarray(img).save(good)
    proc = run_cli("--raw", "--check", "crc8", good)
    assert proc.returncode == 2 and "--raw" in proc.stderr
    proc = run_cli("--bits", "0", good)
    assert proc.returncode == 2 and "error:" in proc.stderr


def _plan(tmp_path, payload_id: int, *format_args) -> Path:
    out = tmp_path / f"plan_{payload_id}.json"
    proc = subprocess.run([sys.executable, "-m", "layercode", "plan", "shape:vase", "--id", str(payload_id),
                           *format_args, "-o", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out


def test_plan_gives_the_format_and_the_planned_id(tmp_path):
    good, blank = _good_and_blank(tmp_path)  # the stripe photo holds raw 24-bit ID 10462014
    right, other = _plan(tmp_path, 10462014, "--raw", "--bits", "24"), _plan(tmp_path, 5, "--raw", "--bits", "24")
    proc = run_cli("--plan", right, good)
    assert proc.returncode == 0 and "id 10462014" in proc.stdout and "the planned ID" in proc.stdout
    proc = run_cli("--plan", other, "--json", good, blank)
    assert proc.returncode == 1  # a tag, but not the planned one
    first, second = (json.loads(line) for line in proc.stdout.splitlines())
    assert first["found"] and first["id"] == 10462014 and first["expected_id"] == 5 and first["matches"] is False
    assert first["format"] == {"bits": 24, "check": "none", "ecc_symbols": 0}
    assert not second["found"] and second["matches"] is False
    proc = run_cli("--plan", other, good)
    assert "NOT the planned ID 5" in proc.stdout
    crc = _plan(tmp_path, 10462014)  # crc8: the photo's 24 bits are not such a payload
    assert run_cli("--plan", crc, good).returncode == 1
    proc = run_cli("--plan", right, "--bits", "24", good)
    assert proc.returncode == 2 and "--plan" in proc.stderr and "--bits" in proc.stderr
    proc = run_cli("--plan", tmp_path / "missing.json", good)
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    proc = run_cli("--plan", good, good)
    assert proc.returncode == 2 and "plan" in proc.stderr


def test_jobs_decode_in_worker_processes_in_the_images_order(tmp_path):
    good, blank = _good_and_blank(tmp_path)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    images = [good, blank, broken, good]
    one = run_cli("--raw", "--bits", "24", "--json", *images)
    two = run_cli("--raw", "--bits", "24", "--json", "--jobs", "2", *images)
    assert one.returncode == two.returncode == 2  # an unreadable file among them
    lines = [[json.loads(line) for line in proc.stdout.splitlines()] for proc in (one, two)]
    for line in lines:
        for row in line:
            row.pop("seconds", None)
            (row.get("stages") or {}).pop("ms", None)
            (row.get("stages") or {}).get("scan", {}).pop("ms", None)
    assert [row["file"] for row in lines[1]] == [str(p) for p in images]
    assert [(r["found"], r.get("bits"), r.get("error")) for r in lines[1]] == \
        [(r["found"], r.get("bits"), r.get("error")) for r in lines[0]]
    assert lines[1][0]["found"] and lines[1][2]["error"]
    overlays = run_cli("--raw", "--bits", "24", "--jobs", "0", "--overlay", tmp_path / "{stem}_o.png", good, blank)
    assert overlays.returncode == 1 and (tmp_path / "good_o.png").exists() and (tmp_path / "blank_o.png").exists()
    assert run_cli("--jobs", "-1", good).returncode == 2


def _die(task, raise_errors=False):
    import os

    os._exit(3)


def test_a_worker_that_dies_is_a_clear_error(tmp_path):
    from layercode.commands.decode import decode_in_workers

    tasks = [(str(tmp_path / "a.png"), "both", {}, None)] * 2
    with pytest.raises(LayerCodeError, match="worker process died") as info:
        list(decode_in_workers(tasks, 2, worker=_die))
    assert "--jobs" in info.value.hint
