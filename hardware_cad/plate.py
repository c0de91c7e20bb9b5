"""The plate: 2-D milling operations derived from the parameters, and the solid cut from them.

The same profiles feed the solid and the DXF, so the drawing, the CAM layers and the
checked solid cannot disagree. Both tray seats are the plate's single top face
(z = thickness), so they are coplanar by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cadquery as cq

from hardware_cad.params import PlateParams, validate
from layercode.errors import LayerCodeError


@dataclass(frozen=True)
class Operation:
    """One machining operation: its DXF layer and the profiles it cuts (top view, z = 0)."""

    layer: str
    kind: str  # "drill", "through", "pocket" or "outline"
    side: str  # "top" or "bottom" (the face the tool enters from)
    depth: float  # mm of material removed
    tool_diameter: float
    faces: tuple
    description: str


def local_to_xy(p: PlateParams, tray: int, u: float, v: float) -> tuple[float, float]:
    """Point at radial distance ``u`` and tangential offset ``v`` (counter-clockwise) of tray ``tray``'s axis."""
    a = math.radians(p.tray_angle(tray))
    return u * math.cos(a) - v * math.sin(a), u * math.sin(a) + v * math.cos(a)


def _face(sketch: cq.Sketch) -> cq.Face:
    faces = sketch._faces.Faces()
    assert len(faces) == 1, "a profile must be one face"
    return faces[0]


def rounded_rect(center, radial: float, tangential: float, angle: float, corner: float) -> cq.Face:
    """Rectangle ``radial`` × ``tangential`` at ``center``, its radial side along ``angle`` degrees."""
    return _face(cq.Sketch().push([center]).rect(radial, tangential, angle=angle).reset().vertices().fillet(corner))


def slot(center, length: float, width: float, angle: float) -> cq.Face:
    """Slot of overall ``length`` and ``width`` (full round ends) along ``angle`` degrees."""
    return _face(cq.Sketch().push([center]).slot(length - width, width, angle=angle))


def circle(center, diameter: float) -> cq.Face:
    return cq.Face.makeFromWires(cq.Wire.makeCircle(diameter / 2, cq.Vector(*center, 0), cq.Vector(0, 0, 1)))


def outline_face(p: PlateParams) -> cq.Face:
    """The plate's outside profile: a disk less the two keep-out notches, all corners rounded."""
    sketch = cq.Sketch().circle(p.radius)
    if p.notches:
        big = 2 * p.diameter
        centres = [local_to_xy(p, k, p.notch_offset + big / 2, p.notch_half_width + big / 2) for k in (0, 1)]
        sketch = sketch.push(centres).rect(big, big, mode="s").reset().vertices().fillet(p.notch_corner_radius)
    return _face(sketch)


def operations(p: PlateParams) -> list[Operation]:
    """The machining operations in shop order (underside first, then the top setup)."""
    validate(p)
    flags = []
    for k, count in enumerate(p.flag_counts):
        for i in range(count):
            v = (i - (count - 1) / 2) * p.flag_pitch
            flags.append(slot(local_to_xy(p, k, p.flag_radius, v), p.flag_length, p.flag_width, p.tray_angle(k) + 90))
    bolts = []
    for i in range(p.bolt_count):
        a = math.radians(p.bolt_angle_deg + 360.0 * i / p.bolt_count)
        r = p.bolt_circle_diameter / 2
        bolts.append(circle((r * math.cos(a), r * math.sin(a)), p.bolt_hole_diameter))
    through = [circle((0.0, 0.0), p.bore_diameter)]
    for k in (0, 1):
        a = p.tray_angle(k)
        through.append(rounded_rect(local_to_xy(p, k, p.window_radius, 0.0), p.window_length, p.window_width, a,
                                    p.window_corner_radius))
        for side in (-1, 1):
            through.append(slot(local_to_xy(p, k, p.window_radius, side * p.slot_offset), p.slot_length, p.slot_width, a))
    ops = [
        Operation(f"DRILL_{p.bolt_hole_diameter:.1f}MM", "drill", "top", p.thickness, p.bolt_hole_diameter,
                  tuple(bolts), f"{p.bolt_count}x hub bolt holes, drill through"),
        Operation("THROUGH_CUT", "through", "top", p.thickness, p.tool_diameter, tuple(through),
                  "centre bore, two tray windows, four tray locating slots: inside contours, through"),
        Operation("OUTLINE", "outline", "top", p.thickness, p.rough_tool_diameter, (outline_face(p),),
                  "outside contour with holding tabs, through"),
    ]
    if flags:
        ops.insert(0, Operation(f"POCKET_{p.flag_depth:.1f}MM_BOTTOM", "pocket", "bottom", p.flag_depth,
                                p.tool_diameter, tuple(flags), "home flag pockets on the underside"))
    return ops


def prism(face: cq.Face, z0: float, z1: float) -> cq.Solid:
    """``face`` (in the XY plane) extruded from height ``z0`` to ``z1``."""
    return cq.Solid.extrudeLinear(face.translate(cq.Vector(0, 0, z0)), cq.Vector(0, 0, z1 - z0))


def make_plate(p: PlateParams) -> cq.Solid:
    """The plate solid (one body), underside at z = 0, rotation axis on Z."""
    ops = operations(p)
    t = p.thickness
    body = None
    cutters = []
    for op in ops:
        if op.kind == "outline":
            body = prism(op.faces[0], 0.0, t)
            continue
        z0, z1 = (-1.0, t + 1.0) if op.kind in ("drill", "through") else (
            (t - op.depth, t + 1.0) if op.side == "top" else (-1.0, op.depth))
        cutters.extend(prism(f, z0, z1) for f in op.faces)
    result = body.cut(*cutters).clean()
    solids = result.Solids()
    if len(solids) != 1:
        raise LayerCodeError(f"the plate fell apart into {len(solids)} bodies",
                             "features cut the plate in two: check window, slot and notch sizes")
    return solids[0]


def seat_points(p: PlateParams, tray: int) -> list[tuple[float, float]]:
    """Points on tray ``tray``'s seat (top face, under the tray's footprint, outside the window)."""
    u_in, u_out = p.window_inner - 1.5, p.window_outer + 1.0
    v = p.window_width / 2 + p.slot_gap / 2
    return [local_to_xy(p, tray, u, s * v) for u in (u_in, p.window_radius, u_out) for s in (-1, 1)]
