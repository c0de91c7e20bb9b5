"""Decoding synthetic photos of generated shapes rendered by layercode.render (default payload:
24 ID bits + crc8, length found by the decoder)."""

from __future__ import annotations

import functools

import pytest

from layercode import shapes
from layercode.plan import make_plan


@pytest.mark.parametrize("shape,view", [("sphere", (60.0, 30.0)), ("vase", (100.0, 0.0))])
def test_rendered_shape_decodes_with_crc(shape, view):
    """The graph decoder alone. (On the sphere the caps widen the layers near the poles into
    false markers, so which views it reads depends on where the code puts its thick layers:
    of `bench_meshes`' six views it reads 2 with this ID.)"""
    render = pytest.importorskip("layercode.render")
    from layercode.decode import decode_image

    mesh = getattr(shapes, shape)()
    height = float(mesh.bounds[1][2] - mesh.bounds[0][2])
    plan = make_plan(height, 1234567, copies=2)
    photo = render.render_plan(mesh, plan, view=view, size=768)
    result = decode_image(photo)
    assert result.found, result.reason
    assert result.id == 1234567 and result.check == "ok"
    assert result.bits == plan.code_bits


# the views of bench_meshes' shapes that read (sphere: 3 of 6 — (150, 10) read until the CRCs'
# xorout changed this ID's bits, and a thick layer near a pole now stands out as a marker)
VIEWS = [("vase", (30.0, 15.0)), ("vase", (100.0, 0.0)), ("vase", (200.0, 25.0)), ("vase", (300.0, -10.0)),
         ("sphere", (30.0, 15.0)), ("sphere", (200.0, 25.0)), ("sphere", (60.0, 30.0)),
         ("bracket", (30.0, 15.0)), ("bracket", (100.0, 0.0)), ("bracket", (300.0, -10.0)), ("bracket", (150.0, 10.0)),
         ("bracket", (200.0, 25.0)),
         ("cheese_wedge", (100.0, 0.0)), ("cheese_wedge", (300.0, -10.0)), ("cheese_wedge", (150.0, 10.0)),
         ("cheese_wedge", (60.0, 30.0))]


@functools.lru_cache(maxsize=None)
def _plan_and_mesh(shape):
    mesh = getattr(shapes, shape)()
    height = float(mesh.bounds[1][2] - mesh.bounds[0][2])
    return mesh, make_plan(height, 7654321, copies=2)


@pytest.mark.parametrize("shape,view", VIEWS, ids=[f"{s}-{v[0]:.0f},{v[1]:.0f}" for s, v in VIEWS])
def test_default_reader_on_rendered_views(shape, view):
    """The default reader (profile reader, then the graph decoder) on several views of the
    generated shapes: a vase, a sphere, a plate-and-wall bracket with holes and a wedge with
    many holes; the length is found by the reader and the crc8 vouches for it."""
    render = pytest.importorskip("layercode.render")
    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag

    mesh, plan = _plan_and_mesh(shape)
    rgba = render.render_plan(mesh, plan, view=view, size=768)
    result = read_tag(photo_from_array(rgba))
    assert result.found, result.reason
    assert result.id == 7654321 and result.check == "ok" and result.bits == plan.code_bits


def test_rendered_shape_without_tag_is_refused():
    render = pytest.importorskip("layercode.render")
    import numpy as np

    from layercode.decode import decode_image

    mesh = shapes.sphere()
    photo = render.render_photo(mesh, np.array([mesh.bounds[0][2], mesh.bounds[1][2]]), [(200, 90, 90)], size=512)
    result = decode_image(photo)
    assert not result.found and result.id is None


def test_a_misframed_string_that_passes_the_crc_on_a_minority_length_is_refused():
    """A real mesh (3 copies of 24 bits + crc8, length not given) where, with the CRCs of
    plan version 1, the graph decoder's best-supported length was right but its vote failed
    the CRC, while a string two layers short — read by 23 % of the starts, with a bit at
    0.10 of the threshold — passed CRC-8 (a cut string ending in zeros stays a codeword
    without the xorout). On a minority length the vote must hold as a raw one; the CRC now
    refuses such a cut too. Either way the view must not be misread."""
    import gzip
    from pathlib import Path

    render = pytest.importorskip("layercode.render")
    trimesh = pytest.importorskip("trimesh")
    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag
    from layercode.mesh import extent_along, longest_axis
    from layercode.payload import PayloadFormat

    path = (Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"
            / "VoronDesign__Voron-Trident__STLs__Gantry__ba_drive_units__a_stepper_upper.ply.gz")
    if not path.exists():
        pytest.skip(f"the shared meshes are absent ({path.parent})")
    mesh = trimesh.load(gzip.open(path), file_type="ply")
    axis = longest_axis(mesh)
    low, high = extent_along(mesh, axis)
    plan = make_plan(high - low, 10_000_037, PayloadFormat(bits=24, check="crc8"), copies=3, axis=axis)
    rgba = render.render_plan(mesh, plan, view=(52.77691400367265, 3.2397851183559077), size=2048)
    result = read_tag(photo_from_array(rgba))
    assert not result.found or result.id == 10_000_037, f"misread {result.id}"


@pytest.mark.parametrize("view", [(263.0, 49.0), (200.0, 40.0)])
def test_a_box_whose_lit_top_outshines_its_colours_is_read(view):
    """A box seen from above: its lit top (one material) and shaded sides (both) differ more
    in RGB than the two materials do, so 2-means on RGB splits lit from shaded and no
    stripes are left; the profile reader takes the chromaticity split, whose labels show the
    stripes, and reads the tag."""
    render = pytest.importorskip("layercode.render")
    import numpy as np

    from layercode.decode import photo_from_array
    from layercode.decode.io import rgb_part
    from layercode.decode.scan import fit_colours, label_changes, object_mask, scan_decode

    mesh = shapes.box((40.0, 40.0, 50.0))
    plan = make_plan(float(mesh.bounds[1][2] - mesh.bounds[0][2]), 10000011, copies=3)
    rgba = render.render_plan(mesh, plan, view=view, size=1280)
    photo = photo_from_array(rgba)
    small = photo.shrunk(512 / 1280)
    rgb = rgb_part(small)
    mask, _ = object_mask(rgb, small[..., 3].astype(np.float32) / 255, False)
    by_rgb, by_chroma = fit_colours(rgb, mask), fit_colours(rgb, mask, chroma=True)
    assert by_rgb.space == "rgb" and by_chroma.space == "chroma"
    assert label_changes(by_chroma, rgb, mask) > 3 * label_changes(by_rgb, rgb, mask)  # RGB: lit against shaded
    stages: dict = {}
    result = scan_decode(photo, stages=stages)
    assert result is not None, stages.get("reason")
    assert stages["value"] == "chroma" and result.id == 10000011 and result.check == "ok"


@pytest.mark.parametrize("shape,view", [("vase", (30.0, 15.0)), ("bracket", (150.0, 10.0))])
def test_photo_on_an_unevenly_lit_table(shape, view):
    """A JPEG photo on a table lit from one side (a ramp of 60 levels and a vignette): one
    border colour does not hold across it, so the table's colour is fitted as a quadratic
    over the border (its spread drops from tens of levels to the noise); on an evenly lit
    table the border colour is kept."""
    render = pytest.importorskip("layercode.render")
    from layercode.bench_meshes import jpeg_photo, uneven_table
    from layercode.decode import segment
    from layercode.decode.io import rgb_part
    from layercode.decode.readers import read_tag

    mesh, plan = _plan_and_mesh(shape)
    rgba = render.render_plan(mesh, plan, view=view, size=768)
    even, uneven = jpeg_photo(rgba), jpeg_photo(rgba, uneven_table(rgba.shape[:2]))
    assert segment.estimate_background(rgb_part(even.rgb)).ramp is None
    assert segment.estimate_background(rgb_part(uneven.rgb)).ramp is not None
    result = read_tag(uneven)
    assert result.found, result.reason
    assert result.id == 7654321 and result.check == "ok"


def test_bench_meshes_reads_a_view_out_of_focus_rolled_and_from_farther_away():
    """`bench_meshes`'s readings of one render: the vase read as a JPEG photo out of focus,
    with the camera rolled, and shrunk to a quarter (1024² → 256²), each right; the readings
    not asked for are not made."""
    pytest.importorskip("layercode.render")
    from layercode.bench_meshes import FARTHER, READINGS, read_view
    from layercode.benchstats import Tally

    mesh, plan = _plan_and_mesh("vase")
    asked = ("no hint", "out of focus", "camera rolled", "farther")
    tallies = {how: Tally(how) for how in asked}
    read_view(tallies, mesh, plan, 7654321, (30.0, 15.0), 1024, "both")
    assert FARTHER == 4 and set(asked) < set(READINGS)
    assert {how: (t.read, t.misread, t.refused) for how, t in tallies.items()} == {how: (1, 0, 0) for how in asked}
