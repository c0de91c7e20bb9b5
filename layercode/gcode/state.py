"""Printer state while G-code runs, and the line interpreter that advances it (standard library only).

Units: positions mm, feedrate ``f`` mm/min, E in the file's E units (mm of filament, or mm³ for
volumetric flavours). ``retracted`` is how far E stands below the primed position, in E units.
"""

from __future__ import annotations

import math

from layercode.gcode.fastpath import run_absolute, run_absolute_timed

STICKY_CODES = ("M204", "M205", "M220", "M221", "M900", "M201", "M203")


class State:
    """Machine state after some G-code (a small mutable record; ``copy()`` to keep a snapshot)."""

    __slots__ = ("x", "y", "z", "e", "f", "absolute_e", "absolute_xyz", "retracted", "fw_retracted",
                 "fan", "hotend", "bed", "sticky", "inches")

    def __init__(self):
        self.x = 0.0
        self.y = 0.0
        self.z = 0.0
        self.e = 0.0
        self.f = 0.0
        self.absolute_e = True
        self.absolute_xyz = True
        self.retracted = 0.0
        self.fw_retracted = False
        self.fan = 0.0
        self.hotend = None
        self.bed = None
        self.sticky = {}
        self.inches = False

    def copy(self) -> "State":
        other = State.__new__(State)
        other.x, other.y, other.z, other.e, other.f = self.x, self.y, self.z, self.e, self.f
        other.absolute_e, other.absolute_xyz, other.retracted = self.absolute_e, self.absolute_xyz, self.retracted
        other.fw_retracted, other.fan, other.hotend, other.bed = self.fw_retracted, self.fan, self.hotend, self.bed
        other.sticky = dict(self.sticky)
        other.inches = self.inches
        return other

    def __repr__(self) -> str:
        return (f"State(x={self.x:g}, y={self.y:g}, z={self.z:g}, e={self.e:g}, f={self.f:g}, "
                f"absolute_e={self.absolute_e}, retracted={self.retracted:g}, fw={self.fw_retracted}, "
                f"fan={self.fan:g}, hotend={self.hotend}, bed={self.bed})")


class Learned:
    """Retraction and travel settings seen in a file, to reuse at switches."""

    __slots__ = ("retractions", "retract_feeds", "prime_feeds", "travel_feeds", "z_feed", "firmware_retraction",
                 "hops")

    def __init__(self):
        self.hops = {}               # Z-hop heights seen (a Z lift without X/Y while retracted)
        self.retractions = {}
        self.retract_feeds = {}
        self.prime_feeds = {}
        self.travel_feeds = {}
        self.z_feed = None
        self.firmware_retraction = False

    @staticmethod
    def _mode(counts: dict, default):
        return max(counts.items(), key=lambda kv: (kv[1], kv[0]))[0] if counts else default

    @property
    def retract_length(self) -> float:
        return self._mode(self.retractions, 0.0)

    @property
    def retract_feed(self) -> float:
        return self._mode(self.retract_feeds, 1500.0)

    @property
    def prime_feed(self) -> float:
        return self._mode(self.prime_feeds, self.retract_feed)

    @property
    def hop(self) -> float:
        return self._mode(self.hops, 0.0)

    @property
    def travel_feed(self) -> float:
        return self._mode(self.travel_feeds, 3000.0)


class ChunkStats:
    """What one pass over a chunk of lines found."""

    __slots__ = ("first_z", "last_extrusion", "extruded", "time_elapsed", "z_comment", "move_time",
                 "first_z_set", "first_extrusion")

    def __init__(self):
        self.first_z = None          # Z of the first extrusion
        self.last_extrusion = -1     # index of the last extruding move
        self.first_extrusion = -1
        self.first_z_set = -1        # index of the first move that sets Z
        self.extruded = 0.0          # E units extruded by XY moves
        self.time_elapsed = None     # last ;TIME_ELAPSED: value
        self.z_comment = None        # last ;Z: value (PrusaSlicer)
        self.move_time = 0.0         # seconds, when timing was asked for


def _num(word: str) -> float:
    return float(word[1:])


def advance(lines, st: State, learned: Learned | None = None, timing: bool = False) -> ChunkStats:
    """Run ``lines`` on ``st`` (changed in place); returns what the chunk held.

    An extrusion is a move with X/Y motion whose E increases; a retraction is an E decrease, a
    prime an E increase without X/Y motion. ``timing`` also sums move times (distance / feedrate).
    """
    out = ChunkStats()
    begin = 0
    if st.absolute_xyz:  # the fast paths stop at a G91; the general interpreter goes on from there
        begin = (run_absolute_timed if timing else run_absolute)(lines, st, learned, out, _advance_full)
    if begin < len(lines):
        _advance_full(lines, st, learned, timing, out, begin)
    return out


def _advance_full(lines, st: State, learned, timing: bool, out: ChunkStats, begin: int = 0,
                  count: int | None = None) -> None:
    """The general interpreter (relative positioning, timing): lines[begin:begin + count]."""
    x, y, z, e, f = st.x, st.y, st.z, st.e, st.f
    abs_e, abs_xyz, rho = st.absolute_e, st.absolute_xyz, st.retracted
    first_z = out.first_z
    last_ext = out.last_extrusion
    extruded = out.extruded
    move_time = out.move_time
    end = len(lines) if count is None else begin + count
    for i in range(begin, end):
        line = lines[i]
        c = line[:1]
        if c == "G":
            if ";" in line:
                line = line[: line.index(";")]
            words = line.split()
            code = words[0]
            if code == "G1" or code == "G0":
                nx, ny, nz, ev = x, y, z, None
                for w in words[1:]:
                    a = w[0]
                    if a == "X":
                        nx = float(w[1:]) if abs_xyz else x + float(w[1:])
                    elif a == "Y":
                        ny = float(w[1:]) if abs_xyz else y + float(w[1:])
                    elif a == "E":
                        ev = float(w[1:])
                    elif a == "Z":
                        nz = float(w[1:]) if abs_xyz else z + float(w[1:])
                    elif a == "F":
                        f = float(w[1:])
                        if code == "G0" and learned is not None:
                            tf = learned.travel_feeds
                            tf[f] = tf.get(f, 0) + 1
                xy = nx != x or ny != y
                if timing and f > 0:
                    d = math.sqrt((nx - x) ** 2 + (ny - y) ** 2 + (nz - z) ** 2)
                    if d == 0.0 and ev is not None:
                        d = abs(ev - e if abs_e else ev)
                    move_time += d * 60.0 / f
                if nz != z:
                    if out.first_z_set < 0:
                        out.first_z_set = i
                    if learned is not None and nz > z:
                        learned.z_feed = f
                        if not xy and (rho > 0 or st.fw_retracted):
                            hop = round(nz - z, 4)
                            learned.hops[hop] = learned.hops.get(hop, 0) + 1
                    z = nz
                if ev is not None:
                    if abs_e:
                        de = ev - e
                        e = ev
                    else:
                        de = ev
                        e += ev
                    if de > 0.0:
                        if xy:
                            extruded += de
                            last_ext = i
                            if first_z is None:
                                first_z = z
                                out.first_extrusion = i
                            if rho:
                                rho = rho - de if rho > de else 0.0
                        else:
                            rho = rho - de if rho > de else 0.0
                            if learned is not None:
                                pf = learned.prime_feeds
                                pf[f] = pf.get(f, 0) + 1
                    elif de < 0.0:
                        rho -= de
                        if learned is not None and not xy:
                            key = round(-de, 5)
                            learned.retractions[key] = learned.retractions.get(key, 0) + 1
                            learned.retract_feeds[f] = learned.retract_feeds.get(f, 0) + 1
                x, y = nx, ny
            elif code == "G92":
                if len(words) == 1:
                    x = y = z = e = 0.0
                for w in words[1:]:
                    a = w[0]
                    if a == "E":
                        e = _num(w)
                    elif a == "X":
                        x = _num(w)
                    elif a == "Y":
                        y = _num(w)
                    elif a == "Z":
                        z = _num(w)
            elif code == "G10" and len(words) == 1:
                st.fw_retracted = True
                if learned is not None:
                    learned.firmware_retraction = True
            elif code == "G11" and len(words) == 1:
                st.fw_retracted = False
            elif code == "G90":
                abs_xyz = True
            elif code == "G91":
                abs_xyz = False
            elif code == "G28":
                axes = [w[0] for w in words[1:]] or ["X", "Y", "Z"]
                if "X" in axes:
                    x = 0.0
                if "Y" in axes:
                    y = 0.0
                if "Z" in axes:
                    z = 0.0
            elif code == "G20":
                st.inches = True
        elif c == "M":
            if ";" in line:
                line = line[: line.index(";")]
            words = line.split()
            code = words[0]
            if code == "M82":
                abs_e = True
            elif code == "M83":
                abs_e = False
            elif code == "M106":
                st.fan = _word(words, "S", 255.0)
            elif code == "M107":
                st.fan = 0.0
            elif code == "M104" or code == "M109":
                if len(words) == 1 or words[1][0] not in "T":
                    value = _word(words, "S", None)
                    if value is None:
                        value = _word(words, "R", None)
                    if value is not None:
                        st.hotend = value
            elif code == "M140" or code == "M190":
                value = _word(words, "S", None)
                if value is not None:
                    st.bed = value
            elif code in STICKY_CODES:
                st.sticky[code] = line.strip()
        elif c == ";":
            if line.startswith(";TIME_ELAPSED:"):
                try:
                    out.time_elapsed = float(line[14:])
                except ValueError:
                    pass
            elif line.startswith(";Z:"):
                try:
                    out.z_comment = float(line[3:])
                except ValueError:
                    pass
    st.x, st.y, st.z, st.e, st.f = x, y, z, e, f
    st.absolute_e, st.absolute_xyz, st.retracted = abs_e, abs_xyz, rho
    out.first_z = first_z
    out.last_extrusion = last_ext
    out.extruded = extruded
    out.move_time = move_time


def run_line(line: str, st: State) -> None:
    """Run one line on ``st`` with the general interpreter (no statistics kept)."""
    _advance_full((line,), st, None, False, ChunkStats(), 0, 1)


def _word(words, letter: str, default):
    for w in words[1:]:
        if w[0] == letter:
            try:
                return float(w[1:])
            except ValueError:
                return default
    return default


def fmt(value: float, digits: int = 5) -> str:
    """A G-code number: fixed point, trailing zeros dropped."""
    text = f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text
