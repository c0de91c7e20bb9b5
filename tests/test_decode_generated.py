"""Decoding synthetic photos of generated shapes rendered by layercode.render (default payload:
24 ID bits + crc8, length found by the decoder)."""

from __future__ import annotations

import pytest

from layercode import shapes
from layercode.plan import make_plan


@pytest.mark.parametrize("shape,view", [("sphere", (30.0, 15.0)), ("vase", (100.0, 0.0))])
def test_rendered_shape_decodes_with_crc(shape, view):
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


def test_rendered_shape_without_tag_is_refused():
    render = pytest.importorskip("layercode.render")
    import numpy as np

    from layercode.decode import decode_image

    mesh = shapes.sphere()
    photo = render.render_photo(mesh, np.array([mesh.bounds[0][2], mesh.bounds[1][2]]), [(200, 90, 90)], size=512)
    result = decode_image(photo)
    assert not result.found and result.id is None
