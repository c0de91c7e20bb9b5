"""Analyses of a plate: solid validity, interface dimensions, inside corners, walls, interference.

Each function measures the geometry it is given (a CadQuery shape or a trimesh mesh);
none of them reads the parameters the geometry was built from, so they can catch a
model that does not match its parameters. Lengths in mm, volumes in mm³.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

VERTICAL = 0.9999  # |cos| above which a direction counts as parallel to Z


def mesh_of(shape, tolerance: float = 0.01, angular: float = 0.1):
    """Triangulate a CadQuery shape into a trimesh mesh (mm)."""
    import trimesh

    vertices, triangles = shape.tessellate(tolerance, angular)
    return trimesh.Trimesh(np.array([v.toTuple() for v in vertices]), np.array(triangles), process=True)


def solid_summary(shape) -> dict:
    """Validity, number of bodies, watertightness of its mesh, volume."""
    mesh = mesh_of(shape)
    return {"valid": bool(shape.isValid()), "bodies": len(shape.Solids()), "watertight": bool(mesh.is_watertight),
            "volume": float(shape.Volume()), "mesh_volume": float(mesh.volume)}


def _section_rings(mesh, z: float):
    """Boundary rings (shapely LinearRings) of the mesh's section at height ``z``."""
    section = mesh.section(plane_origin=[0, 0, z], plane_normal=[0, 0, 1])
    if section is None:
        return []
    path = section.to_2D(to_2D=np.eye(4))
    path = path[0] if isinstance(path, tuple) else path
    rings = []
    for poly in path.polygons_full:
        rings.append(poly.exterior)
        rings.extend(poly.interiors)
    return rings


def _fit_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle (cx, cy, r) through 2-D points."""
    a = np.column_stack([2 * points[:, 0], 2 * points[:, 1], np.ones(len(points))])
    b = (points ** 2).sum(axis=1)
    cx, cy, c = np.linalg.lstsq(a, b, rcond=None)[0]
    return float(cx), float(cy), float(math.sqrt(c + cx * cx + cy * cy))


def measure_interface(mesh, z: float | None = None) -> dict:
    """Measure bore, bolt circle and tray windows on a plate mesh whose axis is Z.

    Sections the mesh at mid-thickness (or ``z``). The bore is the boundary nearest the axis
    (fitted circle); bolt holes are small round holes within 60 mm; windows are holes larger
    than 1000 mm², sized along their radial and tangential directions.
    """
    from shapely.geometry import Polygon

    z = float(mesh.bounds[:, 2].mean()) if z is None else z
    rings = _section_rings(mesh, z)
    points = np.vstack([np.asarray(r.coords)[:, :2] for r in rings])
    radius = np.hypot(points[:, 0], points[:, 1])
    near = points[radius < radius.min() + 0.3]
    bore = _fit_circle(near)
    bolts, windows = [], []
    for ring in rings:
        poly = Polygon(ring)
        c = poly.centroid
        rc = math.hypot(c.x, c.y)
        xmin, ymin, xmax, ymax = poly.bounds
        round_ = abs(poly.area - math.pi * ((xmax - xmin) / 2) ** 2) < 0.05 * poly.area
        if poly.area < 100 and round_ and rc < 60 and rc > 1:
            bolts.append((rc, 2 * math.sqrt(poly.area / math.pi), math.degrees(math.atan2(c.y, c.x))))
        elif 1000 < poly.area < 20000 and rc > 10:
            a = math.atan2(c.y, c.x)
            xy = np.asarray(ring.coords)[:, :2]
            u = xy @ np.array([math.cos(a), math.sin(a)])
            v = xy @ np.array([-math.sin(a), math.cos(a)])
            windows.append({"centre_radius": rc, "angle_deg": math.degrees(a), "length": float(np.ptp(u)),
                            "width": float(np.ptp(v)), "area": poly.area})
    windows.sort(key=lambda w: w["angle_deg"])
    return {
        "bore_diameter": 2 * bore[2], "bore_centre": (bore[0], bore[1]),
        "bolt_count": len(bolts),
        "bolt_circle_diameter": 2 * float(np.mean([b[0] for b in bolts])) if bolts else float("nan"),
        "bolt_hole_diameter": float(np.mean([b[1] for b in bolts])) if bolts else float("nan"),
        "windows": windows,
    }


def _point_and_normal(face):
    point = face.positionAt(0.5, 0.5)
    return point, face.normalAt(point)


def inside_corners(shape) -> list[dict]:
    """Concave vertical features a milling tool must form: their radius (0 = sharp) and where.

    Cylindrical faces with a vertical axis whose normal points at the axis are inside
    radii (or holes); vertical straight edges where two faces meet concavely are sharp
    inside corners.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    found = []
    for face in shape.Faces():
        if face.geomType() != "CYLINDER":
            continue
        cyl = BRepAdaptor_Surface(face.wrapped).Cylinder()
        d = cyl.Axis().Direction()
        if abs(d.Z()) < VERTICAL:
            continue
        loc = cyl.Location()
        point, normal = _point_and_normal(face)
        to_axis = np.array([loc.X() - point.x, loc.Y() - point.y])
        if float(to_axis @ np.array([normal.x, normal.y])) > 0:
            edges = [e for e in face.Edges() if e.geomType() == "CIRCLE"]
            full = any(abs(e.radius() * 2 * math.pi - e.Length()) < 1e-6 for e in edges)
            found.append({"radius": cyl.Radius(), "full_circle": full, "at": (loc.X(), loc.Y())})
    for edge in shape.Edges():
        if edge.geomType() != "LINE":
            continue
        direction = (edge.endPoint() - edge.startPoint()).normalized()
        if abs(direction.z) < VERTICAL:
            continue
        faces = edge.ancestors(shape, "Face").Faces()
        if len(faces) != 2 or faces[0].isSame(faces[1]):
            continue
        mid = edge.Center()
        n1 = faces[0].normalAt(mid)
        n2 = faces[1].normalAt(mid)
        if abs(n1.dot(n2)) > 0.999:
            continue
        into2 = faces[1].Center() - mid
        into2 = np.array([into2.x, into2.y])
        if float(into2 @ np.array([n1.x, n1.y])) > 1e-6:
            found.append({"radius": 0.0, "full_circle": False, "at": (mid.x, mid.y)})
    return found


def corner_violations(shape, tool_radius: float, drill_diameters=()) -> list[dict]:
    """Inside corners smaller than the tool radius (full round holes of a drill size excepted)."""
    bad = []
    for corner in inside_corners(shape):
        drilled = corner["full_circle"] and any(abs(2 * corner["radius"] - d) < 1e-6 for d in drill_diameters)
        if corner["radius"] < tool_radius - 1e-6 and not drilled:
            bad.append(corner)
    return bad


def min_wall(mesh, levels) -> dict:
    """Smallest distance between any two boundaries of the mesh's sections at the given heights."""
    best = {"wall": math.inf, "z": None, "between": None}
    for z in levels:
        rings = _section_rings(mesh, z)
        for a, b in itertools.combinations(rings, 2):
            d = a.distance(b)
            if d < best["wall"]:
                pa = a.centroid
                pb = b.centroid
                best = {"wall": d, "z": z, "between": ((pa.x, pa.y), (pb.x, pb.y))}
    return best


def interference(parts: dict) -> dict:
    """Volume shared by each pair of named solids, mm³ (0 = no interference)."""
    shared = {}
    for (na, a), (nb, b) in itertools.combinations(parts.items(), 2):
        common = a.intersect(b)
        shared[f"{na}/{nb}"] = float(common.Volume()) if common.Solids() else 0.0
    return shared


def seat_heights(shape, points, probe: float = 1.0) -> list[float]:
    """Height of the top surface at each (x, y) point, found by casting a ray down onto the solid."""
    import cadquery as cq

    heights = []
    zmax = shape.BoundingBox().zmax + probe
    for x, y in points:
        line = cq.Edge.makeLine(cq.Vector(x, y, zmax), cq.Vector(x, y, -1e3))
        hits = shape.intersect(line).Vertices()
        heights.append(max(v.Z for v in hits) if hits else math.nan)
    return heights
