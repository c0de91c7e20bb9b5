"""Writing 3MF packages (mm) that PrusaSlicer reads with their per-volume metadata.

A 3MF is a zip with ``[Content_Types].xml``, ``_rels/.rels`` and ``3D/3dmodel.model`` (the
meshes, core spec 2015/02). PrusaSlicer keeps its own data beside it in ``Metadata/``: volumes of
one object are triangle ranges of the object's mesh, listed in ``Slic3r_PE_model.config``.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from layercode.atomic import atomic_open

CORE_NS = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
SLIC3R_NS = "http://schemas.slic3r.org/3mf/2017/06"
MODEL_PATH = "3D/3dmodel.model"
MODEL_CONFIG_PATH = "Metadata/Slic3r_PE_model.config"

CONTENT_TYPES = """<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
 <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
 <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
</Types>
"""

RELS = """<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
 <Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
</Relationships>
"""


@dataclass
class Volume:
    """One body of an object: ``vertices`` (n×3, mm), ``faces`` (m×3), extruder number (1-based) or None."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    extruder: int | None = None


def _mesh_xml(volumes: list[Volume]) -> str:
    vertex_lines, triangle_lines = [], []
    offset = 0
    for volume in volumes:
        v = np.asarray(volume.vertices, dtype=float)
        f = np.asarray(volume.faces, dtype=np.int64) + offset
        vertex_lines.extend(f'     <vertex x="{x:.6f}" y="{y:.6f}" z="{z:.6f}"/>' for x, y, z in v.tolist())
        triangle_lines.extend(f'     <triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in f.tolist())
        offset += len(v)
    return "\n".join(["    <vertices>", *vertex_lines, "    </vertices>",
                      "    <triangles>", *triangle_lines, "    </triangles>"])


def model_xml(volumes: list[Volume], title: str = "layercode") -> str:
    """``3D/3dmodel.model``: one object (id 1) whose mesh holds every volume's triangles, in order."""
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<model unit="millimeter" xml:lang="en-US" xmlns="{CORE_NS}" xmlns:slic3rpe="{SLIC3R_NS}">',
        ' <metadata name="slic3rpe:Version3mf">1</metadata>',
        f' <metadata name="Title">{_text(title)}</metadata>',
        ' <metadata name="Application">LayerCode</metadata>',
        " <resources>",
        '  <object id="1" type="model">',
        "   <mesh>",
        _mesh_xml(volumes),
        "   </mesh>",
        "  </object>",
        " </resources>",
        " <build>",
        '  <item objectid="1" transform="1 0 0 0 1 0 0 0 1 0 0 0" printable="1"/>',
        " </build>",
        "</model>",
        "",
    ])


def model_config_xml(volumes: list[Volume], object_name: str) -> str:
    """``Metadata/Slic3r_PE_model.config``: the triangle range, name and extruder of each volume."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<config>", ' <object id="1" instances_count="1">',
             f'  <metadata type="object" key="name" value={quoteattr(object_name)}/>']
    first = 0
    for volume in volumes:
        last = first + len(volume.faces) - 1
        lines.append(f'  <volume firstid="{first}" lastid="{last}">')
        lines.append(f'   <metadata type="volume" key="name" value={quoteattr(volume.name)}/>')
        lines.append('   <metadata type="volume" key="volume_type" value="ModelPart"/>')
        if volume.extruder is not None:
            lines.append(f'   <metadata type="volume" key="extruder" value="{int(volume.extruder)}"/>')
        lines.append("  </volume>")
        first = last + 1
    lines += [" </object>", "</config>", ""]
    return "\n".join(lines)


def _text(value: str) -> str:
    return value.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def package_bytes(volumes: list[Volume], metadata: dict[str, str], title: str = "layercode") -> bytes:
    """The 3MF zip as bytes: the model, PrusaSlicer's volume config and extra ``Metadata/`` files."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("[Content_Types].xml", CONTENT_TYPES)
        archive.writestr("_rels/.rels", RELS)
        archive.writestr(MODEL_PATH, model_xml(volumes, title))
        archive.writestr(MODEL_CONFIG_PATH, model_config_xml(volumes, title))
        for name, text in metadata.items():
            archive.writestr(name, text)
    return buffer.getvalue()


def write_3mf(path, volumes: list[Volume], metadata: dict[str, str] | None = None, title: str = "layercode") -> None:
    """Write the 3MF to ``path`` atomically (a temporary file renamed into place)."""
    data = package_bytes(volumes, metadata or {}, title)
    with atomic_open(path, "wb") as handle:
        handle.write(data)
