"""Dimensioned top-view drawing of the plate with a setup sheet, as one A3 SVG (mm)."""

from __future__ import annotations

import math
from xml.sax.saxutils import escape

import numpy as np

from hardware_cad.plate import local_to_xy

SHEET = (420.0, 297.0)
SCALE = 0.85
CENTRE = (128.0, 150.0)
STYLE = {
    "drill": "stroke:#c00000", "through": "stroke:#0040c0", "outline": "stroke:#000000",
    "pocket": "stroke:#a000a0;stroke-dasharray:2,1",
}


def _xy(x: float, y: float) -> tuple[float, float]:
    return CENTRE[0] + SCALE * x, CENTRE[1] - SCALE * y


def _edge_points(edge) -> list[tuple[float, float]]:
    n = 2 if edge.geomType() == "LINE" else max(8, int(edge.Length() / 1.0))
    return [_xy(v.x, v.y) for v in edge.positions(np.linspace(0.0, 1.0, n).tolist())]


def _poly(points, style: str, width: float = 0.25) -> str:
    d = " ".join(f"{'M' if i == 0 else 'L'}{x:.3f},{y:.3f}" for i, (x, y) in enumerate(points))
    return f'<path d="{d}" style="fill:none;stroke-width:{width};{style}"/>'


def _text(x: float, y: float, text: str, size: float = 2.8, anchor: str = "start", rotate: float = 0.0,
          weight: str = "normal") -> str:
    transform = f' transform="rotate({rotate:.2f} {x:.3f} {y:.3f})"' if rotate else ""
    return (f'<text x="{x:.3f}" y="{y:.3f}" font-family="sans-serif" font-size="{size}" font-weight="{weight}" '
            f'text-anchor="{anchor}" xml:space="preserve"{transform}>{escape(text)}</text>')


def _leader(target, label_xy, text: str) -> str:
    """Arrow from a label (sheet mm, text to its right; ``|`` splits lines) to a model point."""
    tx, ty = _xy(*target)
    lx, ly = label_xy
    out = [f'<path d="M{lx:.3f},{ly:.3f} L{tx:.3f},{ty:.3f}" style="fill:none;stroke:#444;stroke-width:0.18" '
           f'marker-end="url(#arrow)"/>']
    for i, line in enumerate(text.split("|")):
        out.append(_text(lx + 1, ly - 0.8 + 3.4 * i, line))
    return "".join(out)


def _linear(a, b, offset: float, text: str) -> str:
    """Dimension between model points ``a`` and ``b``, its line ``offset`` sheet-mm to the left of a→b."""
    (ax, ay), (bx, by) = _xy(*a), _xy(*b)
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy)
    nx, ny = dy / length, -dx / length
    a2, b2 = (ax + nx * offset, ay + ny * offset), (bx + nx * offset, by + ny * offset)
    thin = "fill:none;stroke:#444;stroke-width:0.18"
    out = [f'<path d="M{ax:.3f},{ay:.3f} L{a2[0] + nx:.3f},{a2[1] + ny:.3f}" style="{thin}"/>',
           f'<path d="M{bx:.3f},{by:.3f} L{b2[0] + nx:.3f},{b2[1] + ny:.3f}" style="{thin}"/>',
           f'<path d="M{a2[0]:.3f},{a2[1]:.3f} L{b2[0]:.3f},{b2[1]:.3f}" style="{thin}" '
           f'marker-start="url(#arrow)" marker-end="url(#arrow)"/>']
    angle = math.degrees(math.atan2(dy, dx))
    if angle > 90 or angle < -90:
        angle += 180
    mx, my = (a2[0] + b2[0]) / 2 + nx * 1.2, (a2[1] + b2[1]) / 2 + ny * 1.2
    out.append(_text(mx, my, text, anchor="middle", rotate=angle))
    return "".join(out)


def _view(p, ops) -> list[str]:
    out = []
    for op in ops:
        for face in op.faces:
            for wire in [face.outerWire(), *face.innerWires()]:
                for edge in wire.Edges():
                    out.append(_poly(_edge_points(edge), STYLE[op.kind], 0.35 if op.kind == "outline" else 0.25))
    centre_line = "fill:none;stroke:#888;stroke-width:0.13;stroke-dasharray:6,1,1,1"
    r = p.bolt_circle_diameter / 2 * SCALE
    out.append(f'<circle cx="{CENTRE[0]}" cy="{CENTRE[1]}" r="{r:.3f}" style="{centre_line}"/>')
    for k in (0, 1):
        out.append(_poly([_xy(*local_to_xy(p, k, 0, 0)), _xy(*local_to_xy(p, k, p.radius + 4, 0))], "stroke:#888;stroke-dasharray:6,1,1,1", 0.13))
    out.append(_poly([_xy(-p.radius - 4, 0), _xy(p.radius + 4, 0)], "stroke:#888;stroke-dasharray:6,1,1,1", 0.13))
    return out


def _dimensions(p) -> list[str]:
    w2, u_in, u_out = p.window_width / 2, p.window_inner, p.window_outer
    out = [
        _leader((p.radius * math.cos(math.radians(40)), p.radius * math.sin(math.radians(40))), (222, 45),
                f"Ø{p.diameter:.1f} outside"),
        _leader((p.bore_diameter / 2 * math.cos(math.radians(200)), p.bore_diameter / 2 * math.sin(math.radians(200))),
                (CENTRE[0] - 18, CENTRE[1] + 14), f"Ø{p.bore_diameter:.2f} bore THRU"),
    ]
    a = math.radians(p.bolt_angle_deg + 360.0 / p.bolt_count)
    rb = p.bolt_circle_diameter / 2
    out.append(_leader((rb * math.cos(a), rb * math.sin(a)), (205, 105),
                       f"{p.bolt_count}× Ø{p.bolt_hole_diameter:.2f} THRU on Ø{p.bolt_circle_diameter:.2f} PCD"))
    c0 = local_to_xy(p, 1, u_out, -w2), local_to_xy(p, 1, u_out, w2)
    out.append(_linear(c0[1], c0[0], 10 + (p.radius - u_out) * SCALE, f"{p.window_width:.2f} window"))
    c1 = local_to_xy(p, 1, u_in, -w2), local_to_xy(p, 1, u_out, -w2)
    out.append(_linear(c1[1], c1[0], 20, f"{p.window_length:.2f} window"))
    out.append(_linear((0.0, 0.0), local_to_xy(p, 0, p.window_radius, 0), 12 + (p.notch_half_width * SCALE),
                       f"{p.window_radius:.2f} to window centre (both)"))
    out.append(_leader(local_to_xy(p, 0, u_out - p.window_corner_radius * 0.3, w2 - p.window_corner_radius * 0.3),
                       (205, 20), f"R{p.window_corner_radius:.1f} window corners, 4× each"))
    out.append(_leader(local_to_xy(p, 0, p.window_radius + p.slot_length / 2, -p.slot_offset), (222, 62),
                       f"4× slot {p.slot_width:.1f} × {p.slot_length:.1f} THRU (tray tabs)"))
    if p.notches:
        corner = local_to_xy(p, 0, p.notch_offset, p.notch_half_width)
        out.append(_leader(corner, (12, 110), f"keep-out notch, R{p.notch_corner_radius:.1f}|edges {p.notch_half_width:.1f} and"
                                              f" {p.notch_offset:.1f} from the axes"))
    out.append(_leader(local_to_xy(p, 1, p.flag_radius, 0), (150, 280),
                       f"home flag pockets {p.flag_length:.1f} × {p.flag_width:.1f}, {p.flag_depth:.1f} deep, UNDERSIDE|"
                       f"tray 0: {p.flag_counts[0]}, tray 1: {p.flag_counts[1]}"))
    out.append(_text(*_xy(*local_to_xy(p, 0, p.window_radius, 0)), "TRAY 0", size=4, anchor="middle", weight="bold"))
    out.append(_text(*_xy(*local_to_xy(p, 1, p.window_radius, 0)), "TRAY 1", size=4, anchor="middle", weight="bold"))
    return out


def setup_sheet_lines(p, ops, facts: dict) -> list[str]:
    """The setup sheet as text lines (also used in the SVG)."""
    side = p.diameter + 2 * p.stock_margin
    lines = [
        "SETUP SHEET — all dimensions mm, origin = plate centre (rotation axis), Z0 = underside",
        f"Material: {p.material}. Stock: {side:.0f} × {side:.0f} × {p.thickness + 1.0:.1f} plate",
        f"  (or {p.thickness:.1f} mm cast tooling plate: then skip the facing steps).",
        f"Finished thickness {p.thickness:.2f} ±0.05; top face flat to 0.02 (it is both tray seats).",
        "Tools:",
        f"  T1 face mill ≥ Ø50 — facing",
        f"  T2 flat end mill Ø{p.rough_tool_diameter:.1f} — roughing, outside contour",
        f"  T3 flat end mill Ø{p.tool_diameter:.1f} — finishing inside contours and pockets (smallest tool)",
        f"  T4 spot drill 90°, T5 drill Ø{p.bolt_hole_diameter:.1f}",
        "Operations (DXF layer in brackets):",
        "  Setup A — underside up:",
        "    A1 face underside flat (T1)",
    ]
    for op in ops:
        if op.side == "bottom":
            lines.append(f"    A2 {op.description}, {op.depth:.1f} deep, T3 [{op.layer}]"
                         " — DXF is top view: mirror X when flipped about Y")
    lines += ["  Setup B — top up, underside on parallels:",
              f"    B1 face top to thickness {p.thickness:.2f} in one pass (both seats together) (T1)"]
    step = 2
    for op in ops:
        if op.side == "bottom":
            continue
        tool = {"drill": "T4 + T5", "through": "T2 rough, T3 finish", "outline": "T2, leave 4 tabs"}[op.kind]
        lines.append(f"    B{step} {op.description} ({tool}) [{op.layer}]")
        step += 1
    lines.append(f"    B{step} remove tabs, deburr, break edges 0.3; do not touch the top face")
    lines.append("Feature centres X, Y (top view):")
    for op in ops:
        centres = "; ".join(f"{round(f.Center().x, 2) + 0.0:.2f}, {round(f.Center().y, 2) + 0.0:.2f}"
                            for f in op.faces if op.kind != "outline")
        if centres:
            lines.append(f"  [{op.layer}] {centres}")
    radii = facts.get("inside_radii", [])
    lines += [
        "Inside corner radii (measured on the solid):",
        f"  smallest {min(radii):.2f} (tool radius {p.tool_radius:.2f}); all: {', '.join(f'R{r:.2f}' for r in radii)}"
        if radii else "  (not measured)",
        f"Thinnest wall {facts.get('min_wall', float('nan')):.2f} (limit {p.min_wall:.2f}) — bore to bolt holes",
        f"Mass {facts.get('mass_kg', float('nan')) * 1000:.0f} g; deflection at window centres "
        f"{facts.get('deflection_mm', float('nan')) * 1000:.1f} µm (limit {p.deflection_limit * 1000:.0f} µm,",
        "  beam-strip estimate, two full trays + process force)",
    ]
    return lines


def drawing_svg(p, ops, facts: dict) -> str:
    """The whole sheet as SVG text."""
    w, h = SHEET
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}">',
        '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="6" markerHeight="6" '
        'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#444"/></marker></defs>',
        f'<rect x="0" y="0" width="{w}" height="{h}" fill="white"/>',
        f'<rect x="5" y="5" width="{w - 10}" height="{h - 10}" style="fill:none;stroke:#000;stroke-width:0.5"/>',
    ]
    parts += _view(p, ops)
    parts += _dimensions(p)
    x0 = 282.0
    parts.append(_text(x0, 16, "Ember two-tray build plate (LayerCode)", size=4.5, weight="bold"))
    parts.append(_text(x0, 22, f"Top view, scale 1:{1 / SCALE:.3f}; thickness {p.thickness:.1f}; units mm", size=2.8))
    y = 30.0
    for line in setup_sheet_lines(p, ops, facts):
        for chunk in _wrap(line, 66):
            parts.append(_text(x0, y, chunk, size=2.4))
            y += 3.6
    y += 3
    parts.append(_text(x0, y, "Layers: " + ", ".join(op.layer for op in ops), size=2.4))
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def _wrap(line: str, width: int) -> list[str]:
    if len(line) <= width:
        return [line]
    indent = len(line) - len(line.lstrip())
    words, out, cur = line.split(), [], " " * indent
    for word in words:
        if len(cur) + len(word) + 1 > width and cur.strip():
            out.append(cur.rstrip())
            cur = " " * (indent + 2)
        cur += word + " "
    out.append(cur.rstrip())
    return out
