"""Ray casting against a triangle mesh with Embree (embreex), and shading normals.

Coordinates are shifted to the mesh's bounding-box centre before they go to Embree's float32,
so hits on a 100 mm part are exact to about 1e-5 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MISS = -1


@dataclass
class Hits:
    """First hits of N rays: ``face`` is -1 where the ray missed; ``u``, ``v`` barycentric."""

    distance: np.ndarray  # (N,) float32 mm
    face: np.ndarray  # (N,) int32
    u: np.ndarray
    v: np.ndarray


def tracer_for(mesh, smooth_angle_deg: float = 30.0) -> "Tracer":
    """A ``Tracer`` for ``mesh``, reused while the mesh object and its data stay the same."""
    key = (id(mesh), hash(mesh), float(smooth_angle_deg))
    if key not in _CACHE:
        if len(_CACHE) >= 4:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = Tracer(mesh, smooth_angle_deg)
    return _CACHE[key]


_CACHE: dict = {}


class Tracer:
    """First-hit and occlusion queries on one mesh, plus per-corner shading normals."""

    def __init__(self, mesh, smooth_angle_deg: float = 30.0):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        vertices = np.asarray(mesh.vertices, float)
        self.faces = np.asarray(mesh.faces, np.int32)
        self.origin = (vertices.min(axis=0) + vertices.max(axis=0)) / 2.0
        self.scale = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=(vertices - self.origin).astype(np.float32), indices=self.faces)
        self.face_normals = np.asarray(mesh.face_normals, np.float32)
        self.corner_normals = corner_normals(mesh, smooth_angle_deg)

    def _local(self, origins, count):
        origins = np.asarray(origins, float)
        if origins.ndim == 1:
            return np.ascontiguousarray(np.broadcast_to((origins - self.origin).astype(np.float32), (count, 3)))
        return (origins - self.origin).astype(np.float32)

    def first_hits(self, origins, directions) -> Hits:
        """First hits of rays from ``origins`` (N×3, or one point) along unit ``directions``."""
        local = self._local(origins, len(directions))
        result = self._scene.run(local, np.ascontiguousarray(directions, np.float32), output=1)
        return Hits(result["tfar"], result["primID"], result["u"], result["v"])

    def occluded(self, origins, directions, local: bool = False) -> np.ndarray:
        """True where a ray from ``origins`` along ``directions`` hits the mesh; ``local``: the
        origins are already relative to ``self.origin`` (float32)."""
        local = np.ascontiguousarray(origins, np.float32) if local else self._local(origins, len(directions))
        return self._scene.run(local, np.ascontiguousarray(directions, np.float32), query="OCCLUDED") != MISS

    def shading_normals(self, hits: Hits, rows: np.ndarray) -> np.ndarray:
        """Interpolated unit normals (M×3) at hits ``rows`` (indices into ``hits``)."""
        face = hits.face[rows]
        u, v = hits.u[rows, None], hits.v[rows, None]
        corners = self.corner_normals
        normal = (1 - u - v) * corners[face, 0] + u * corners[face, 1] + v * corners[face, 2]
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        return normal


def corner_normals(mesh, smooth_angle_deg: float = 30.0) -> np.ndarray:
    """Per face-corner normals (F×3×3, float32), averaged over faces within ``smooth_angle_deg``.

    Faces that meet at a sharper angle keep their crease (CAD edges stay crisp, spheres and vases
    look smooth); 0 gives flat face normals. Averages are area-weighted.
    """
    faces = np.asarray(mesh.faces)
    normals = np.asarray(mesh.face_normals, float)
    if smooth_angle_deg <= 0:
        return np.repeat(normals[:, None, :], 3, axis=1).astype(np.float32)
    weighted = normals * np.asarray(mesh.area_faces, float)[:, None]
    corner_vertex = faces.ravel()
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    sizes = np.diff(np.r_[starts, len(sorted_vertex)])
    group = np.repeat(np.arange(len(starts)), sizes)
    repeats = sizes[group]
    a = np.repeat(np.arange(len(order)), repeats)
    offset = np.arange(len(a)) - np.repeat(np.cumsum(repeats) - repeats, repeats)
    b = starts[group[a]] + offset
    face_a, face_b = order[a] // 3, order[b] // 3
    keep = np.einsum("ij,ij->i", normals[face_a], normals[face_b]) >= np.cos(np.radians(smooth_angle_deg))
    target = order[a][keep]
    summed = np.stack([np.bincount(target, weighted[face_b[keep], k], minlength=len(order)) for k in range(3)], -1)
    summed /= np.maximum(np.linalg.norm(summed, axis=1, keepdims=True), 1e-12)
    return summed.reshape(-1, 3, 3).astype(np.float32)
