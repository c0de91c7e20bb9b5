import numpy as np
import pytest

from layercode.errors import LayerCodeError
from layercode.shapes import SHAPES, cheese_wedge, make_shape, shape_names

EXTENTS = {
    "sphere": (40, 40, 40),
    "box": (30, 30, 40),
    "vase": (36, 34.5, 60),
    "bracket": (60, 40, 42),
    "cheese": (60, 30, 40),
    "knot": (46.5, 48.5, 21),
}


@pytest.fixture(scope="module")
def built():
    return {name: make_shape(name) for name in shape_names()}


def test_every_shape_is_listed_with_an_extent():
    assert set(SHAPES) == set(EXTENTS)


@pytest.mark.parametrize("name", sorted(EXTENTS))
def test_shape_is_a_printable_solid(built, name):
    mesh = built[name]
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    assert len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume > 0
    assert np.allclose(mesh.extents, EXTENTS[name], atol=0.6)
    low, high = mesh.bounds
    assert low[2] == pytest.approx(0, abs=1e-9)
    assert (low[0] + high[0]) / 2 == pytest.approx(0, abs=0.6)
    assert 20 <= mesh.extents.max() <= 80


def test_cheese_is_seeded_and_holed():
    a, b, c = cheese_wedge(seed=3), cheese_wedge(seed=3), cheese_wedge(seed=4)
    assert np.array_equal(a.vertices, b.vertices)
    assert a.volume != pytest.approx(c.volume)
    full = 60 * 30 * 40 / 2
    more = cheese_wedge(holes=150, seed=3)
    assert more.is_watertight
    assert more.volume < a.volume < full * 0.95


def test_vase_is_twisted():
    def top_lobe_angle(mesh):
        top = mesh.vertices[np.abs(mesh.vertices[:, 2] - mesh.bounds[1, 2]) < 1e-6]
        top = top[np.hypot(top[:, 0], top[:, 1]) > 1e-6]
        widest = top[np.argmax(np.hypot(top[:, 0], top[:, 1]))]
        return np.degrees(np.arctan2(widest[1], widest[0]))

    plain, twisted = make_shape("vase", twist_deg=0), make_shape("vase", twist_deg=25)
    assert (top_lobe_angle(twisted) - top_lobe_angle(plain)) % 60 == pytest.approx(25, abs=2)


def test_unknown_shape():
    with pytest.raises(LayerCodeError, match="unknown shape"):
        make_shape("dodecahedron")
