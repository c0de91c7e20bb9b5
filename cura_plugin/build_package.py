"""Build the LayerCode Cura plugin as .curapackage files (SDK 7 = Cura 4.x, SDK 8 = Cura 5.x).

    python cura_plugin/build_package.py --out build/cura [--sdk 7 --sdk 8]

A .curapackage is a zip (Open Packaging Conventions): package.json, [Content_Types].xml,
_rels/, and files/plugins/LayerCode/… which Cura installs as plugins/LayerCode/LayerCode/.
The standard-library modules of ``layercode`` are copied into files/plugins/LayerCode/vendor/
at build time; every vendored import is checked to be the standard library or vendored.
"""

from __future__ import annotations

import argparse
import ast
import io
import json
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from layercode import __version__  # noqa: E402
from layercode.atomic import write_bytes  # noqa: E402
from layercode.errors import LayerCodeError  # noqa: E402

PLUGIN_ID = "LayerCode"
SOURCE = Path(__file__).resolve().parent
PLUGIN_FILES = ("__init__.py", "LayerCodePlugin.py", "tagging.py", "settings.def.json")
VENDORED_MODULES = ("__init__", "errors", "atomic", "codec", "payload", "plan")
SDKS = {  # SDK major -> (plugin.json supported_sdk_versions, package.json sdk_version_semver)
    7: (["7.0.0", "7.1.0", "7.2.0", "7.3.0", "7.4.0", "7.5.0", "7.6.0", "7.7.0", "7.8.0", "7.9.0"], "7.0.0"),
    8: (["8.0.0", "8.1.0", "8.2.0", "8.3.0", "8.4.0", "8.5.0", "8.6.0", "8.7.0", "8.8.0", "8.9.0"], "8.0.0"),
}
ZIP_TIME = (2020, 1, 1, 0, 0, 0)

CONTENT_TYPES = """<?xml version="1.0" encoding="utf-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
  <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml" />
  <Default Extension="json" ContentType="application/json" />
  <Default Extension="py" ContentType="text/x-python" />
  <Default Extension="md" ContentType="text/markdown" />
</Types>
"""
RELS = """<?xml version="1.0" encoding="utf-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
  <Relationship Target="/package.json" Id="rel0" Type="http://schemas.ultimaker.org/package/2018/relationships/opc_metadata" />
</Relationships>
"""
PACKAGE_RELS = """<?xml version="1.0" encoding="utf-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships" />
"""


def vendored_sources() -> dict[str, Path]:
    """Archive path below the plugin folder -> source file, for the vendored layercode modules."""
    package = ROOT / "layercode"
    files = {f"vendor/layercode/{name}.py": package / f"{name}.py" for name in VENDORED_MODULES}
    gcode = package / "gcode"
    if not (gcode / "__init__.py").is_file():
        raise LayerCodeError(f"{gcode} is missing", "the plugin carries the G-code engine; build it first")
    for path in sorted(gcode.rglob("*.py")):
        if "__pycache__" not in path.parts:
            files[f"vendor/layercode/gcode/{path.relative_to(gcode).as_posix()}"] = path
    for target, path in files.items():
        if not path.is_file():
            raise LayerCodeError(f"{path} is missing (needed for {target})")
    return files


def plugin_sources() -> dict[str, Path]:
    files = {name: SOURCE / PLUGIN_ID / name for name in PLUGIN_FILES}
    files["scripts/EmbedLayerCode.py"] = SOURCE / "scripts" / "EmbedLayerCode.py"
    for target, path in files.items():
        if not path.is_file():
            raise LayerCodeError(f"{path} is missing (needed for {target})")
    return files


def check_imports(name: str, source: str, vendored: set[str], *, in_cura: bool) -> None:
    """Refuse imports other than the standard library and vendored layercode (plus, for the
    plugin's own files, Uranium, Cura and numpy, which Cura provides); never PyQt."""
    allowed_roots = set(sys.stdlib_module_names) | {"layercode", "__future__"}
    if in_cura:
        allowed_roots |= {"UM", "cura", "numpy"}
    for node in ast.walk(ast.parse(source, name)):
        modules = []
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module] + [f"{node.module}.{a.name}" for a in node.names if node.module == "layercode"]
        for module in modules:
            root = module.split(".")[0]
            if root.lower().startswith("pyqt") or root not in allowed_roots:
                raise LayerCodeError(f"{name} imports {module}, which the packaged plugin cannot carry")
            if root == "layercode" and module != "layercode" and module.split(".")[1] not in vendored:
                raise LayerCodeError(f"{name} imports {module}, which is not vendored into the plugin")


def plugin_json(sdk: int) -> str:
    meta = json.loads((SOURCE / PLUGIN_ID / "plugin.json").read_text(encoding="utf-8"))
    meta["api"] = sdk
    meta["supported_sdk_versions"] = SDKS[sdk][0]
    meta["version"] = __version__
    return json.dumps(meta, indent=4) + "\n"


def package_json(sdk: int) -> str:
    meta = {
        "package_id": PLUGIN_ID,
        "package_type": "plugin",
        "display_name": "LayerCode",
        "description": "Embeds a LayerCode optical barcode (SIGGRAPH 2019) in the printing layers by "
                       "splicing a fine and a coarse slice at the coding-layer boundaries.",
        "package_version": __version__,
        "sdk_version": sdk,
        "sdk_version_semver": SDKS[sdk][1],
        "website": "https://github.com/layercode/layercode",
        "author": {"author_id": "LayerCode", "display_name": "LayerCode contributors",
                   "email": "", "website": "https://github.com/layercode/layercode"},
        "tags": ["barcode", "layer height", "post-processing"],
    }
    return json.dumps(meta, indent=4) + "\n"


def build_package(sdk: int) -> bytes:
    """The bytes of the .curapackage for ``sdk`` (7 or 8)."""
    if sdk not in SDKS:
        raise LayerCodeError(f"unknown Cura SDK {sdk}", f"use one of {sorted(SDKS)}")
    vendored = vendored_sources()
    vendored_names = set(VENDORED_MODULES) | {"gcode"}
    entries: dict[str, bytes] = {
        "package.json": package_json(sdk).encode(),
        "[Content_Types].xml": CONTENT_TYPES.encode(),
        "_rels/.rels": RELS.encode(),
        "_rels/package.json.rels": PACKAGE_RELS.encode(),
    }
    base = f"files/plugins/{PLUGIN_ID}/"
    for target, path in {**plugin_sources(), **vendored}.items():
        data = path.read_bytes()
        if path.suffix == ".py":
            check_imports(str(path), data.decode("utf-8"), vendored_names, in_cura=target not in vendored)
        entries[base + target] = data
    entries[base + "plugin.json"] = plugin_json(sdk).encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, entries[name])
    return buffer.getvalue()


def package_name(sdk: int) -> str:
    return f"{PLUGIN_ID}-{__version__}-sdk{sdk}.curapackage"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/cura", help="output folder (created if missing)")
    parser.add_argument("--sdk", type=int, action="append", choices=sorted(SDKS),
                        help="SDK major version to build (repeatable; default: 7 and 8)")
    args = parser.parse_args(argv)
    try:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for sdk in args.sdk or sorted(SDKS):
            path = out / package_name(sdk)
            write_bytes(path, build_package(sdk))
            print(path)
    except LayerCodeError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        if exc.hint:
            print(f"hint: {exc.hint}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
