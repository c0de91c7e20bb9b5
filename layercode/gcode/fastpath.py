"""Fast paths of the G-code interpreter for absolute positioning (standard library only).

``state.advance`` calls these for a chunk of lines while positioning is absolute. Each gives what
the general interpreter (``general``, i.e. ``state._advance_full``) gives, stops at a ``G91``
(returning its index; the general interpreter goes on from there) and hands the lines it has no
shortcut for to ``general`` one at a time. The common move shapes (``G1 X Y E``, ``G1 F X Y E``,
``G0 F X Y``, ``G1 X Y``) are read without a loop over words and comments are handled inline.
``st`` is a ``state.State``, ``out`` a ``state.ChunkStats``, ``learned`` a ``state.Learned`` or None.
"""

from __future__ import annotations

import math


def run_absolute(lines, st, learned, out, general) -> int:
    """Without timing: X/Y/F words are kept as text and parsed once, at the end or before a line
    handed to ``general``; a move's X/Y motion is a change of word since then (``X10`` after
    ``X10.0`` counts as motion; slicers write a number the same way each time) and a change of
    number across such a line. Returns where it stopped (at a G91)."""
    xs = ys = fs = None
    x, y, z, e = st.x, st.y, st.z, st.e
    abs_e, rho = st.absolute_e, st.retracted
    first_z = out.first_z
    last_ext = out.last_extrusion
    extruded = out.extruded
    travel = {} if learned is not None else None
    stop = len(lines)
    for i, line in enumerate(lines):
        head = line[:3]
        if head == "G1 " or head == "G0 ":
            words = line.split() if ";" not in line else line[:line.index(";")].split()
            nw = len(words)
            zs = None
            if nw == 4:
                _, nxs, nys, es = words
                if nxs[0] == "X" and nys[0] == "Y" and es[0] == "E":
                    if xs is not None and ys is not None:
                        moving = nxs != xs or nys != ys
                        xs = nxs
                        ys = nys
                        ev = float(es[1:])
                        if abs_e:
                            de = ev - e
                            e = ev
                        else:
                            de = ev
                            e += ev
                        if moving and de > 0.0 and not rho and first_z is not None:
                            extruded += de
                            last_ext = i
                            continue
                        nw = -1
                elif nxs[0] == "F" and nys[0] == "X" and es[0] == "Y":
                    fs = nxs
                    if travel is not None and head == "G0 ":
                        travel[fs] = travel.get(fs, 0) + 1
                    xs = nys
                    ys = es
                    continue
                else:
                    nw = 0
            elif nw == 5:
                _, fw, nxs, nys, es = words
                if fw[0] == "F" and nxs[0] == "X" and nys[0] == "Y" and es[0] == "E":
                    fs = fw
                    if travel is not None and head == "G0 ":
                        travel[fw] = travel.get(fw, 0) + 1
                else:
                    nw = 0
            elif nw == 3:
                _, nxs, nys = words
                if nxs[0] == "X" and nys[0] == "Y":
                    xs = nxs
                    ys = nys
                    continue
                nw = 0
            else:
                nw = 0
            if nw >= 0:
                if nw == 0:
                    nxs = nys = es = None
                    for w in words[1:]:
                        a = w[0]
                        if a == "X":
                            nxs = w
                        elif a == "Y":
                            nys = w
                        elif a == "E":
                            es = w
                        elif a == "F":
                            fs = w
                            if travel is not None and head == "G0 ":
                                travel[w] = travel.get(w, 0) + 1
                        elif a == "Z":
                            zs = w
                    if es is None and zs is None:
                        if nxs is not None:
                            xs = nxs
                        if nys is not None:
                            ys = nys
                        continue
                moving = False
                if nxs is not None:
                    moving = (float(nxs[1:]) != x) if xs is None else nxs != xs
                    xs = nxs
                if nys is not None:
                    if not moving:
                        moving = (float(nys[1:]) != y) if ys is None else nys != ys
                    ys = nys
                if zs is not None:
                    nz = float(zs[1:])
                    if nz != z:
                        if out.first_z_set < 0:
                            out.first_z_set = i
                        if learned is not None and nz > z:
                            learned.z_feed = float(fs[1:]) if fs is not None else st.f
                            if not moving and (rho > 0 or st.fw_retracted):
                                hop = round(nz - z, 4)
                                learned.hops[hop] = learned.hops.get(hop, 0) + 1
                        z = nz
                if es is None:
                    continue
                ev = float(es[1:])
                if abs_e:
                    de = ev - e
                    e = ev
                else:
                    de = ev
                    e += ev
            if de > 0.0:
                if moving:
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
                        f = float(fs[1:]) if fs is not None else st.f
                        learned.prime_feeds[f] = learned.prime_feeds.get(f, 0) + 1
            elif de < 0.0:
                rho -= de
                if learned is not None and not moving:
                    f = float(fs[1:]) if fs is not None else st.f
                    key = round(-de, 5)
                    learned.retractions[key] = learned.retractions.get(key, 0) + 1
                    learned.retract_feeds[f] = learned.retract_feeds.get(f, 0) + 1
            continue
        c0 = line[0]
        if c0 == ";":
            if xs is not None:
                x = float(xs[1:])
                xs = None
            if ys is not None:
                y = float(ys[1:])
                ys = None
            if fs is not None:
                st.f = float(fs[1:])
                fs = None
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
            continue
        if c0 == "G":
            if line.startswith("G91"):
                stop = i
                break
        elif c0 != "M" and c0 != "T":
            continue
        # hand over to the general interpreter for this one line
        if xs is not None:
            x = float(xs[1:])
        if ys is not None:
            y = float(ys[1:])
        st.x, st.y, st.z, st.e = x, y, z, e
        if fs is not None:
            st.f = float(fs[1:])
        st.absolute_e, st.retracted = abs_e, rho
        out.first_z, out.last_extrusion, out.extruded = first_z, last_ext, extruded
        general(lines, st, learned, False, out, i, 1)
        x, y, z, e = st.x, st.y, st.z, st.e
        abs_e, rho = st.absolute_e, st.retracted
        first_z, last_ext, extruded = out.first_z, out.last_extrusion, out.extruded
        xs = ys = fs = None
    if xs is not None:
        x = float(xs[1:])
    if ys is not None:
        y = float(ys[1:])
    st.x, st.y, st.z, st.e = x, y, z, e
    if fs is not None:
        st.f = float(fs[1:])
    st.absolute_e, st.retracted = abs_e, rho
    out.first_z, out.last_extrusion, out.extruded = first_z, last_ext, extruded
    if travel:
        for word, count in travel.items():
            key = float(word[1:])
            learned.travel_feeds[key] = learned.travel_feeds.get(key, 0) + count
    return stop


def run_absolute_timed(lines, st, learned, out, general) -> int:
    """As ``general`` with ``timing``: every move's time (distance / feedrate) is summed, so X/Y
    are parsed as numbers on every move. Returns where it stopped (at a G91)."""
    x, y, z, e, f = st.x, st.y, st.z, st.e, st.f
    abs_e, rho = st.absolute_e, st.retracted
    first_z = out.first_z
    last_ext = out.last_extrusion
    extruded = out.extruded
    move_time = out.move_time
    travel = learned.travel_feeds if learned is not None else None
    sqrt = math.sqrt
    stop = len(lines)
    for i, line in enumerate(lines):
        head = line[:3]
        if head == "G1 " or head == "G0 ":
            words = line.split() if ";" not in line else line[:line.index(";")].split()
            nw = len(words)
            nz, ev = z, None
            if nw == 4:
                _, xw, yw, ew = words
                if xw[0] == "X" and yw[0] == "Y" and ew[0] == "E":  # G1 X Y E: no Z, all inline
                    nx, ny, ev = float(xw[1:]), float(yw[1:]), float(ew[1:])
                    xy = nx != x or ny != y
                    if f > 0:
                        d = sqrt((nx - x) ** 2 + (ny - y) ** 2)  # the Z term would add +0.0
                        if d == 0.0:
                            d = abs(ev - e if abs_e else ev)
                        move_time += d * 60.0 / f
                    x, y = nx, ny
                    if abs_e:
                        de = ev - e
                        e = ev
                    else:
                        de = ev
                        e += ev
                    if xy and de > 0.0 and not rho and first_z is not None:
                        extruded += de
                        last_ext = i
                        continue
                    nw = -1
                else:
                    nw = 0
            elif nw == 3:
                _, xw, yw = words
                if xw[0] == "X" and yw[0] == "Y":
                    nx, ny = float(xw[1:]), float(yw[1:])
                else:
                    nw = 0
            else:
                nw = 0
            if nw == 0:
                nx, ny = x, y
                for w in words[1:]:
                    a = w[0]
                    if a == "X":
                        nx = float(w[1:])
                    elif a == "Y":
                        ny = float(w[1:])
                    elif a == "E":
                        ev = float(w[1:])
                    elif a == "Z":
                        nz = float(w[1:])
                    elif a == "F":
                        f = float(w[1:])
                        if travel is not None and head == "G0 ":
                            travel[f] = travel.get(f, 0) + 1
            if nw >= 0:
                xy = nx != x or ny != y
                if f > 0:
                    if nz == z:  # the Z term is +0.0, which leaves the sum as it is
                        d = sqrt((nx - x) ** 2 + (ny - y) ** 2)
                    else:
                        d = sqrt((nx - x) ** 2 + (ny - y) ** 2 + (nz - z) ** 2)
                    if d == 0.0 and ev is not None:
                        d = abs(ev - e if abs_e else ev)
                    move_time += d * 60.0 / f
                x, y = nx, ny
                if nz != z:
                    if out.first_z_set < 0:
                        out.first_z_set = i
                    if learned is not None and nz > z:
                        learned.z_feed = f
                        if not xy and (rho > 0 or st.fw_retracted):
                            hop = round(nz - z, 4)
                            learned.hops[hop] = learned.hops.get(hop, 0) + 1
                    z = nz
                if ev is None:
                    continue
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
                        learned.prime_feeds[f] = learned.prime_feeds.get(f, 0) + 1
            elif de < 0.0:
                rho -= de
                if learned is not None and not xy:
                    key = round(-de, 5)
                    learned.retractions[key] = learned.retractions.get(key, 0) + 1
                    learned.retract_feeds[f] = learned.retract_feeds.get(f, 0) + 1
            continue
        c0 = line[0]
        if c0 == ";":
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
            continue
        if c0 == "G":
            if head == "G91":
                stop = i
                break
        elif c0 != "M":
            continue
        st.x, st.y, st.z, st.e, st.f = x, y, z, e, f
        st.absolute_e, st.retracted = abs_e, rho
        out.first_z, out.last_extrusion, out.extruded, out.move_time = first_z, last_ext, extruded, move_time
        general(lines, st, learned, True, out, i, 1)
        x, y, z, e, f = st.x, st.y, st.z, st.e, st.f
        abs_e, rho = st.absolute_e, st.retracted
        first_z, last_ext, extruded, move_time = out.first_z, out.last_extrusion, out.extruded, out.move_time
    st.x, st.y, st.z, st.e, st.f = x, y, z, e, f
    st.absolute_e, st.retracted = abs_e, rho
    out.first_z, out.last_extrusion, out.extruded, out.move_time = first_z, last_ext, extruded, move_time
    return stop
