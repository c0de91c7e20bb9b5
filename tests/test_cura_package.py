"""The .curapackage files built by cura_plugin/build_package.py (SDK 7 = Cura 4.x, SDK 8 = Cura 5.x)."""

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest

import layercode
import layercode.errors

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cura_plugin"))
import build_package  # noqa: E402

PLUGIN = "files/plugins/LayerCode/"
PYQT_IMPORT = re.compile(rb"^\s*(from|import)\s+PyQt", re.MULTILINE)


@pytest.fixture(scope="module")
def packages(tmp_path_factory):
    out = tmp_path_factory.mktemp("cura")
    done = subprocess.run([sys.executable, "cura_plugin/build_package.py", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    built = {int(re.search(r"sdk(\d+)", line).group(1)): Path(line) for line in done.stdout.split()}
    assert sorted(built) == [7, 8]
    return built


@pytest.mark.parametrize("sdk", [7, 8])
def test_package_json(packages, sdk):
    with zipfile.ZipFile(packages[sdk]) as archive:
        meta = json.loads(archive.read("package.json"))
    assert meta["package_id"] == "LayerCode"
    assert meta["package_type"] == "plugin"
    assert meta["display_name"] and meta["description"] and meta["website"]
    assert meta["package_version"] == layercode.__version__
    assert meta["sdk_version"] == sdk
    assert meta["sdk_version_semver"].split(".")[0] == str(sdk)
    assert meta["author"]["author_id"] and meta["author"]["display_name"]


@pytest.mark.parametrize("sdk", [7, 8])
def test_opc_parts(packages, sdk):
    with zipfile.ZipFile(packages[sdk]) as archive:
        types = ElementTree.fromstring(archive.read("[Content_Types].xml"))
        rels = ElementTree.fromstring(archive.read("_rels/.rels"))
        package_rels = ElementTree.fromstring(archive.read("_rels/package.json.rels"))
    ns = "{http://schemas.openxmlformats.org/package/2006/content-types}"
    assert types.tag == ns + "Types"
    defaults = {d.get("Extension"): d.get("ContentType") for d in types.findall(ns + "Default")}
    assert defaults["rels"] == "application/vnd.openxmlformats-package.relationships+xml"
    assert defaults["json"] == "application/json"
    rns = "{http://schemas.openxmlformats.org/package/2006/relationships}"
    assert [r.get("Target") for r in rels.findall(rns + "Relationship")] == ["/package.json"]
    assert package_rels.tag == rns + "Relationships"


@pytest.mark.parametrize("sdk", [7, 8])
def test_plugin_files_and_sdk(packages, sdk):
    with zipfile.ZipFile(packages[sdk]) as archive:
        names = set(archive.namelist())
        plugin_json = json.loads(archive.read(PLUGIN + "plugin.json"))
        settings = json.loads(archive.read(PLUGIN + "settings.def.json"))
    for name in ("plugin.json", "__init__.py", "LayerCodePlugin.py", "tagging.py", "settings.def.json",
                 "scripts/EmbedLayerCode.py", "vendor/layercode/__init__.py", "vendor/layercode/plan.py",
                 "vendor/layercode/gcode/__init__.py"):
        assert PLUGIN + name in names, name
    assert all(n.startswith(PLUGIN) or n in ("package.json", "[Content_Types].xml", "_rels/.rels",
                                             "_rels/package.json.rels") for n in names)
    assert not any("__pycache__" in n for n in names)
    assert plugin_json["api"] == sdk
    assert plugin_json["supported_sdk_versions"]
    assert all(v.split(".")[0] == str(sdk) for v in plugin_json["supported_sdk_versions"])
    assert plugin_json["name"] == "LayerCode" and plugin_json["version"] == layercode.__version__
    assert "layercode_enabled" in settings["layercode"]["children"]


@pytest.mark.parametrize("sdk", [7, 8])
def test_vendored_copies_match_the_source(packages, sdk):
    with zipfile.ZipFile(packages[sdk]) as archive:
        vendored = {n[len(PLUGIN + "vendor/"):]: archive.read(n) for n in archive.namelist()
                    if n.startswith(PLUGIN + "vendor/")}
    for name in ("__init__", "errors", "atomic", "codec", "payload", "plan"):
        assert vendored.pop(f"layercode/{name}.py") == (ROOT / "layercode" / f"{name}.py").read_bytes()
    gcode = sorted(p for p in (ROOT / "layercode" / "gcode").rglob("*.py") if "__pycache__" not in p.parts)
    assert gcode
    for path in gcode:
        assert vendored.pop(path.relative_to(ROOT).as_posix()) == path.read_bytes()
    assert not vendored, f"unexpected vendored files {sorted(vendored)}"


@pytest.mark.parametrize("sdk", [7, 8])
def test_no_pyqt_import_in_the_package(packages, sdk):
    with zipfile.ZipFile(packages[sdk]) as archive:
        offenders = [n for n in archive.namelist() if PYQT_IMPORT.search(archive.read(n))]
    assert offenders == []


def test_the_source_tree_holds_no_second_copy_of_layercode():
    copies = [p for p in (ROOT / "cura_plugin").rglob("*") if p.name in ("layercode", "vendor") and p.is_dir()]
    assert copies == []


def test_build_refuses_a_pyqt_or_unvendored_import():
    vendored = {"errors", "plan", "gcode"}
    with pytest.raises(layercode.errors.LayerCodeError, match="PyQt5.QtCore"):
        build_package.check_imports("x.py", "from PyQt5.QtCore import QTimer\n", vendored, in_cura=True)
    with pytest.raises(layercode.errors.LayerCodeError, match="numpy"):
        build_package.check_imports("x.py", "import numpy\n", vendored, in_cura=False)
    with pytest.raises(layercode.errors.LayerCodeError, match="layercode.mesh"):
        build_package.check_imports("x.py", "from layercode.mesh import load\n", vendored, in_cura=True)
    build_package.check_imports("x.py", "import json\nfrom layercode.plan import make_plan\n", vendored, in_cura=False)


def test_builds_are_reproducible():
    assert build_package.build_package(7) == build_package.build_package(7)
    assert build_package.build_package(7) != build_package.build_package(8)
