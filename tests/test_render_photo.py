"""The renderer draws what the geometry and the bands say (checked by independent projection)."""

import cv2
import numpy as np
import pytest
import trimesh

from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat
from layercode.plan import make_plan
from layercode.render import Lighting, project, render, render_plan, render_plan_result
from layercode.render.camera import view_vectors
from layercode.shapes import box, bracket, sphere

RED, BLUE = "#e07874", "#70728c"


def stripes(top, step):
    edges = np.arange(0.0, top + step, step)
    edges[-1] = max(edges[-1], top)
    return edges, [RED if i % 2 else BLUE for i in range(len(edges) - 1)]


def is_red(rgb):
    rgb = np.asarray(rgb, float)
    return rgb[..., 0] > rgb[..., 2] + 20


def is_blue(rgb):
    rgb = np.asarray(rgb, float)
    return rgb[..., 2] > rgb[..., 0] + 10


def test_image_size_dtype_and_channels():
    mesh = box((20, 20, 30))
    edges, colors = stripes(30, 3)
    rgba = render(mesh, edges, colors, "z", (20, 10), (96, 64)).rgba
    assert rgba.shape == (64, 96, 4) and rgba.dtype == np.uint8
    assert 0 < (rgba[..., 3] > 0).mean() < 1
    assert np.all(rgba[rgba[..., 3] == 0, :3] == 0)


def test_band_colours_at_projected_surface_points():
    """Visible points of a convex sphere, projected independently, show their band's colour."""
    mesh = sphere(40, subdivisions=4)
    edges, colors = stripes(40, 2.5)
    view = (40, 20)
    result = render(mesh, edges, colors, "z", view, 256, antialias=1)
    points, faces = trimesh.sample.sample_surface_even(mesh, 4000, seed=1)
    normals = mesh.face_normals[faces]
    to_camera = result.camera.position - points
    to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
    visible = np.einsum("ij,ij->i", normals, to_camera) > 0.4
    pixel_mm = np.linalg.norm(result.camera.position) / result.camera.focal_px
    distance_to_edge = np.min(np.abs(points[:, 2, None] - edges[None, :]), axis=1)
    clear = visible & (distance_to_edge > 3 * pixel_mm)
    assert clear.sum() > 300
    cols, rows = np.floor(project(result.camera, points[clear])).astype(int).T
    band = np.searchsorted(edges, points[clear, 2], side="right") - 1
    seen = result.rgba[rows, cols, :3]
    expect_red = band % 2 == 1
    assert np.all(is_red(seen[expect_red]))
    assert np.all(is_blue(seen[~expect_red]))
    assert np.array_equal(result.labels[rows, cols], band)


def test_band_thickness_along_a_box_face():
    """Looking straight at a box face (elevation 0), the band rows are where the plan's edges
    project, so each band's thickness in pixels follows its thickness in mm."""
    mesh = box((30, 30, 40))
    edges = np.array([0, 4, 5, 6, 8, 9, 11, 12, 16, 17, 18, 20, 40.0])
    colors = [BLUE if i % 2 == 0 else RED for i in range(len(edges) - 1)]
    result = render(mesh, edges, colors, "z", (0, 0), (200, 300), antialias=1)
    column = 100
    red_rows = is_red(result.rgba[:, column, :3])
    alpha = result.rgba[:, column, 3] > 0
    face_x = 15.0
    boundary_rows = project(result.camera, np.stack([np.full(len(edges), face_x), np.zeros(len(edges)), edges], -1))[:, 1]
    for k in range(len(edges) - 1):
        bottom, top = boundary_rows[k], boundary_rows[k + 1]  # rows grow downwards
        inside = np.arange(int(np.ceil(top + 0.5)), int(np.floor(bottom - 0.5)))
        assert len(inside) >= 3
        assert np.all(alpha[inside])
        assert np.all(red_rows[inside] == (colors[k] == RED)), k
    run_lengths = np.diff(np.flatnonzero(np.diff(red_rows[alpha].astype(int))))  # top to bottom
    projected = -np.diff(boundary_rows)[1:-1][::-1]
    assert np.allclose(run_lengths, projected, atol=1.01)


def test_top_face_on_a_band_edge_takes_the_band_below():
    mesh = box((30, 30, 20))
    result = render(mesh, [0, 10, 20, 30], [BLUE, RED, BLUE], "z", (30, 60), 128, antialias=1)
    top = project(result.camera, [[0, 0, 20.0]])[0].astype(int)
    assert is_red(result.rgba[top[1], top[0], :3])


def coverage(camera, mesh, factor=8):
    """Share of each pixel covered by the union of the projected triangles (rasterised at 8×)."""
    big = np.zeros((camera.height * factor, camera.width * factor), np.uint8)
    tri = project(camera, mesh.vertices)[mesh.faces] * factor
    shift = 4
    for triangle in np.round((tri - 0.5) * (1 << shift)).astype(np.int32):
        cv2.fillConvexPoly(big, triangle, 1, lineType=cv2.LINE_8, shift=shift)
    return big.reshape(camera.height, factor, camera.width, factor).mean(axis=(1, 3))


@pytest.mark.parametrize("view", [(30, 25), (200, -40), (90, 0)])
def test_alpha_matches_silhouette(view):
    mesh = bracket()
    result = render(mesh, *stripes(42, 3), "z", view, 200, antialias=4)
    expected = coverage(result.camera, mesh, 16)
    alpha = result.rgba[..., 3] / 255.0
    error = np.abs(alpha - expected)
    outline = ((expected > 0) & (expected < 1)) | ((alpha > 0) & (alpha < 1))
    assert expected.sum() > 5000 and outline.sum() > 300
    assert error[outline].mean() < 0.08
    assert error.max() < 0.4
    assert np.all(alpha[expected == 0] == 0)
    inner = cv2.erode((expected == 1).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.all(alpha[inner] == 1)


def test_antialiased_edges_have_intermediate_alpha_and_colours():
    mesh = sphere(40, subdivisions=4)
    edges, colors = stripes(40, 4)
    smooth = render(mesh, edges, colors, "z", (0, 0), 160, antialias=4, seed=1)
    hard = render(mesh, edges, colors, "z", (0, 0), 160, antialias=1)
    partial = (smooth.rgba[..., 3] > 0) & (smooth.rgba[..., 3] < 255)
    assert set(np.unique(hard.rgba[..., 3])) == {0, 255}
    outline = cv2.morphologyEx((hard.rgba[..., 3] > 0).astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    assert partial.sum() > 0.5 * np.pi * smooth.rgba.shape[0] * 0.85
    assert np.all(outline.astype(bool)[partial])
    def blended_share(image):
        found = total = 0
        for c in range(50, 111, 5):
            labels, red = hard.labels[:, c], image[:, c, 0].astype(int)
            for r in range(30, 130):
                if labels[r] >= 0 and labels[r + 1] >= 0 and labels[r] != labels[r + 1]:
                    low, high = sorted((red[r - 3], red[r + 4]))
                    total += 1
                    found += any(low + 10 < red[k] < high - 10 for k in (r, r + 1))
        return found / total

    assert blended_share(hard.rgba) == 0
    assert blended_share(smooth.rgba) > 0.5  # band edges blend the two colours


def plate_with_tower():
    plate = trimesh.creation.box(extents=(60, 60, 4))
    plate.apply_translation([0, 0, 2])
    tower = trimesh.creation.box(extents=(10, 10, 30))
    tower.apply_translation([0, 0, 19])
    return trimesh.boolean.union([plate, tower], engine="manifold")


def test_shadow_darkens_only_the_occluded_lit_surface():
    mesh = plate_with_tower()
    light = Lighting(key_direction=(-60, 35))
    on = render(mesh, [0, 100], [RED], "z", (30, 45), 200, lighting=light, antialias=1)
    off = render(mesh, [0, 100], [RED], "z", (30, 45), 200, antialias=1,
                 lighting=Lighting(key_direction=(-60, 35), shadows=False))
    brightness_on = on.rgba[..., :3].astype(int).sum(-1)
    brightness_off = off.rgba[..., :3].astype(int).sum(-1)
    darker = brightness_on < brightness_off - 30
    assert darker.sum() > 300
    assert np.all(brightness_on <= brightness_off + 1)
    # every darkened pixel shows the plate's top face (a light-facing surface) in the tower's shadow
    cam = on.camera
    rows, cols = np.nonzero(darker)
    from layercode.render.camera import pixel_rays
    from layercode.render.shade import light_vector
    dirs = pixel_rays(cam, cols + 0.5, rows + 0.5)
    hit = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        np.repeat(cam.position[None], len(dirs), 0), dirs, multiple_hits=False)[0]
    assert np.allclose(hit[:, 2], 4.0, atol=1e-3)
    toward = light_vector(light, cam)
    assert toward[2] > 0
    # the ray from each such point towards the light passes through the tower (slab test)
    low, high = np.array([-5, -5, 4.0]), np.array([5, 5, 34.0])
    with np.errstate(divide="ignore"):
        t0, t1 = (low - hit) / toward, (high - hit) / toward
    near = np.minimum(t0, t1).max(axis=1)
    far = np.maximum(t0, t1).min(axis=1)
    assert np.all((near <= far) & (far > 0))


def test_convex_shape_casts_no_shadow_on_itself():
    mesh = sphere(40, subdivisions=4)
    a = render(mesh, [0, 40], [RED], "z", (10, 30), 160, antialias=1)
    b = render(mesh, [0, 40], [RED], "z", (10, 30), 160, antialias=1, lighting=Lighting(shadows=False))
    assert np.abs(a.rgba.astype(int) - b.rgba.astype(int)).max() <= 1


def test_smooth_normals_remove_facets():
    mesh = sphere(40, subdivisions=2)
    def roughness(angle):
        rgba = render(mesh, [0, 40], [RED], "z", (0, 0), 200, antialias=1, smooth_angle_deg=angle,
                      lighting=Lighting(shadows=False, specular=0)).rgba
        grey = rgba[..., :3].astype(float).sum(-1)
        inner = cv2.erode((rgba[..., 3] == 255).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        lap = np.abs(cv2.Laplacian(grey, cv2.CV_64F))
        return lap[inner].mean()
    assert roughness(30) < 0.5 * roughness(0)


def test_seeded_noise_is_reproducible_and_has_the_requested_spread():
    mesh = box((20, 20, 30))
    edges, colors = stripes(30, 3)
    args = (mesh, edges, colors, "z", (30, 20), 128)
    clean = render(*args, background="#808080").rgba.astype(int)
    a = render(*args, background="#808080", noise=6, seed=5).rgba
    b = render(*args, background="#808080", noise=6, seed=5).rgba
    c = render(*args, background="#808080", noise=6, seed=6).rgba
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(a[..., :3].astype(int) - clean[..., :3]) == pytest.approx(6, rel=0.1)
    assert np.all(a[..., 3] == 255)


def test_background_colour_and_blur():
    mesh = box((20, 20, 30))
    edges, colors = stripes(30, 3)
    sharp = render(mesh, edges, colors, "z", (30, 20), 128, background="#102030")
    empty = render(mesh, edges, colors, "z", (30, 20), 128).rgba[..., 3] == 0
    assert np.all(sharp.rgba[empty][:, :3] == [16, 32, 48])
    assert not np.any(np.all(sharp.rgba[~empty][:, :3] == [16, 32, 48], axis=1))
    assert np.all(sharp.rgba[..., 3] == 255)
    blurred = render(mesh, edges, colors, "z", (30, 20), 128, background="#102030", blur=2.0)
    def steepest(image):
        return np.percentile(np.abs(np.diff(image[..., :3].astype(int), axis=0)), 99.5)
    assert steepest(blurred.rgba) < 0.5 * steepest(sharp.rgba)
    transparent = render(mesh, edges, colors, "z", (30, 20), 128, blur=2.0).rgba[..., 3]
    assert ((transparent > 0) & (transparent < 255)).sum() > ((sharp.labels >= 0).sum() ** 0.5) * 4


def test_view_direction_conventions():
    mesh = box((20, 20, 40))
    edges, colors = stripes(40, 5)
    edges[1:-1] += 0.3  # no band edge exactly on a pixel centre's height
    side = render(mesh, edges, colors, "z", (0, 0), 120, antialias=1).labels
    rows_vary = np.any(np.diff(side, axis=0)[side[1:] >= 0] != 0)
    cols_vary = np.any((np.diff(side, axis=1) != 0) & (side[:, 1:] >= 0) & (side[:, :-1] >= 0))
    assert rows_vary and not cols_vary
    assert side[np.nonzero(side >= 0)[0].max(), 60] == 0  # bottom band at the bottom of the image
    above = render(mesh, edges, colors, "z", (0, 90), 120, antialias=1).labels
    assert set(np.unique(above)) == {-1, len(colors) - 1}  # from above only the top band shows
    towards, up = view_vectors("x", 0, 0)
    assert np.allclose(towards, [0, 1, 0]) and np.allclose(up, [1, 0, 0])
    lying = render(mesh, [0, 10, 40], [BLUE, RED], "y", (0, 0), 120, antialias=1).labels
    assert set(np.unique(lying)) == {-1, 0, 1}


def test_render_plan_follows_the_plan_layers():
    mesh = box((30, 30, 40))
    plan = make_plan(40.0, 1234, PayloadFormat(bits=12, check="crc4"), copies=1, axis="z")
    result = render_plan_result(mesh, plan, (0, 0), (150, 220), antialias=1)
    column = result.labels[:, 75]
    seen = column[column >= 0]
    expected_order = np.arange(len(plan.layers))[::-1]
    order = seen[np.r_[True, seen[1:] != seen[:-1]]]
    assert np.array_equal(order, expected_order)
    rgb = result.rgba[:, 75, :3][column >= 0]
    colours = np.array([plan.layers[k].color for k in seen])
    assert np.all(is_red(rgb[colours == "white"])) and np.all(is_blue(rgb[colours == "black"]))
    rgba = render_plan(mesh, plan, (0, 0), (150, 220), colors={"black": "#000000", "white": "#ffffff"})
    assert rgba.shape == (220, 150, 4)


def test_bad_arguments():
    mesh = box()
    with pytest.raises(LayerCodeError):
        render(mesh, [0, 10, 5], [RED, BLUE], "z")
    with pytest.raises(LayerCodeError):
        render(mesh, [0, 10], [RED, BLUE], "z")
    with pytest.raises(LayerCodeError):
        render(mesh, [0, 40], ["red"], "z", size=16)
    with pytest.raises(LayerCodeError):
        render(mesh, [0, 40], [RED], "q", size=16)
    plan = make_plan(60.0, 7, PayloadFormat(bits=12, check="crc4"), copies=1)
    with pytest.raises(LayerCodeError, match="60.00 mm tall part"):
        render_plan(mesh, plan, size=16)


def test_sphere_views_spread_and_skip_the_poles():
    from layercode.render import sphere_views
    views = sphere_views(30, max_abs_elevation=70)
    assert len(views) == 30
    elevations = np.array([e for _, e in views])
    assert np.all(np.abs(elevations) <= 70)
    assert abs(elevations.mean()) < 1e-6
    towards = np.array([view_vectors("z", *v)[0] for v in views])
    nearest = np.sort(towards @ towards.T, axis=1)[:, -2]
    assert nearest.max() < np.cos(np.radians(20))  # no two views closer than 20°


def test_reusing_a_camera_gives_the_same_image():
    mesh = box((20, 20, 30))
    edges, colors = stripes(30, 3)
    first = render(mesh, edges, colors, "z", (45, 30), (80, 60))
    again = render(mesh, edges, colors, camera=first.camera)
    assert np.array_equal(first.rgba, again.rgba)
