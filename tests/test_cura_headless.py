"""The packaged plugin in the real Cura 4.13 (headless), and the post-processing script in Cura's
real Script machinery; `layercode gcode verify` then reads the tag from the saved G-code.

Cura runs on Debian's /usr/bin/python3 in a subprocess with a throw-away HOME; skipped only
when /usr/bin/cura is absent.
"""

import gzip
import io
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CUBE = DATA / "meshes" / "VoronDesign__Voron-2__STLs__Test_Prints__Voron_Design_Cube_v7.ply.gz"
CURA = Path("/usr/bin/cura")
CURA_PYTHON = "/usr/bin/python3"
RESOURCES = Path("/usr/share/cura/resources")
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
TOOLS = ROOT / "cura_plugin" / "tools"

sys.path.insert(0, str(ROOT / "cura_plugin"))
import build_package  # noqa: E402

sys.path.insert(0, str(ROOT / "cura_plugin" / "LayerCode"))
import tagging  # noqa: E402

pytestmark = pytest.mark.skipif(not CURA.exists(), reason="/usr/bin/cura is absent (Debian package cura)")


def cura_version() -> str:
    text = Path("/usr/lib/python3/dist-packages/cura/CuraVersion.py").read_text()
    major, minor = re.search(r'CuraVersion\s*=\s*"(\d+)\.(\d+)', text).groups()
    return f"{major}.{minor}"


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    return build_package.build_package(7)


def extract_plugin(package_bytes: bytes, target: Path) -> Path:
    """Unpack files/plugins/* into ``target`` as Cura's package manager does."""
    with zipfile.ZipFile(io.BytesIO(package_bytes)) as archive:
        for name in archive.namelist():
            if name.startswith("files/plugins/") and not name.endswith("/"):
                path = target / name[len("files/plugins/"):]
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(archive.read(name))
    return target / "LayerCode"


def cura_home(tmp_path: Path, package_bytes: bytes) -> Path:
    version = cura_version()
    home = tmp_path / "home"
    config = home / ".config" / "cura" / version
    config.mkdir(parents=True)
    (config / "cura.cfg").write_text("[general]\nversion = 7\n\n[metadata]\nsetting_version = 19\n\n"
                                     "[view]\nopengl_version_detect = force_modern\n")
    extract_plugin(package_bytes, home / ".local" / "share" / "cura" / version / "plugins" / "LayerCode")
    return home


def run_cura(home: Path, mesh: Path, out: Path, settings: dict, timeout: float = 150, *extra: str,
             machine: str = "creality_ender3") -> dict:
    env = {**os.environ, "HOME": str(home), "QT_QPA_PLATFORM": "offscreen",
           "XDG_CONFIG_HOME": str(home / ".config"), "XDG_DATA_HOME": str(home / ".local" / "share"),
           "XDG_CACHE_HOME": str(home / ".cache")}
    args = [CURA_PYTHON, str(TOOLS / "cura_headless.py"), "--mesh", str(mesh), "--out", str(out),
            "--machine", machine, "--timeout", str(timeout - 20), *extra]
    for key, value in settings.items():
        args += ["--set", f"{key}={json.dumps(value)}"]
    for attempt in range(2):  # Cura 4.13's Arcus socket has been seen to crash at start-up (SIGSEGV) once
        done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout, cwd=home)
        if done.returncode != -11 or "{" in done.stdout:
            break
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    assert lines, f"no report from Cura (exit {done.returncode}): {done.stderr[-3000:]}"
    report = json.loads(lines[-1])
    assert not report["errors"], report["errors"]
    return report


def verify(path: Path) -> tuple:
    python = str(VENV_PYTHON) if VENV_PYTHON.exists() else sys.executable
    done = subprocess.run([python, "-m", "layercode", "gcode", "verify", str(path), "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    return done.returncode, (json.loads(done.stdout) if done.stdout.strip().startswith("{") else None), done.stderr


def box_stl(path: Path, sx: float, sy: float, sz: float) -> Path:
    corners = [(x, y, z) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (0, sz)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    rows = []
    for a, b, c, d in faces:
        rows += [corners[i] for i in (a, b, c, a, c, d)]
    path.write_bytes(tagging.binary_stl(rows))
    return path


def real_part(tmp_path: Path) -> Path:
    """The Voron design cube (30 mm, holes and lettering) as STL, or a 36 mm box if the data is absent."""
    if not CUBE.exists():
        return box_stl(tmp_path / "box36.stl", 20, 20, 36)
    import trimesh

    mesh = trimesh.load(gzip.open(CUBE), file_type="ply")
    path = tmp_path / "voron_cube.stl"
    mesh.export(path)
    return path


TAG = {"layer_height": 0.1, "layercode_enabled": True, "layercode_id": 4242, "layercode_bits": 24,
       "layercode_check": "crc8", "layercode_k": 3, "layercode_layout": "copies", "layercode_copies": 1}


@pytest.mark.parametrize("machine, flavor, user_layer_height", [("creality_ender3", "Marlin", 0.1),
                                                                 ("ultimaker2", "UltiGCode", None)])
def test_cura_embeds_a_tag_that_verify_reads(tmp_path, package, machine, flavor, user_layer_height):
    out = tmp_path / "tagged.gcode"
    settings = dict(TAG, layer_height=user_layer_height) if user_layer_height else \
        {k: v for k, v in TAG.items() if k != "layer_height"}  # h0 follows the profile's layer height
    report = run_cura(cura_home(tmp_path, package), real_part(tmp_path), out, settings, 150, "--compare-coarse",
                      machine=machine)
    after = report["after_save"]
    assert after["layer_height"] == after["layer_height_before"] and after["backend_state"] == 3, after
    assert after["user_has_layer_height"] is (user_layer_height is not None)
    assert report["plugin_loaded"] and report["settings_present"] and report["settings_visible"]
    assert report["settings"]["layercode_enabled"] is True
    assert "EmbedLayerCode" in report["post_processing_scripts"]
    plugin = report["plugin_report"]
    assert plugin.get("embedded") is True, plugin
    text = out.read_text()
    assert text.startswith(f";FLAVOR:{flavor}") and ";SETTING_3 " in text  # written by Cura's GCodeWriter
    assert tagging.MARKER + " id=4242" in text
    code, result, stderr = verify(out)
    assert code == 0, stderr
    assert result["found"] and result["id"] == 4242 and result["check"] == "ok"
    # the coarse slice the plugin made with CuraEngine's command line has the same toolpaths as
    # Cura's own slice at h1 (the driver slices again in Cura at layer_height = h1 after saving)
    same = report["coarse_comparison"]
    assert same["layers"] > 50 and same["identical_layers"] == same["layers"] == same["other_layers"], same
    print(f"\ncoarse vs Cura at h1: {same}")
    print(f"\n{machine}: Cura slice {report['phases']['cura_slice']} s, coarse slice {plugin['coarse_slice_s']} s "
          f"(settings {plugin['settings_s']} s), "
          f"splice {plugin['splice_s']} s, total {report['total_s']} s")


def test_a_part_too_short_gets_a_message_saying_what_fits(tmp_path, package):
    out = tmp_path / "short.gcode"
    report = run_cura(cura_home(tmp_path, package), box_stl(tmp_path / "box5.stl", 20, 20, 5), out, TAG)
    plugin = report["plugin_report"]
    assert plugin["embedded"] is False
    shown = [m for m in report["messages"] if "short" in m]
    assert shown, report["messages"]
    assert "fits" in shown[-1] and "WITHOUT a tag" in shown[-1]
    assert "short" in report["check_message"] and "fits" in report["check_message"]  # said when slicing ended
    assert report["written"] and tagging.MARKER not in out.read_text()
    code, result, _ = verify(out)
    assert code == 1 and not result["found"]


def fine_slice(tmp_path: Path, stl: Path) -> Path:
    """A CuraEngine slice at 0.1 mm with a 0.3 mm first layer (what the script gets from Cura)."""
    out = tmp_path / "fine.gcode"
    env = {**os.environ, "CURA_ENGINE_SEARCH_PATH": f"{RESOURCES / 'definitions'}:{RESOURCES / 'extruders'}"}
    subprocess.run(["CuraEngine", "slice", "-j", str(RESOURCES / "definitions" / "fdmprinter.def.json"),
                    "-s", "layer_height=0.1", "-s", "layer_height_0=0.3", "-s", "infill_sparse_density=15",
                    "-e0", "-l", str(stl), "-o", str(out)], env=env, check=True, capture_output=True, timeout=120)
    return out


def run_script(tmp_path: Path, package_bytes: bytes, gcode: Path, out: Path, settings: dict) -> dict:
    plugin = extract_plugin(package_bytes, tmp_path / "plugins")
    args = [CURA_PYTHON, "-W", "ignore", str(TOOLS / "script_level1.py"), "--script",
            str(plugin / "scripts" / "EmbedLayerCode.py"), "--gcode", str(gcode), "--out", str(out)]
    for key, value in settings.items():
        args += ["--set", f"{key}={json.dumps(value)}"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


SCRIPT_TAG = {"layercode_id": 901, "layercode_bits": 16, "layercode_check": "crc8", "layercode_k": 3,
              "layercode_layout": "copies", "layercode_copies": 1}


def test_post_processing_script_merges_a_tag_that_verify_reads(tmp_path, package):
    gcode = fine_slice(tmp_path, box_stl(tmp_path / "box.stl", 20, 20, 36))
    out = tmp_path / "script.gcode"
    report = run_script(tmp_path, package, gcode, out, SCRIPT_TAG)
    assert report["is_script"] and report["settings"]["layercode_id"] == 901
    assert report["changed"] and report["message"] is None, report
    code, result, stderr = verify(out)
    assert code == 0, stderr
    assert result["found"] and result["id"] == 901 and result["check"] == "ok"


def test_post_processing_script_leaves_a_short_part_untagged_and_says_why(tmp_path, package):
    gcode = fine_slice(tmp_path, box_stl(tmp_path / "box5.stl", 20, 20, 5))
    out = tmp_path / "script.gcode"
    report = run_script(tmp_path, package, gcode, out, SCRIPT_TAG)
    assert not report["changed"] and report["messages_shown"] == 1
    assert "short" in report["message"] and "fits" in report["message"]
    assert out.read_text() == gcode.read_text()
