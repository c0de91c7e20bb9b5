import numpy as np
import pytest

from layercode import codec
from layercode.depth import Camera, boundary_heights, depth_map, intersect_planes
from layercode.errors import LayerCodeError


def look_at(eye, target, up=(0, 0, 1)):
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward])
    return R, -R @ eye


def project(camera, points):
    cam = (camera.R @ points.T).T + camera.t
    uv = (camera.K @ cam.T).T
    return uv[:, :2] / uv[:, 2:3], cam[:, 2]


@pytest.fixture
def camera():
    K = np.array([[1800.0, 0, 1024], [0, 1800.0, 1024], [0, 0, 1]])
    R, t = look_at((180, -140, 90), (0, 0, 25))
    return Camera(K, R, t)


def test_points_on_a_cylinder_are_recovered(camera):
    # boundary curves of a tagged cylinder: circles at the coding-layer boundary heights
    units = codec.encode_units("0110100111", 2, 4)
    heights = boundary_heights(units, 0.8)
    angles = np.linspace(-1.2, 0.3, 40)
    truth = np.array([(15 * np.cos(a), 15 * np.sin(a), z) for z in heights for a in angles])
    pixels, depth_true = project(camera, truth)
    pixels += np.random.default_rng(1).normal(0, 0.05, pixels.shape)  # sub-pixel noise
    plane_of_pixel = np.repeat(heights, len(angles))
    points = intersect_planes(camera, pixels, plane_of_pixel)
    assert np.abs(points - truth).max() < 0.1
    assert np.allclose(points[:, 2], plane_of_pixel)
    assert np.abs(depth_map(camera, pixels, plane_of_pixel) - depth_true).max() < 0.2


def test_boundary_heights_follow_units():
    assert np.allclose(boundary_heights([4, 1, 1, 2], 0.5, base_mm=1.0), [3.0, 3.5, 4.0, 5.0])
    with pytest.raises(LayerCodeError):
        boundary_heights([1], 0)


def test_rays_parallel_to_layers_refused():
    K = np.eye(3)
    R, t = look_at((100, 0, 10), (0, 0, 10))
    with pytest.raises(LayerCodeError, match="parallel"):
        intersect_planes(Camera(K, R, t), np.array([[0.0, 0.0]]), np.array([5.0]))
