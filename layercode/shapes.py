"""Generated test shapes, no download needed: watertight ``trimesh.Trimesh`` in mm, +Z = print axis.

Each shape stands on z = 0. ``make_shape(name, **options)`` builds one by name; ``SHAPES`` lists
them with a one-line description. Built with NumPy grids (smooth surfaces) and manifold3d
(booleans for the holed parts). Only the standard library is imported at module level:
``layercode render --help`` lists ``SHAPES`` without loading NumPy or trimesh.
"""

from __future__ import annotations

import math

from layercode.errors import LayerCodeError


def _to_trimesh(vertices, faces):
    import numpy as np
    import trimesh

    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces, np.int64), process=True)
    mesh.fix_normals()
    return mesh


def _from_manifold(solid):
    import numpy as np

    result = solid.to_mesh()
    return _to_trimesh(np.asarray(result.vert_properties)[:, :3], np.asarray(result.tri_verts))


def _grid_faces(rows: int, cols: int, wrap_rows: bool):
    """Quads of a rows×cols vertex grid, columns closed around, rows closed if ``wrap_rows``."""
    import numpy as np

    i, j = np.meshgrid(np.arange(rows if wrap_rows else rows - 1), np.arange(cols), indexing="ij")
    i1, j1 = (i + 1) % rows, (j + 1) % cols
    a, b, c, d = i * cols + j, i * cols + j1, i1 * cols + j1, i1 * cols + j
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


def sphere(diameter: float = 40.0, subdivisions: int = 5):
    """A sphere of ``diameter`` mm resting on z = 0."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=diameter / 2)
    mesh.apply_translation([0, 0, diameter / 2])
    return mesh


def box(size: tuple[float, float, float] = (30.0, 30.0, 40.0)):
    """An axis-aligned box of ``size`` (x, y, z) mm, centred on XY, bottom at z = 0."""
    import trimesh

    mesh = trimesh.creation.box(extents=size)
    mesh.apply_translation([0, 0, size[2] / 2])
    return mesh


def vase(height: float = 60.0, radius: float = 18.0, lobes: int = 6, twist_deg: float = 120.0,
         rings: int = 160, segments: int = 240):
    """A solid twisted vase (after the paper's Fig. 14): a bulging, lobed, twisted body.

    ``radius`` is the widest radius in mm; the lobes turn by ``twist_deg`` from bottom to top.
    """
    import numpy as np

    t = np.linspace(0.0, 1.0, rings)
    theta = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    tt, th = np.meshgrid(t, theta, indexing="ij")
    profile = 0.62 + 0.38 * np.sin(math.pi * (0.12 + 0.8 * tt)) ** 1.5
    lobe = 1.0 + 0.09 * np.cos(lobes * (th - math.radians(twist_deg) * tt))
    r = radius / 1.09 * profile * lobe
    side = np.stack([r * np.cos(th), r * np.sin(th), tt * height], -1).reshape(-1, 3)
    faces = [_grid_faces(rings, segments, wrap_rows=False)]
    bottom, top = len(side), len(side) + 1
    ring = np.arange(segments)
    faces.append(np.stack([np.full(segments, bottom), (ring + 1) % segments, ring], -1))
    last = (rings - 1) * segments
    faces.append(np.stack([np.full(segments, top), last + ring, last + (ring + 1) % segments], -1))
    vertices = np.concatenate([side, [[0, 0, 0], [0, 0, height]]])
    return _to_trimesh(vertices, np.concatenate(faces))


def bracket(width: float = 60.0, depth: float = 40.0, height: float = 42.0, thickness: float = 6.0,
            hole_diameter: float = 6.5):
    """An L-shaped mounting bracket with bolt holes in both flanges and a slot (a CAD part)."""
    import numpy as np

    from manifold3d import Manifold

    base = Manifold.cube([width, depth, thickness])
    upright = Manifold.cube([width, thickness, height])
    gusset = Manifold.hull_points(np.array([
        [width / 2 - thickness / 2, thickness, thickness], [width / 2 + thickness / 2, thickness, thickness],
        [width / 2 - thickness / 2, depth * 0.7, thickness], [width / 2 + thickness / 2, depth * 0.7, thickness],
        [width / 2 - thickness / 2, thickness, height * 0.7], [width / 2 + thickness / 2, thickness, height * 0.7],
    ]))
    solid = base + upright + gusset
    r = hole_diameter / 2
    for x in (width * 0.2, width * 0.8):
        solid = solid - Manifold.cylinder(thickness * 3, r, circular_segments=48).translate([x, depth * 0.65, -thickness])
        horizontal = Manifold.cylinder(thickness * 3, r, circular_segments=48).rotate([-90, 0, 0])
        solid = solid - horizontal.translate([x, -thickness, height * 0.65])
    slot = Manifold.cube([width * 0.3, hole_diameter, thickness * 3]).translate([width * 0.35, depth * 0.82, -thickness])
    solid = solid - slot
    return _centre_xy(_from_manifold(solid))


def cheese_wedge(length: float = 60.0, width: float = 30.0, height: float = 40.0, holes: int = 60,
                 min_radius: float = 1.5, max_radius: float = 5.0, seed: int = 0):
    """A wedge with ``holes`` random spherical holes (the paper's Swiss-cheese stress test, Fig. 21).

    The wedge is ``height`` tall at x = 0 and falls to 0 at x = ``length``; hole centres and radii
    are drawn from ``numpy.random.default_rng(seed)``. Loose fragments are dropped.
    """
    import numpy as np

    from manifold3d import Manifold, OpType

    corners = np.array([[0, 0, 0], [length, 0, 0], [0, 0, height],
                        [0, width, 0], [length, width, 0], [0, width, height]], float)
    rng = np.random.default_rng(seed)
    cutters = []
    while len(cutters) < holes:
        x, y, z = rng.uniform([0, 0, 0], [length, width, height])
        if z > height * (1 - x / length):
            continue
        radius = rng.uniform(min_radius, max_radius)
        cutters.append(Manifold.sphere(radius, 24).translate([x, y, z]))
    solid = Manifold.batch_boolean([Manifold.hull_points(corners), *cutters], OpType.Subtract)
    parts = solid.decompose()
    solid = max(parts, key=lambda part: part.volume())
    return _centre_xy(_from_manifold(solid), bounds_xy=((0, length), (0, width)))


def torus_knot(p: int = 2, q: int = 3, size: float = 50.0, tube_diameter: float = 7.0,
               samples: int = 600, segments: int = 32):
    """A (p, q) torus knot tube (a trefoil by default) about ``size`` mm across."""
    import numpy as np

    s = np.linspace(0, 2 * math.pi, samples, endpoint=False)
    big, small = 0.3 * size, 0.14 * size

    def curve(u):
        radial = big + small * np.cos(q * u)
        return np.stack([radial * np.cos(p * u), radial * np.sin(p * u), small * np.sin(q * u)], -1)

    centre = curve(s)
    step = 2 * math.pi / samples
    tangent = curve(s + step) - curve(s - step)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.cross(tangent, [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    binormal = np.cross(tangent, normal)
    phi = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    offsets = np.cos(phi)[None, :, None] * normal[:, None, :] + np.sin(phi)[None, :, None] * binormal[:, None, :]
    vertices = (centre[:, None, :] + tube_diameter / 2 * offsets).reshape(-1, 3)
    return _centre_xy(_to_trimesh(vertices, _grid_faces(samples, segments, wrap_rows=True)))


def _centre_xy(mesh, bounds_xy=None):
    import numpy as np

    low, high = mesh.bounds
    if bounds_xy is not None:
        (x0, x1), (y0, y1) = bounds_xy
        low, high = np.array([x0, y0, low[2]]), np.array([x1, y1, high[2]])
    mesh.apply_translation([-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -mesh.bounds[0, 2]])
    return mesh


SHAPES = {
    "sphere": (sphere, "sphere, 40 mm diameter"),
    "box": (box, "box 30 × 30 × 40 mm"),
    "vase": (vase, "twisted lobed vase, 60 mm tall (paper Fig. 14)"),
    "bracket": (bracket, "L bracket with bolt holes and a slot, 60 × 40 × 42 mm (CAD part)"),
    "cheese": (cheese_wedge, "wedge 60 × 30 × 40 mm with 60 random holes, seeded (paper Fig. 21)"),
    "knot": (torus_knot, "trefoil torus-knot tube, about 50 mm across"),
}


def shape_names() -> list[str]:
    return list(SHAPES)


def make_shape(name: str, **options):
    """Build the generated shape ``name`` (one of ``SHAPES``) with optional keyword options."""
    if name not in SHAPES:
        raise LayerCodeError(f"unknown shape {name!r}", f"choose one of: {', '.join(SHAPES)}")
    return SHAPES[name][0](**options)
