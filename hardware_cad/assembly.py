"""The plate, both trays and the hub envelope, placed together."""

from __future__ import annotations

import math

import cadquery as cq

from hardware_cad.params import HubParams, PlateParams, TrayParams
from hardware_cad.plate import make_plate
from hardware_cad.trays import make_tray


def make_hub_envelope(p: PlateParams, hp: HubParams) -> cq.Solid:
    """Space the Ember's hub takes: boss through the bore, flange under the plate, screw heads on top."""
    t = p.thickness
    axis = cq.Vector(0, 0, 1)
    boss_r = p.bore_diameter / 2 - hp.boss_clearance
    boss = cq.Solid.makeCylinder(boss_r, hp.flange_thickness + t + hp.boss_height, cq.Vector(0, 0, -hp.flange_thickness), axis)
    flange = cq.Solid.makeCylinder(p.clamp_radius + hp.screw_head_diameter, hp.flange_thickness,
                                   cq.Vector(0, 0, -hp.flange_thickness), axis)
    heads = []
    for i in range(p.bolt_count):
        a = math.radians(p.bolt_angle_deg + 360.0 * i / p.bolt_count)
        r = p.bolt_circle_diameter / 2
        heads.append(cq.Solid.makeCylinder(hp.screw_head_diameter / 2, hp.screw_head_height,
                                           cq.Vector(r * math.cos(a), r * math.sin(a), t), axis))
    return boss.fuse(flange, *heads).clean()


def make_parts(p: PlateParams, tp: TrayParams = TrayParams(), hp: HubParams = HubParams(), plate=None) -> dict:
    """Named solids of the assembly: plate, tray0, tray1, hub."""
    return {
        "plate": plate if plate is not None else make_plate(p),
        "tray0": make_tray(p, tp, 0),
        "tray1": make_tray(p, tp, 1),
        "hub": make_hub_envelope(p, hp),
    }


def make_assembly(parts: dict) -> cq.Assembly:
    colours = {"plate": "gray", "tray0": "white", "tray1": "black", "hub": "orange"}
    assembly = cq.Assembly(name="ember_two_tray")
    for name, solid in parts.items():
        assembly.add(solid, name=name, color=cq.Color(colours.get(name, "gray")))
    return assembly
