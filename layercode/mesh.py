"""Loading meshes and measuring them along a print axis (lengths in mm).

``load_mesh`` reads STL, OBJ, PLY, OFF and 3MF files, also gzip-compressed (``.ply.gz``);
``resolve_mesh`` additionally accepts generated shapes written ``shape:NAME``.
"""

from __future__ import annotations

import gzip
import io
import os
from pathlib import Path

from layercode.errors import LayerCodeError

AXES = ("x", "y", "z")
MESH_SUFFIXES = ("stl", "obj", "ply", "off", "3mf", "glb", "gltf")
SHAPE_PREFIX = "shape:"
TEXT_KINDS = ("stl", "obj", "off")  # STL may be text or binary


def axis_index(axis: str) -> int:
    """Index 0, 1, 2 of a print axis named ``"x"``, ``"y"`` or ``"z"``."""
    name = str(axis).lower()
    if name not in AXES:
        raise LayerCodeError(f"unknown axis {axis!r}", "use x, y or z")
    return AXES.index(name)


def _file_type(path: Path) -> tuple[str, bool]:
    suffixes = [s.lower().lstrip(".") for s in path.suffixes]
    compressed = bool(suffixes) and suffixes[-1] == "gz"
    if compressed:
        suffixes = suffixes[:-1]
    kind = suffixes[-1] if suffixes else ""
    if kind not in MESH_SUFFIXES:
        raise LayerCodeError(
            f"{path} is not a mesh file type I can read (suffix {'.'.join(suffixes) or 'none'!r})",
            "give an .stl, .obj, .ply, .off or .3mf file (optionally .gz-compressed), or shape:NAME",
        )
    return kind, compressed


def load_mesh(path: str | os.PathLike):
    """Read a triangle mesh from ``path``; returns a ``trimesh.Trimesh`` (units as stored, mm).

    A scene with several bodies (3MF, OBJ groups) is merged into one mesh. Raises
    ``LayerCodeError`` for a missing, unreadable, empty or non-mesh file.
    """
    path = Path(path)
    kind, compressed = _file_type(path)
    if not path.exists():
        raise LayerCodeError(f"mesh file {path} does not exist", "check the path")
    if not path.is_file():
        raise LayerCodeError(f"{path} is not a file", "give the path of a mesh file")
    if path.stat().st_size == 0:
        raise LayerCodeError(f"cannot read {path}: the file is empty (0 bytes)", "export or copy the mesh again")
    import trimesh

    source = str(path)
    if compressed or kind in TEXT_KINDS:
        data = _read_data(path, compressed)
        checked = _checked_data(path, kind, data)
        if compressed or checked is not data:
            source = io.BytesIO(checked)
        del data, checked
    try:
        loaded = trimesh.load(source, file_type=kind, process=True)
    except LayerCodeError:
        raise
    except Exception as exc:  # trimesh raises many different types on bad input
        raise LayerCodeError(
            f"cannot read {path} as a {kind.upper()} mesh: {type(exc).__name__}: {exc}",
            "check that the file is a complete, valid mesh file",
        ) from None
    mesh = _as_single_mesh(loaded, path, kind)
    if len(mesh.faces) == 0:
        raise LayerCodeError(f"{path} holds no triangles", "give a mesh with at least one face")
    return mesh


def _read_data(path: Path, compressed: bool) -> bytes:
    try:
        if not compressed:
            return path.read_bytes()
        with gzip.open(path, "rb") as handle:
            data = handle.read()
    except OSError as exc:  # gzip.BadGzipFile is an OSError
        raise LayerCodeError(f"cannot read {path}: {exc.strerror or exc}",
                             "the file is damaged or not gzip-compressed; copy or export it again") from None
    except EOFError:
        raise LayerCodeError(f"cannot read {path}: it is truncated (the gzip stream ends early)",
                             "copy or download it again") from None
    if not data:
        raise LayerCodeError(f"cannot read {path}: it holds an empty file", "export or copy the mesh again")
    return data


def _is_binary_stl(data: bytes) -> bool:
    return len(data) >= 84 and 84 + 50 * int.from_bytes(data[80:84], "little") == len(data)


def _checked_data(path: Path, kind: str, data: bytes) -> bytes:
    """``data`` as trimesh can read it: a binary STL as is, text formats as UTF-8.

    Refuses an STL that is neither binary (length matching its triangle count) nor text,
    and binary junk named like a text format; text in another 8-bit encoding is recoded.
    """
    if kind == "stl" and _is_binary_stl(data):
        return data
    if kind == "stl" and not data[:4096].lstrip()[:5].lower() == b"solid":
        count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else None
        binary = (f"its header announces {count} triangles ({84 + 50 * count} bytes) but it has {len(data)} bytes"
                  if count is not None else f"it has only {len(data)} bytes, less than a binary STL header")
        raise LayerCodeError(
            f"cannot read {path} as STL: not binary STL ({binary}) and not ASCII STL "
            "(which starts with 'solid')",
            "the file is truncated or of another type; export or download it again",
        )
    if kind not in TEXT_KINDS:
        return data
    try:
        data.decode("utf-8")
        return data
    except UnicodeDecodeError:
        if b"\0" in data:
            raise LayerCodeError(f"cannot read {path}: it holds binary data, not {kind.upper()} text",
                                 "check the file type; export or download it again") from None
        return data.decode("latin-1").encode("utf-8")


def _as_single_mesh(loaded, path: Path, kind: str):
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:
            raise LayerCodeError(f"{path} holds no triangles (the file is empty, truncated or not {kind.upper()})",
                                 "give a complete mesh file with at least one face")
        return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if not isinstance(loaded, trimesh.Trimesh):
        raise LayerCodeError(
            f"{path} holds a {type(loaded).__name__}, not a triangle mesh",
            "give a file with a surface mesh (faces), not only points or lines",
        )
    return loaded


def resolve_mesh(spec: str | os.PathLike):
    """A mesh from a file path or a generated shape ``"shape:NAME"`` (see layercode.shapes)."""
    text = str(spec)
    if text.startswith(SHAPE_PREFIX):
        from layercode.shapes import make_shape

        return make_shape(text[len(SHAPE_PREFIX):])
    return load_mesh(spec)


def extent_along(mesh, axis: str) -> tuple[float, float]:
    """(lowest, highest) vertex coordinate of ``mesh`` along ``axis``, in mm."""
    i = axis_index(axis)
    bounds = mesh.bounds
    return float(bounds[0, i]), float(bounds[1, i])


def height_along(mesh, axis: str) -> float:
    """Extent of ``mesh`` along ``axis`` in mm."""
    low, high = extent_along(mesh, axis)
    return high - low


def longest_axis(mesh) -> str:
    """The axis (``"x"``, ``"y"`` or ``"z"``) along which the bounding box is longest."""
    import numpy as np

    return AXES[int(np.argmax(mesh.extents))]


def rotation_to_z(axis: str):
    """4×4 proper rotation that maps the +``axis`` direction onto +Z (cyclic, no mirroring)."""
    import numpy as np

    i = axis_index(axis)
    matrix = np.eye(4)
    if i == 0:  # x -> z, y -> x, z -> y
        matrix[:3, :3] = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
    elif i == 1:  # y -> z, z -> x, x -> y
        matrix[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
    return matrix


def print_transform(mesh, axis: str):
    """4×4 transform that turns ``axis`` into +Z, puts the bottom at z = 0 and centres XY."""
    import numpy as np

    rotation = rotation_to_z(axis)
    corners = np.array([[x, y, z] for x in mesh.bounds[:, 0] for y in mesh.bounds[:, 1] for z in mesh.bounds[:, 2]])
    turned = corners @ rotation[:3, :3].T
    low, high = turned.min(axis=0), turned.max(axis=0)
    shift = np.eye(4)
    shift[:3, 3] = [-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]]
    return shift @ rotation


def orient_for_print(mesh, axis: str):
    """A copy of ``mesh`` rotated so ``axis`` points along +Z, bottom at z = 0, centred on XY.

    Part-local height along ``axis`` becomes the oriented mesh's z coordinate.
    """
    oriented = mesh.copy()
    oriented.apply_transform(print_transform(mesh, axis))
    return oriented
