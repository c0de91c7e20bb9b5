"""Our own tags on renders of real meshes from ../shared/data/meshes (skipped where it is absent),
the cases that set a decoder rule (see docs/decoder.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from layercode.payload import PayloadFormat
from layercode.plan import make_plan

MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def _render(name: str, code: int, view: tuple[float, float]):
    render = pytest.importorskip("layercode.render")
    path = MESHES / name
    if not path.is_file():
        pytest.skip(f"{MESHES} is absent")
    from layercode.decode import photo_from_array
    from layercode.mesh import extent_along, load_mesh, longest_axis

    mesh = load_mesh(path)
    axis = longest_axis(mesh)
    low, high = extent_along(mesh, axis)
    plan = make_plan(high - low, code, PayloadFormat(), copies=3, axis=axis)
    return photo_from_array(render.render_plan(mesh, plan, view=view, size=2048))


def test_a_material_close_to_the_background_keeps_its_layers():
    """The Voron test cube as a JPEG photo on a grey table: its lit blue-grey layers lie
    11–30 levels from the background, under half the Otsu cut (20), which dropped the front
    face. A cut just above the border's own spread keeps 1.6× the pixels, so it is taken."""
    import numpy as np

    from layercode.bench_meshes import jpeg_photo
    from layercode.decode import segment
    from layercode.decode.io import rgb_part
    from layercode.decode.readers import read_tag

    photo = jpeg_photo(_render("VoronDesign__Voron-2__STLs__Test_Prints__Voron_Design_Cube_v7.ply.gz", 10000026,
                               (84.00099012511001, -32.41760934921384)).rgba)
    assert photo.alpha is None and photo.chroma_step == 2
    rgb = rgb_part(photo.shrunk(0.25))
    near = segment.estimate_background(rgb, flood_share=np.inf, light_share=np.inf)  # (the cut alone, without the flood)
    otsu = segment.estimate_background(rgb, lost_share=np.inf, flood_share=np.inf, light_share=np.inf)
    assert near.threshold < otsu.threshold
    kept = [segment.foreground_mask(rgb, None, 1, b).sum() for b in (near, otsu)]
    assert kept[0] > 1.5 * kept[1]
    result = read_tag(photo)
    assert result.found, result.reason
    assert result.id == 10000026 and result.check == "ok"


def test_the_background_flooded_from_the_border_keeps_a_face_close_to_its_colour():
    """A spool-holder base as a JPEG photo on a grey table: its blue-grey layers lie 9–16
    levels from the table, and the cut (17.5 levels here) dropped a quarter of the object. The
    table flooded from the image border within its own noise does not reach them: the mask
    keeps 1.5× the pixels of the cut, matches the render's alpha and the photo reads."""
    from dataclasses import replace

    from layercode.bench_meshes import jpeg_photo
    from layercode.decode import segment
    from layercode.decode.io import resize_by, rgb_part
    from layercode.decode.readers import read_tag

    render = _render("VoronDesign__Voron-Trident__STLs__spool_holder__spool_holder_base.ply.gz", 10000005,
                     (42.40520570821261, -45.35626189892528))
    photo = jpeg_photo(render.rgba)
    rgb = rgb_part(photo.shrunk(0.25))
    flooded = segment.estimate_background(rgb, scale=0.25)
    assert flooded.flood
    true = resize_by(render.rgba[..., 3], 0.25) > 127
    masks = [segment.foreground_mask(rgb, None, 0, b, 0.25) for b in (flooded, replace(flooded, flood=False))]
    iou = [(m & true).sum() / (m | true).sum() for m in masks]
    assert iou[0] > 0.97 and iou[1] < 0.8  # (0.99 and 0.76 measured)
    result = read_tag(photo)
    assert result.found, result.reason
    assert result.id == 10000005 and result.check == "ok"
