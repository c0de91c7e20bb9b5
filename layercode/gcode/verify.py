"""Read a LayerCode tag back from G-code, before anything is printed (standard library only).

The printed layer heights give two thicknesses (fine and coarse); runs of equal layers are the
coding layers; their thicknesses in units of the smallest inner run give the codec's ratios,
the thick ones are markers, and the bits between two markers are a copy of the framed payload.
No plan is needed: the payload length is what lies between the markers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

from layercode import codec
from layercode.errors import LayerCodeError
from layercode.gcode.reader import open_gcode, read_layers
from layercode.payload import PayloadFormat, decode_payload, formats_for_length, total_bits

AUTO_CHECKS = ("crc8", "crc16", "crc4")


@dataclass
class VerifyResult:
    """What the G-code carries. Times in seconds, heights in mm."""

    found: bool
    bits: str | None
    id: int | None
    check: str | None
    format: dict | None
    layers: dict
    copies: list = field(default_factory=list)
    coding_layers: list = field(default_factory=list)   # [thickness, "fine"|"coarse"]
    h: float | None = None
    time_s: float | None = None
    fine_time_s: float | None = None
    fine_time_source: str | None = None
    reason: str | None = None

    @property
    def time_change(self) -> float | None:
        if not self.time_s or not self.fine_time_s:
            return None
        return self.time_s / self.fine_time_s - 1.0

    def to_dict(self) -> dict:
        return {
            "found": self.found, "bits": self.bits, "id": self.id, "check": self.check, "format": self.format,
            "layers": self.layers, "copies": self.copies, "coding_layers": self.coding_layers, "h_mm": self.h,
            "time_s": self.time_s, "fine_time_s": self.fine_time_s, "fine_time_source": self.fine_time_source,
            "time_change": self.time_change, "reason": self.reason,
        }


def layer_profile(stream) -> tuple:
    """(print heights, per-layer seconds, fine-only time noted in the header or None)."""
    stream.timing = stream.info.style != "cura"
    noted = None
    for line in stream.preamble:
        if line.startswith(";LAYERCODE_FINE_TIME:"):
            try:
                noted = float(line.split(":", 1)[1])
            except ValueError:
                pass
    z, seconds = [], []
    previous = 0.0
    for layer in stream.layers():
        if not layer.has_extrusion:
            continue
        z.append(layer.z)
        if layer.time_elapsed is not None:
            seconds.append(max(0.0, layer.time_elapsed - previous))
            previous = layer.time_elapsed
        else:
            seconds.append(layer.move_time)
    return z, seconds, noted


def thickness_classes(thickness: list) -> tuple:
    """(fine, coarse) layer thickness among the layers above the first; coarse None if one class."""
    inner = [round(t, 4) for t in thickness[1:] if t > 1e-4]
    if not inner:
        return None, None
    fine = min(inner)
    coarse_values = [t for t in inner if t > fine * 1.5]
    if not coarse_values:
        return fine, None
    counts = {}
    for t in coarse_values:
        counts[t] = counts.get(t, 0) + 1
    return fine, max(counts.items(), key=lambda kv: (kv[1], -kv[0]))[0]


def coding_runs(thickness: list, fine: float, coarse: float) -> list:
    """Runs of fine / coarse layers: ``[total thickness, "fine"|"coarse"]`` bottom to top."""
    cut = (fine + coarse) / 2
    kinds = ["fine" if t < cut else "coarse" for t in thickness]
    if len(kinds) > 1:
        kinds[0] = kinds[1]  # the first layer belongs to the first coding layer
    runs = []
    for t, kind in zip(thickness, kinds):
        if runs and runs[-1][1] == kind:
            runs[-1][0] += t
        else:
            runs.append([t, kind])
    return runs


def _decode_copy(bits: str, fmt):
    if fmt == "raw":
        fmt = PayloadFormat.raw(len(bits))
    if fmt is not None:
        if len(bits) != total_bits(fmt):
            return None
        return fmt, decode_payload(bits, fmt)
    for check in AUTO_CHECKS:
        candidate = formats_for_length(len(bits), check)
        if candidate is None:
            continue
        result = decode_payload(bits, candidate)
        if result.check == "ok":
            return candidate, result
    return None


def decode_runs(runs: list, fmt: PayloadFormat | None, M: float, N: float) -> tuple:
    """(copies, h): each copy a dict with bits, id, check, format, or a reason."""
    if len(runs) < 5:
        return [], None
    inner = [t for t, _ in runs[1:-1]]
    h = min(inner)
    units = [t / h for t, _ in runs]
    cut = (M + N) / 2
    markers = [i for i, u in enumerate(units) if u >= cut]
    copies = []
    for a, b in zip(markers, markers[1:]):
        if b - a < 4:
            continue
        pair = codec.bits_from_units(units[a + 1: b], M)
        data = codec.frame_from_pair_bits(pair)
        if data is None:
            copies.append({"bits": None, "id": None, "check": None, "reason": "not framed by the guard bits"})
            continue
        decoded = _decode_copy(data, fmt)
        if decoded is None:
            copies.append({"bits": data, "id": None, "check": "failed", "format": None,
                           "reason": f"no payload format of {len(data)} bits checks out"})
            continue
        used, result = decoded
        copies.append({"bits": data, "id": result.id, "check": result.check, "format": used.to_dict(),
                       "corrected": result.corrected})
    return copies, h


def verify_stream(stream, fmt: PayloadFormat | None = None, M: float = codec.DEFAULT_M,
                  N: float = codec.DEFAULT_N) -> VerifyResult:
    codec.check_parameters(M, N)
    z, seconds, noted = layer_profile(stream)
    if not z:
        raise LayerCodeError(f"{stream.name} has no extruding layers")
    thickness = [z[0]] + [b - a for a, b in zip(z, z[1:])]
    fine, coarse = thickness_classes(thickness)
    total = sum(seconds)
    layers = {"total": len(z), "fine": 0, "coarse": 0, "fine_h_mm": fine, "coarse_h_mm": coarse,
              "first_layer_mm": round(z[0], 4), "height_mm": round(z[-1], 4)}
    if coarse is None:
        layers["fine"] = len(z)
        return VerifyResult(False, None, None, None, None, layers, time_s=total, fine_time_s=noted or total,
                            fine_time_source="noted" if noted else "estimate",
                            reason="the G-code has a single layer height: no layer-height tag")
    cut = (fine + coarse) / 2
    layers["coarse"] = sum(1 for t in thickness[1:] if t >= cut)
    layers["fine"] = len(z) - layers["coarse"]
    estimate = sum(s * max(1.0, round(t / fine)) for s, t in zip(seconds[1:], thickness[1:])) + (seconds[0] if seconds else 0)
    runs = coding_runs(thickness, fine, coarse)
    copies, h = decode_runs(runs, fmt, M, N)
    good = [c for c in copies if c.get("id") is not None and c.get("check") in ("ok", "none")]
    best = good[0] if good else (copies[0] if copies else None)
    reason = None
    if not copies:
        reason = f"no pair of marker layers among {len(runs)} coding layers"
    elif not good:
        reason = best.get("reason") or "the check failed"
    return VerifyResult(
        found=bool(good), bits=best.get("bits") if best else None, id=best.get("id") if good else None,
        check=best.get("check") if best else None, format=best.get("format") if good else None, layers=layers,
        copies=copies, coding_layers=[[round(t, 4), kind] for t, kind in runs], h=h, time_s=total,
        fine_time_s=noted if noted else estimate, fine_time_source="noted" if noted else "estimate", reason=reason)


def verify_lines(lines: Iterable[str], fmt: PayloadFormat | None = None, M: float = codec.DEFAULT_M,
                 N: float = codec.DEFAULT_N) -> VerifyResult:
    """Decode the tag carried by G-code lines.

    ``fmt``: a ``PayloadFormat``; None finds the length and tries the CRCs crc8, crc16, crc4;
    ``"raw"`` takes every bit between the markers as the ID.
    """
    return verify_stream(read_layers(lines), fmt, M, N)


def verify_file(path, fmt: PayloadFormat | None = None, M: float = codec.DEFAULT_M,
                N: float = codec.DEFAULT_N) -> VerifyResult:
    return verify_stream(open_gcode(path), fmt, M, N)
