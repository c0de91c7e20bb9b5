"""The G-code that moves the printer from one slice's state to another's (standard library only).

At a switch the nozzle leaves slice A right after A's last extrusion and must arrive in exactly
the state slice B expects at the start of its next layer: retract (unless already), re-sync the E
register with ``G92``, lift Z, travel, restore B's retraction level, fan, temperatures, sticky
M-codes and modal feedrate. Nothing is extruded on the way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from layercode.gcode.state import State, fmt

TAG = " ; LayerCode switch"


@dataclass
class SwitchSettings:
    """Retraction and travel used at switches (learned from the slices); feeds in mm/min."""

    firmware: bool = False
    retract_length: float = 0.0
    retract_feed: float = 1500.0
    prime_feed: float = 1500.0
    travel_feed: float = 3000.0
    z_feed: float = 600.0
    hop: float = 0.0          # Z-hop over the travel (mm), when the slices hop


def switch_lines(a: State, b: State, s: SwitchSettings, keep_higher_z: bool = False) -> tuple[list, float]:
    """Lines taking the printer from state ``a`` to state ``b``, and their duration in seconds.

    With ``s.hop`` the travel runs that much above the higher of both heights (as the slices'
    own Z-hops do). ``keep_higher_z``: when B starts below A's Z (PrusaSlicer layers open with their own Z move),
    stay at A's Z instead of moving down; B's next layer lifts to its height itself.
    """
    out = []
    seconds = 0.0
    rho, fw, e = a.retracted, a.fw_retracted, a.e
    if s.firmware:
        if not fw:
            out.append("G10" + TAG + ": retract\n")
            fw = True
    elif s.retract_length > 0 and rho < s.retract_length - 1e-9:
        d = s.retract_length - rho
        if a.absolute_e:
            e -= d
            out.append(f"G1 F{fmt(s.retract_feed, 1)} E{fmt(e)}{TAG}: retract\n")
        else:
            out.append(f"G1 F{fmt(s.retract_feed, 1)} E{fmt(-d)}{TAG}: retract\n")
        seconds += d * 60.0 / s.retract_feed
        rho = s.retract_length
    z = a.z
    target = b.z if (b.z > z or not keep_higher_z) else z
    travel = b.x != a.x or b.y != a.y
    if s.hop > 0 and travel:
        lift = max(z, target) + s.hop
        out.append(f"G0 F{fmt(s.z_feed, 1)} Z{fmt(lift, 3)}\n")
        seconds += (lift - z) * 60.0 / s.z_feed
        z = lift
    elif target > z + 1e-9 or target < z - 1e-9:
        out.append(f"G0 F{fmt(s.z_feed, 1)} Z{fmt(target, 3)}\n")
        seconds += abs(target - z) * 60.0 / s.z_feed
        z = target
    if travel:
        out.append(f"G0 F{fmt(s.travel_feed, 1)} X{fmt(b.x, 3)} Y{fmt(b.y, 3)}\n")
        seconds += math.hypot(b.x - a.x, b.y - a.y) * 60.0 / s.travel_feed
    if abs(z - target) > 1e-9:
        out.append(f"G0 F{fmt(s.z_feed, 1)} Z{fmt(target, 3)}\n")
        seconds += abs(z - target) * 60.0 / s.z_feed
    if a.absolute_e != b.absolute_e:
        out.append("M82\n" if b.absolute_e else "M83\n")
    if b.absolute_e:
        out.append(f"G92 E{fmt(b.e + b.retracted - rho)}\n")
        if abs(rho - b.retracted) > 1e-9:
            out.append(f"G1 F{fmt(s.prime_feed, 1)} E{fmt(b.e)}{TAG}: prime\n")
    elif abs(rho - b.retracted) > 1e-9:
        out.append(f"G1 F{fmt(s.prime_feed, 1)} E{fmt(rho - b.retracted)}{TAG}: prime\n")
    seconds += abs(rho - b.retracted) * 60.0 / s.prime_feed
    if fw and not b.fw_retracted:
        out.append("G11" + TAG + ": prime\n")
    elif not fw and b.fw_retracted:
        out.append("G10\n")
    if b.fan != a.fan:
        out.append(f"M106 S{fmt(b.fan, 1)}\n" if b.fan > 0 else "M107\n")
    if b.hotend is not None and b.hotend != a.hotend:
        out.append(f"M104 S{fmt(b.hotend, 1)}\n")
    if b.bed is not None and b.bed != a.bed:
        out.append(f"M140 S{fmt(b.bed, 1)}\n")
    for code, line in b.sticky.items():
        if a.sticky.get(code) != line:
            out.append(line + "\n")
    if b.f > 0:
        out.append(f"G1 F{fmt(b.f, 1)}\n")
    return out, seconds
