"""Parameters of the two-tray Ember build plate, and their validation.

All lengths are millimetres, angles degrees, masses kilograms, forces newtons.
The plate's rotation axis is Z through the origin; its underside (the hub face)
is z = 0 and its top face (the tray seats) is z = ``thickness``.
Tray 0 sits on the window at ``window_axis_deg``, tray 1 on the window 180° away.

Interface defaults were measured on the LayerCode authors' plate
(shared/data/ember/DualResinTrayEmberPlate.stl); see docs/hardware.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from layercode.errors import LayerCodeError


@dataclass(frozen=True)
class PlateParams:
    # outline and stock
    diameter: float = 262.0
    thickness: float = 5.0
    # hub interface (measured on the reference plate)
    bore_diameter: float = 83.0
    bolt_circle_diameter: float = 90.0
    bolt_count: int = 6
    bolt_hole_diameter: float = 3.5
    bolt_angle_deg: float = 0.0
    # tray windows, 180° apart (measured on the reference plate)
    window_radius: float = 88.16
    window_width: float = 83.8  # tangential
    window_length: float = 63.25  # radial
    window_corner_radius: float = 2.5
    window_axis_deg: float = 90.0
    # tray locating slots: two per tray, one each side of its window, for the tray's tabs
    slot_width: float = 5.0
    slot_length: float = 38.0
    slot_gap: float = 5.6  # web between window edge and slot
    # keep-out notches (the reference plate leaves these two regions free)
    notches: bool = True
    notch_half_width: float = 57.5  # notch edge's distance from the window axis
    notch_offset: float = 10.0  # notch edge's distance from the line across the windows
    notch_corner_radius: float = 8.0
    # home flag pockets on the underside: counts per tray tell the trays apart
    flag_counts: tuple[int, int] = (1, 2)
    flag_radius: float = 125.5
    flag_length: float = 6.0  # tangential
    flag_width: float = 3.2  # radial
    flag_depth: float = 2.0
    flag_pitch: float = 9.0
    # machining
    material: str = "aluminium 6061-T6"
    tool_diameter: float = 3.0  # smallest end mill
    rough_tool_diameter: float = 6.0
    min_wall: float = 1.5
    stock_margin: float = 5.0  # per side, for work holding
    # load case (two full trays) and limits
    process_force_n: float = 10.0  # platform press / separation force on the working tray
    deflection_limit: float = 0.025  # one 25 µm layer
    hub_clamp_radius: float | None = None  # None: the bolt circle radius

    @property
    def radius(self) -> float:
        return self.diameter / 2

    @property
    def tool_radius(self) -> float:
        return self.tool_diameter / 2

    @property
    def clamp_radius(self) -> float:
        return self.hub_clamp_radius if self.hub_clamp_radius is not None else self.bolt_circle_diameter / 2

    @property
    def window_inner(self) -> float:
        return self.window_radius - self.window_length / 2

    @property
    def window_outer(self) -> float:
        return self.window_radius + self.window_length / 2

    @property
    def slot_offset(self) -> float:
        """Tangential distance of a slot's centre line from its window's axis."""
        return self.window_width / 2 + self.slot_gap + self.slot_width / 2

    def tray_angle(self, tray: int) -> float:
        return self.window_axis_deg + 180.0 * tray

    def replace(self, **changes) -> "PlateParams":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class TrayParams:
    """The resin trays' interface: footprint on the plate, tabs into the slots, cavity."""

    margin_inner: float = 4.0  # footprint beyond the window's inner edge
    margin_outer: float = 2.0  # footprint beyond the window's outer edge
    half_width: float = 55.0  # tangential, covers the locating slots
    corner_radius: float = 12.0
    base_thickness: float = 3.0
    wall_thickness: float = 3.0
    wall_height: float = 20.0
    tab_clearance: float = 0.1  # per side across the slot
    tab_end_clearance: float = 0.5  # per end along the slot
    tab_depth: float = 3.0  # into the slot, below the seat
    resin_fill_depth: float = 12.0
    resin_density: float = 1.10e-6  # kg/mm³
    empty_mass: float = 0.15  # kg, tray with film and frame


@dataclass(frozen=True)
class HubParams:
    """Envelope of the Ember's hub: what the plate and trays must clear."""

    boss_clearance: float = 0.25  # radial, boss in the bore
    boss_height: float = 8.0  # above the plate's top face
    flange_thickness: float = 5.0  # below the plate's underside
    screw_head_diameter: float = 5.5  # M3 socket head
    screw_head_height: float = 3.0


MATERIALS = {
    # name: (Young's modulus MPa, density kg/mm³)
    "aluminium 6061-T6": (68_900.0, 2.70e-6),
    "aluminium 5083 cast plate": (70_300.0, 2.66e-6),
    "ABS": (2_200.0, 1.05e-6),
    "PMMA": (3_200.0, 1.19e-6),
}


def material_properties(name: str) -> tuple[float, float]:
    """Young's modulus (MPa) and density (kg/mm³) of a material name."""
    if name not in MATERIALS:
        raise LayerCodeError(f"unknown plate material {name!r}", f"choose one of: {', '.join(MATERIALS)}")
    return MATERIALS[name]


def _refuse(message: str, hint: str) -> None:
    raise LayerCodeError(message, hint)


def validate(p: PlateParams) -> PlateParams:
    """Check that the features fit the plate and the tools; return ``p`` or raise LayerCodeError."""
    material_properties(p.material)
    for name in ("diameter", "thickness", "bore_diameter", "bolt_circle_diameter", "bolt_hole_diameter",
                 "window_radius", "window_width", "window_length", "window_corner_radius", "slot_width",
                 "slot_length", "slot_gap", "flag_length", "flag_width", "flag_depth", "tool_diameter",
                 "min_wall", "deflection_limit"):
        if not getattr(p, name) > 0:
            _refuse(f"plate parameter {name} must be positive, got {getattr(p, name)}", "give a positive length in mm")
    if p.bolt_count < 3:
        _refuse(f"bolt_count {p.bolt_count} is too few to clamp the plate", "use at least 3 bolts")
    r_tool = p.tool_radius
    for name, radius in (("window_corner_radius", p.window_corner_radius), ("slot_width / 2", p.slot_width / 2),
                         ("flag_width / 2", p.flag_width / 2), ("notch_corner_radius", p.notch_corner_radius)):
        if radius < r_tool - 1e-9:
            _refuse(f"inside corner radius {name} = {radius:g} mm is smaller than the tool radius {r_tool:g} mm",
                    "raise the radius or choose a smaller tool_diameter")
    if 2 * p.window_corner_radius > min(p.window_width, p.window_length):
        _refuse("window_corner_radius is larger than half the window", "reduce the corner radius")
    if p.flag_depth > p.thickness - p.min_wall:
        _refuse(f"flag pockets {p.flag_depth:g} mm deep leave less than min_wall under them",
                f"keep flag_depth <= thickness - min_wall = {p.thickness - p.min_wall:g} mm")
    gap = p.window_inner - p.bore_diameter / 2
    if gap < p.min_wall:
        _refuse(f"the windows overlap the centre bore (web {gap:.2f} mm < min_wall {p.min_wall:g} mm)",
                "move the windows out (window_radius), shorten them (window_length) or shrink the bore")
    web = p.bolt_circle_diameter / 2 - p.bolt_hole_diameter / 2 - p.bore_diameter / 2
    if web < p.min_wall:
        _refuse(f"bolt holes break into the bore (web {web:.2f} mm < min_wall {p.min_wall:g} mm)",
                "enlarge the bolt circle or shrink the bore")
    if p.bolt_circle_diameter / 2 + p.bolt_hole_diameter / 2 + p.min_wall > p.window_inner:
        _refuse("bolt holes run into the windows", "move the windows out or reduce the bolt circle")
    corner = p.window_width / 2 - p.window_corner_radius, p.window_outer - p.window_corner_radius
    reach = math.hypot(*corner) + p.window_corner_radius
    if reach > p.radius - p.min_wall:
        _refuse(f"the windows run into the rim (corner at r = {reach:.2f} mm, rim at {p.radius:g} mm)",
                "enlarge the plate, move the windows in or make them smaller")
    slot_outer = p.slot_offset + p.slot_width / 2
    slot_end = math.hypot(slot_outer, p.window_radius + p.slot_length / 2)
    if slot_end > p.radius - p.min_wall:
        _refuse("the locating slots run into the rim", "shorten the slots (slot_length) or enlarge the plate")
    if p.window_radius - p.slot_length / 2 < p.bore_diameter / 2 + p.min_wall:
        _refuse("the locating slots reach the centre bore", "shorten slot_length")
    if p.notches:
        if slot_outer + p.min_wall > p.notch_half_width:
            _refuse(f"window and slots ({slot_outer:.2f} mm from the axis) reach the keep-out notch at "
                    f"{p.notch_half_width:g} mm", "make the window narrower, or set notches=False if your Ember has room")
        if p.notch_offset < 0 or math.hypot(p.notch_half_width, p.notch_offset) < p.bore_diameter / 2 + p.min_wall:
            _refuse("the keep-out notches reach the bore", "increase notch_offset / notch_half_width")
    if len(p.flag_counts) != 2 or min(p.flag_counts) < 0:
        _refuse(f"flag_counts must give two counts (tray 0, tray 1), got {p.flag_counts}", "e.g. (1, 2)")
    flag_in = p.flag_radius - p.flag_width / 2
    flag_out = math.hypot(p.flag_radius + p.flag_width / 2, (max(p.flag_counts) - 1) * p.flag_pitch / 2 + p.flag_length / 2)
    if flag_in - p.window_outer < p.min_wall or flag_out > p.radius - p.min_wall:
        _refuse("the home flag pockets do not fit between the window and the rim",
                "adjust flag_radius or flag_width, or move the windows in")
    if max(p.flag_counts) > 1 and p.flag_pitch - p.flag_length < p.min_wall:
        _refuse("the home flag pockets overlap each other", "increase flag_pitch")
    return p
