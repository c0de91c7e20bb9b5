import csv
import gzip
from pathlib import Path

import numpy as np
import pytest
import trimesh

from layercode.errors import LayerCodeError
from layercode.mesh import (extent_along, height_along, load_mesh, longest_axis, orient_for_print,
                            print_transform, resolve_mesh)
from layercode.shapes import bracket

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
MESHES = DATA / "meshes"


def real_mesh_path():
    if not (MESHES / "MANIFEST.csv").is_file():
        pytest.skip("shared/data/meshes is absent")
    return MESHES / "mikedh__trimesh__models__20mm-xyz-cube.ply.gz"


def test_reads_gzipped_ply_with_manifest_counts():
    path = real_mesh_path()
    with open(MESHES / "MANIFEST.csv", newline="") as handle:
        row = next(r for r in csv.DictReader(handle) if r["file"] == path.name)
    mesh = load_mesh(path)
    assert len(mesh.faces) == int(row["faces"])
    assert mesh.is_watertight
    assert np.allclose(mesh.extents, 20.0, atol=0.05)


@pytest.mark.parametrize("suffix", ["stl", "obj", "ply", "off", "3mf"])
def test_round_trips_every_format(tmp_path, suffix):
    source = bracket()
    path = tmp_path / f"part.{suffix}"
    source.export(path)
    mesh = load_mesh(path)
    assert mesh.is_watertight
    assert np.allclose(mesh.bounds, source.bounds, atol=1e-3)
    assert mesh.volume == pytest.approx(source.volume, rel=1e-4)


def test_gzip_of_stl(tmp_path):
    path = tmp_path / "part.stl.gz"
    path.write_bytes(gzip.compress(trimesh.exchange.stl.export_stl(bracket())))
    assert load_mesh(path).is_watertight


@pytest.mark.parametrize("name,content,words", [
    ("missing.stl", None, "does not exist"),
    ("notes.txt", b"hello", "not a mesh file type"),
    ("noext", b"hello", "not a mesh file type"),
    ("junk.ply", b"this is not a ply file at all\n", "cannot read"),
    ("junk.ply.gz", b"not gzip data", "cannot read"),
    ("junk.3mf", b"PK not really a zip", "cannot read"),
    ("empty.stl", b"", "cannot read|no triangles"),
    ("zero.stl", bytes(80) + (0).to_bytes(4, "little"), "no triangles"),
    ("truncated.stl", bytes(80) + (10).to_bytes(4, "little") + bytes(100), "cannot read|truncated"),
    ("lines.obj", b"v 0 0 0\nv 1 0 0\nv 1 1 0\nl 1 2 3\n", "not a triangle mesh"),
])
def test_bad_files_give_clear_errors(tmp_path, name, content, words):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(LayerCodeError) as info:
        load_mesh(path)
    assert any(w in info.value.message for w in words.split("|")), info.value.message
    assert info.value.hint


def test_a_folder_is_not_a_mesh(tmp_path):
    (tmp_path / "dir.stl").mkdir()
    with pytest.raises(LayerCodeError, match="not a file"):
        load_mesh(tmp_path / "dir.stl")


def test_point_cloud_is_not_a_mesh(tmp_path):
    path = tmp_path / "points.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3))).export(path)
    with pytest.raises(LayerCodeError, match="not a triangle mesh|no triangle"):
        load_mesh(path)


def test_extent_height_and_longest_axis():
    mesh = trimesh.creation.box(extents=(10, 30, 20))
    mesh.apply_translation([1, 2, 3])
    assert extent_along(mesh, "x") == pytest.approx((-4, 6))
    assert extent_along(mesh, "z") == pytest.approx((-7, 13))
    assert height_along(mesh, "y") == pytest.approx(30)
    assert longest_axis(mesh) == "y"
    with pytest.raises(LayerCodeError):
        extent_along(mesh, "w")


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_orient_for_print_puts_axis_up(axis):
    mesh = trimesh.creation.box(extents=(10, 30, 20))
    mesh.apply_translation([5, -7, 40])
    marker = np.array([[5, -7, 40]]) + 0.5 * np.array([10, 30, 20]) * (np.array(["x", "y", "z"]) == axis)
    oriented = orient_for_print(mesh, axis)
    low, high = oriented.bounds
    assert low[2] == pytest.approx(0) and high[2] == pytest.approx(height_along(mesh, axis))
    assert (low[0] + high[0]) / 2 == pytest.approx(0) and (low[1] + high[1]) / 2 == pytest.approx(0)
    transform = print_transform(mesh, axis)
    assert np.linalg.det(transform[:3, :3]) == pytest.approx(1)
    moved = trimesh.transform_points(marker, transform)
    assert moved[0, 2] == pytest.approx(high[2])  # the +axis face centre ends on top
    assert oriented.volume == pytest.approx(mesh.volume)
    assert mesh.bounds[0, 2] == pytest.approx(30)  # the input is not changed


def test_resolve_shape_and_unknown_shape():
    assert resolve_mesh("shape:box").is_watertight
    with pytest.raises(LayerCodeError, match="unknown shape"):
        resolve_mesh("shape:teapot")
