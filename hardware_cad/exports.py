"""Files for the workshop: STEP, STL, assembly STEP and the layered DXF, each written atomically."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import cadquery as cq

from layercode.atomic import atomic_open
from layercode.errors import LayerCodeError

LAYER_COLOURS = {"drill": 1, "through": 5, "outline": 3, "pocket": 6}  # AutoCAD colour index


def _atomic_export(path: str | os.PathLike, write) -> Path:
    """Call ``write(tmp_path)`` for a temporary file beside ``path``, then rename it onto ``path``."""
    target = Path(path)
    if not target.parent.is_dir():
        raise LayerCodeError(f"cannot write {target}: folder {target.parent} does not exist", "create the folder first")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    try:
        write(tmp)
        if os.path.getsize(tmp) == 0:
            raise LayerCodeError(f"exporting {target.name} produced an empty file", "check the CadQuery installation")
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return target


def export_step(shape: cq.Shape, path) -> Path:
    """STEP (AP214, millimetres) of one solid."""
    return _atomic_export(path, lambda tmp: cq.exporters.export(shape, tmp, exportType="STEP"))


def export_assembly_step(assembly: cq.Assembly, path) -> Path:
    return _atomic_export(path, lambda tmp: assembly.export(tmp, exportType="STEP"))


def export_stl(shape: cq.Shape, path, tolerance: float = 0.01, angular: float = 0.05) -> Path:
    """Binary STL in millimetres; chord error at most ``tolerance`` mm and ``angular`` radians."""
    return _atomic_export(path, lambda tmp: cq.exporters.export(shape, tmp, exportType="STL", tolerance=tolerance,
                                                                angularTolerance=angular))


def dxf_document(ops):
    """ezdxf document of the operations' profiles (top view, mm), one layer per operation."""
    from cadquery.occ_impl.exporters.dxf import DxfDocument

    doc = DxfDocument(doc_units=4, setup=["linetypes"])  # 4 = millimetres
    for op in ops:
        doc.add_layer(op.layer, color=LAYER_COLOURS.get(op.kind, 7),
                      linetype="DASHED" if op.side == "bottom" else "CONTINUOUS")
        for face in op.faces:
            doc.add_shape(face, layer=op.layer)
    return doc.document


def export_dxf(ops, path) -> Path:
    document = dxf_document(ops)
    target = Path(path)
    with atomic_open(target, "w", encoding="utf-8", newline="") as handle:
        document.write(handle)
    return target
