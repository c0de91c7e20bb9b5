"""The two resin trays' interface to the plate: footprint on the seat, tabs in the locating slots.

Enough of a tray to check the fit (tabs vs slots, footprint vs rim, hub clearance) and to
load the plate (tray plus resin mass); not the tray's own manufacturing model.
"""

from __future__ import annotations

import math

import cadquery as cq

from hardware_cad.params import PlateParams, TrayParams
from hardware_cad.plate import local_to_xy, prism, rounded_rect, slot


def footprint_span(p: PlateParams, tp: TrayParams) -> tuple[float, float]:
    """Radial extent (inner, outer) of a tray's footprint, mm from the axis."""
    return p.window_inner - tp.margin_inner, p.window_outer + tp.margin_outer


def footprint(p: PlateParams, tp: TrayParams, tray: int, inset: float = 0.0) -> cq.Face:
    u0, u1 = footprint_span(p, tp)
    centre = local_to_xy(p, tray, (u0 + u1) / 2, 0.0)
    return rounded_rect(centre, u1 - u0 - 2 * inset, 2 * (tp.half_width - inset), p.tray_angle(tray),
                        max(tp.corner_radius - inset, 0.5))


def footprint_reach(p: PlateParams, tp: TrayParams) -> float:
    """Largest distance of a tray's footprint from the axis, mm."""
    _, u1 = footprint_span(p, tp)
    r = tp.corner_radius
    return math.hypot(u1 - r, tp.half_width - r) + r


def make_tray(p: PlateParams, tp: TrayParams, tray: int) -> cq.Solid:
    """Tray ``tray`` seated on the plate: body from the seat (z = thickness) up, tabs down into the slots."""
    t = p.thickness
    height = tp.base_thickness + tp.wall_height
    body = prism(footprint(p, tp, tray), t, t + height)
    cavity = prism(footprint(p, tp, tray, inset=tp.wall_thickness), t + tp.base_thickness, t + height + 1)
    tabs = []
    for side in (-1, 1):
        centre = local_to_xy(p, tray, p.window_radius, side * p.slot_offset)
        face = slot(centre, p.slot_length - 2 * tp.tab_end_clearance, p.slot_width - 2 * tp.tab_clearance,
                    p.tray_angle(tray))
        tabs.append(prism(face, t - tp.tab_depth, t))
    solid = body.cut(cavity).fuse(*tabs).clean()
    return solid.Solids()[0]


def resin_volume(p: PlateParams, tp: TrayParams) -> float:
    """Resin in one full tray, mm³."""
    return footprint(p, tp, 0, inset=tp.wall_thickness).Area() * tp.resin_fill_depth


def loaded_tray_mass(p: PlateParams, tp: TrayParams) -> float:
    """Mass of one tray filled to ``resin_fill_depth``, kg."""
    return tp.empty_mass + resin_volume(p, tp) * tp.resin_density
