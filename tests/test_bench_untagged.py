"""The untagged-stripes benchmark's layer patterns, and the default reader refusing them on a
generated vase (the benchmark itself runs on real meshes in `make bench`)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from layercode import shapes
from layercode.bench_untagged import KINDS, layer_edges
from layercode.payload import PayloadFormat
from layercode.plan import make_plan


def test_even_layers_are_all_h_thick_but_the_last():
    edges = layer_edges("even layers", 10.0, 0.3, random.Random(0))
    assert edges[0] == 0.0 and edges[-1] == 10.0
    assert np.allclose(np.diff(edges)[:-1], 0.3)
    assert 0 < np.diff(edges)[-1] <= 0.3 + 1e-9


def test_random_layers_stay_within_their_range_and_vary():
    edges = layer_edges("random layers", 50.0, 0.3, random.Random(1))
    thick = np.diff(edges)[:-1] / 0.3
    assert edges[0] == 0.0 and edges[-1] == 50.0
    assert thick.min() >= 0.6 and thick.max() <= 4.4
    assert thick.std() > 0.8  # uniform on 0.6–4.4: σ ≈ 1.1


@pytest.mark.parametrize("kind", KINDS)
def test_untagged_vase_is_refused(kind):
    render = pytest.importorskip("layercode.render")
    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag

    mesh = shapes.vase()
    height = float(mesh.bounds[1][2] - mesh.bounds[0][2])
    plan = make_plan(height, 0xC0FFEE42, PayloadFormat(bits=32, check="none"), copies=2)
    if kind == "foreign tag":
        edges, bands = render.plan_bands(plan)
    else:
        edges = layer_edges(kind, height, plan.h_mm, random.Random(3))
        bands = [render.DEFAULT_COLORS[("black", "white")[i % 2]] for i in range(len(edges) - 1)]
    rgba = render.render_photo(mesh, edges, bands, view=(30.0, 15.0), size=768)
    result = read_tag(photo_from_array(rgba))
    assert not result.found and result.id is None, result
    if kind == "even layers":  # the profiles show no bit ratio: the graph decoder is not asked
        from layercode.decode.scan import UNTAGGED_REASON

        assert result.reason == UNTAGGED_REASON and result.stages["scan"]["untagged"]
        assert "ms" not in result.stages  # (the graph decoder's stage timings)
    if kind == "foreign tag":  # read as ours, its 32 bits fail the CRC-8 (the raw reading finds the ID)
        raw = read_tag(photo_from_array(rgba), bits=32, check="none")
        assert raw.found and raw.id == 0xC0FFEE42, raw.reason
