"""Rebuild one fine layer as a coarse one, for merge (standard library only).

The layer's moves are copied with every Z raised by ``dz`` and every extrusion's E × ``k``
(retractions and primes unchanged); an extrusion's feedrate is lowered where the volumetric flow
would pass ``max_flow`` (mm³/s). The state after the rewritten lines is kept along the way, as
``advance`` would read it back from their text.
"""

from __future__ import annotations

import math

from layercode.gcode.reader import Layer, malformed
from layercode.gcode.state import State, advance, fmt, run_line

MODE_CODES = ("M82", "M83", "G90", "G91")


class Thicken:
    """Rebuild a fine layer as a coarse one: Z up by ``dz``, extrusion × k, flow capped."""

    def __init__(self, dz: float, k: int, max_flow: float | None, area: float, body_end: int | None = None):
        self.dz, self.k, self.max_flow, self.area = dz, k, max_flow, area
        self.body_end = body_end  # of the fine layer, when the first pass kept it
        self.extra_seconds = 0.0

    def __call__(self, layer: Layer, start: State) -> Layer:
        try:
            return self._rebuild(layer, start)
        except ValueError as exc:
            raise malformed("the fine slice", f"in layer {layer.index}", exc) from None

    def _rebuild(self, layer: Layer, start: State) -> Layer:
        body_end = layer.body_end if layer.body_end >= 0 else self.body_end
        if body_end is None or body_end < 0:  # a text-only layer: find its last extrusion
            body_end = advance(layer.lines, start.copy()).last_extrusion + 1
        x, y, z, e_in, f_in = start.x, start.y, start.z, start.e, start.f
        abs_e, abs_xyz = start.absolute_e, start.absolute_xyz
        k, dz, max_flow, area = self.k, self.dz, self.max_flow, self.area
        start = start.copy()
        if start.absolute_xyz:
            start.z += dz
        # The state after the rewritten lines, as ``advance`` would find it from their text: kept
        # along the way (moves here, other lines by the interpreter) unless relative positioning.
        end = start.copy()
        track = end.absolute_xyz
        ex, ey, ez, ee, ef, rho = end.x, end.y, end.z, end.e, end.f, end.retracted
        extra = 0.0
        e_out = e_in
        f_out = f_in
        out = [layer.lines[0]]
        append = out.append
        sqrt = math.sqrt
        flow_scale = 1.0 / (60.0 * max_flow) if max_flow else 0.0
        for line in layer.lines[1: body_end]:
            head = line[:3]
            if head != "G1 " and head != "G0 ":
                if head != "G92":
                    if head in MODE_CODES:
                        abs_e = True if head == "M82" else False if head == "M83" else abs_e
                        abs_xyz = True if head == "G90" else False if head == "G91" else abs_xyz
                    append(line)
                    if track and head[:1] in ("G", "M", "T"):
                        if head == "G91":
                            track = False
                        else:
                            end.x, end.y, end.z, end.e, end.f, end.retracted = ex, ey, ez, ee, ef, rho
                            run_line(line, end)
                            ex, ey, ez, ee, ef, rho = end.x, end.y, end.z, end.e, end.f, end.retracted
                    continue
                code_part, _, comment = line.partition(";")
                words = code_part.split()
                if words[0] == "G92":
                    for w in words[1:]:
                        if w[0] == "E":
                            e_in = e_out = float(w[1:])
                    append(line)
                    if track:
                        end.x, end.y, end.z, end.e, end.f, end.retracted = ex, ey, ez, ee, ef, rho
                        run_line(line, end)
                        ex, ey, ez, ee, ef, rho = end.x, end.y, end.z, end.e, end.f, end.retracted
                    continue
                track = False  # e.g. G92.1, rewritten like a move: read the result back at the end
            elif ";" in line:
                code_part, _, comment = line.partition(";")
                words = code_part.split()
            else:
                comment = ""
                words = line.split()
            xw, simple = None, False
            if abs_xyz and not comment:  # the common shapes [F] X Y [E]: no word loops
                nw = len(words)
                if nw == 4:
                    _, w1, w2, w3 = words
                    if w1[0] == "X" and w2[0] == "Y" and w3[0] == "E":
                        fw_, xw, yw, ew = None, w1, w2, w3
                    elif w1[0] == "F" and w2[0] == "X" and w3[0] == "Y":
                        fw_, xw, yw, ew = w1, w2, w3, None
                elif nw == 5:
                    _, fw_, xw, yw, ew = words
                    if not (fw_[0] == "F" and xw[0] == "X" and yw[0] == "Y" and ew[0] == "E"):
                        xw = None
                elif nw == 3:
                    _, xw, yw = words
                    fw_ = ew = None
                    if not (xw[0] == "X" and yw[0] == "Y"):
                        xw = None
            if xw is not None:
                simple = True
                nx, ny, nz = float(xw[1:]), float(yw[1:]), z
                ev = None if ew is None else float(ew[1:])
                fw = None if fw_ is None else float(fw_[1:])
            else:
                nx, ny, nz, ev, fw = x, y, z, None, None
                for w in words[1:]:
                    a, v = w[0], float(w[1:])
                    if a == "X":
                        nx = v if abs_xyz else x + v
                    elif a == "Y":
                        ny = v if abs_xyz else y + v
                    elif a == "E":
                        ev = v
                    elif a == "Z":
                        nz = v if abs_xyz else z + v
                    elif a == "F":
                        fw = v
            if fw is not None:
                f_in = fw
            feed = f_in
            if ev is not None:
                if abs_e:
                    de = ev - e_in
                    e_in = ev
                else:
                    de = ev
                    e_in = e_in + ev
                if de > 0 and (nx != x or ny != y):
                    de_out = de * k
                    e_out += de_out
                    if max_flow:
                        volume = de_out * area
                        dx, dy, dh = nx - x, ny - y, nz - z
                        short = volume * f_in * flow_scale  # moves shorter than this pass max_flow
                        if dx * dx + dy * dy + dh * dh <= short * short * 1.001:  # else clearly not capped
                            length = sqrt((nx - x) ** 2 + (ny - y) ** 2 + (nz - z) ** 2)
                            if length > 0 and f_in > 0 and volume * f_in / (60.0 * length) > max_flow:
                                feed = max_flow * 60.0 * length / volume
                                extra += length * 60.0 / feed - length * 60.0 / f_in
                else:
                    de_out = de
                    e_out += de_out
                e_text = f"{e_out if abs_e else de_out:.5f}".rstrip("0").rstrip(".")  # fmt(), inlined
                if e_text == "-0":
                    e_text = "0"
                if track:  # the E register and retraction as read back from the text
                    value = float(e_text)
                    if end.absolute_e:
                        de = value - ee
                        ee = value
                    else:
                        de = value
                        ee += value
                    if de > 0.0:
                        if rho:
                            rho = rho - de if rho > de else 0.0
                    elif de < 0.0:
                        rho -= de
                e_text = "E" + e_text
            if simple:
                if feed != f_out:
                    f_text = fmt(feed, 1)
                    text = f"{words[0]} F{f_text} {xw} {yw}"
                    f_out = feed
                    ef = float(f_text)
                else:
                    text = f"{words[0]} {xw} {yw}"
                append(text + "\n" if ew is None else f"{text} {e_text}\n")
                x, y, z = nx, ny, nz
                ex, ey = nx, ny
                continue
            if feed != f_out:
                parts = [words[0], "F" + fmt(feed, 1)]
                f_out = feed
            else:
                parts = [words[0]]
            for w in words[1:]:
                a = w[0]
                if a == "F":
                    continue
                if a == "E":
                    parts.append(e_text)
                elif a == "Z" and abs_xyz:
                    parts.append("Z" + fmt(float(w[1:]) + dz, 3))
                else:
                    parts.append(w)
            if comment:
                append(" ".join(parts) + " ;" + comment.rstrip("\n") + "\n")
            else:
                append(" ".join(parts) + "\n")
            x, y, z = nx, ny, nz
            if track:
                for w in parts[1:]:
                    a = w[0]
                    if a == "X":
                        ex = float(w[1:])
                    elif a == "Y":
                        ey = float(w[1:])
                    elif a == "Z":
                        ez = float(w[1:])
                    elif a == "F":
                        ef = float(w[1:])
        self.extra_seconds = extra
        if track:
            end.x, end.y, end.z, end.e, end.f, end.retracted = ex, ey, ez, ee, ef, rho
        else:
            end = start.copy()
            advance(out, end)
        thick = Layer(layer.number, layer.index, layer.z + dz, out, start, end, len(out),
                      layer.extruded * k, None, layer.move_time, -1, -1)
        thick.extra_seconds = extra
        return thick
