"""Plate bending under two full trays: a stepped cantilever beam-strip estimate.

Model (Euler–Bernoulli, unit-load method): each tray's half of the plate is a cantilever
strip along the tray's axis, clamped at the hub (``clamp_radius``) and free at the rim.
The strip is ``2 * notch_half_width`` wide (narrower where the rim cuts it), less the window
and the two locating slots where they cut it; material outside that strip (the lobes) is
ignored, so the estimate is conservative (it over-predicts deflection). Loads: the loaded tray's
weight plus, on the working tray, ``process_force_n``, both as a point load at the window
centre; the strip's own weight as a distributed load.

Units: mm, N, MPa (N/mm²), kg.
"""

from __future__ import annotations

import numpy as np

from hardware_cad.params import PlateParams, TrayParams, material_properties
from hardware_cad.trays import loaded_tray_mass

GRAVITY = 9.81  # m/s², newtons per kilogram


def strip_width(p: PlateParams, r: np.ndarray) -> np.ndarray:
    """Width (mm) of the load-carrying strip at radius ``r`` along a tray's axis.

    Slots count over their whole length (their round ends as if square); the shallow
    flag pockets beyond the window are ignored.
    """
    b = np.minimum(2 * p.notch_half_width, 2 * np.sqrt(np.clip(p.radius ** 2 - r ** 2, 0.0, None)))
    in_window = (r > p.window_inner) & (r < p.window_outer)
    b[in_window] -= p.window_width
    in_slots = np.abs(r - p.window_radius) < p.slot_length / 2
    b[in_slots] -= 2 * p.slot_width
    return b


def strip_deflection(r: np.ndarray, width: np.ndarray, thickness: float, e_mod: float, density: float,
                     load_at: float, point_load: float) -> float:
    """Deflection (mm) at ``load_at`` of a cantilever strip clamped at ``r[0]``, free at ``r[-1]``.

    ``width`` (mm) is given at each radius ``r`` (mm); loads are ``point_load`` N at ``load_at``
    and the strip's own weight (``density`` kg/mm³). Unit-load method: δ = ∫ M m / (E I) dr.
    """
    inertia = width * thickness ** 3 / 12
    w = density * GRAVITY * width * thickness  # N/mm
    dr = np.diff(r)
    seg_w = 0.5 * (w[1:] + w[:-1]) * dr
    seg_x = 0.5 * (r[1:] + r[:-1])
    tail_force = np.concatenate([np.cumsum(seg_w[::-1])[::-1], [0.0]])
    tail_moment = np.concatenate([np.cumsum((seg_w * seg_x)[::-1])[::-1], [0.0]])
    lever = np.clip(load_at - r, 0.0, None)
    moment = tail_moment - r * tail_force + point_load * lever
    integrand = np.divide(moment * lever, e_mod * inertia, out=np.zeros_like(r), where=inertia > 0)
    return float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * dr))


def tip_deflection(p: PlateParams, point_load: float, samples: int = 4001) -> float:
    """Downward deflection (mm) at the window centre under ``point_load`` N there plus the plate's own weight."""
    e_mod, density = material_properties(p.material)
    r = np.linspace(p.clamp_radius, p.radius, samples)
    return strip_deflection(r, strip_width(p, r), p.thickness, e_mod, density, p.window_radius, point_load)


def bending_report(p: PlateParams, tp: TrayParams = TrayParams(), plate_volume: float | None = None) -> dict:
    """Deflection at both window centres with two full trays, tray 0 working; mass if the volume is given."""
    _, density = material_properties(p.material)
    tray_weight = loaded_tray_mass(p, tp) * GRAVITY
    working = tip_deflection(p, tray_weight + p.process_force_n)
    idle = tip_deflection(p, tray_weight)
    report = {
        "model": "stepped cantilever beam strip (Euler-Bernoulli, unit-load method), lobes ignored",
        "material": p.material,
        "loaded_tray_mass_kg": loaded_tray_mass(p, tp),
        "process_force_n": p.process_force_n,
        "deflection_tray0_mm": working,
        "deflection_tray1_mm": idle,
        "seat_height_difference_mm": working - idle,
        "deflection_limit_mm": p.deflection_limit,
        "within_limit": bool(max(working, idle) <= p.deflection_limit),
    }
    if plate_volume is not None:
        report["plate_mass_kg"] = plate_volume * density
    return report
