"""Cross-sections of a mesh as Ember slice images: 1280×800 px, 50 µm per pixel, 8-bit grey."""

from __future__ import annotations

import numpy as np

from layercode.ember.settings import IMAGE_HEIGHT, IMAGE_WIDTH, PIXEL_UM
from layercode.errors import LayerCodeError


def to_manifold(mesh):
    """A manifold3d solid from a trimesh mesh (mm)."""
    import manifold3d

    solid = manifold3d.Manifold(
        manifold3d.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32),
                        tri_verts=np.asarray(mesh.faces, np.uint32))
    )
    if solid.is_empty():
        raise LayerCodeError("the mesh is not a closed solid, so it cannot be sliced for resin printing",
                             "repair it (e.g. make it watertight) and try again")
    return solid


def placement_offset(bounds_xy: np.ndarray) -> tuple[float, float]:
    """The XY point (mm) of a part's bounds that goes to the image centre."""
    centre = (bounds_xy[0] + bounds_xy[1]) / 2
    return float(centre[0]), float(centre[1])


def check_fits(mesh_bounds: np.ndarray, build_mm: tuple[float, float, float]) -> None:
    size = mesh_bounds[1] - mesh_bounds[0]
    for extent, limit, name in zip(size, build_mm, "xyz"):
        if extent > limit + 1e-6:
            raise LayerCodeError(
                f"the part is {size[0]:.1f} × {size[1]:.1f} × {size[2]:.1f} mm; its {name} extent "
                f"{extent:.1f} mm exceeds the Ember's {limit:g} mm",
                f"the build volume is {build_mm[0]:g} × {build_mm[1]:g} × {build_mm[2]:g} mm: scale the part "
                "down or choose another print axis",
            )


def slice_image(solid, z_mm: float, centre_xy: tuple[float, float], mirror: bool = False) -> np.ndarray:
    """The cross-section of ``solid`` at height ``z_mm`` as a uint8 image (255 = cure)."""
    import cv2

    image = np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH), np.uint8)
    polygons = solid.slice(z_mm).to_polygons()
    if not polygons:
        return image
    scale = 1000.0 / PIXEL_UM
    contours = []
    for poly in polygons:
        pts = np.asarray(poly, np.float64)
        x = (pts[:, 0] - centre_xy[0]) * scale
        y = (pts[:, 1] - centre_xy[1]) * scale
        if mirror:
            x = -x
        cols = x + IMAGE_WIDTH / 2
        rows = IMAGE_HEIGHT / 2 - y
        contours.append(np.round(np.stack([cols, rows], 1) * 16).astype(np.int32))
    # Outer boundaries and holes alternate orientation; even-odd filling of all contours at once
    # gives holes without needing to know which is which.
    cv2.fillPoly(image, contours, 255, lineType=cv2.LINE_8, shift=4)
    return image


def encode_png(image: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise LayerCodeError("could not encode a slice image as PNG")
    return data.tobytes()
