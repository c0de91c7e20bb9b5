"""The LayerCode bit coding of the paper's §3 (standard library only).

Coding-layer thicknesses are given in units of the baseline thickness ``h``. One copy of a
string is ``[N, 1, 1, <one layer per data bit>, <guard layer>, N]``: a thick start marker, two
layers of ``h`` (a leading bit 0), the data bits, a trailing bit 1 and a thick end marker. A bit 0
keeps the previous layer's thickness; a bit 1 switches between ``h`` and ``M·h``.
"""

from __future__ import annotations

import math

from layercode.errors import LayerCodeError

DEFAULT_M = 2.0
DEFAULT_N = 4.0


def check_parameters(M: float, N: float) -> None:
    """Refuse ratios the scheme cannot work with."""
    if not (math.isfinite(M) and math.isfinite(N)):
        raise LayerCodeError(f"M and N must be finite numbers (got M = {M}, N = {N})", "the paper uses M = 2, N = 4")
    if not M > 1.0:
        raise LayerCodeError(f"M must be greater than 1 (got {M})", "the paper uses M = 2")
    if not N > M:
        raise LayerCodeError(
            f"N must be greater than M (got N = {N}, M = {M})",
            "the end markers must stand out from the thick data layers; the paper uses N = 4",
        )


def check_bits(bits: str) -> None:
    if not bits or any(c not in "01" for c in bits):
        raise LayerCodeError(f"a bit string must be a non-empty string of 0 and 1 (got {bits!r})")


def data_units(bits: str, M: float = DEFAULT_M) -> list[float]:
    """Thicknesses (units of h) of the layers after the leading two ``h`` layers.

    The previous thickness starts at 1 (the second leading layer); the data bits are
    followed by the trailing guard bit 1.
    """
    check_bits(bits)
    units = []
    current = 1.0
    for bit in bits + "1":
        if bit == "1":
            current = M if current == 1.0 else 1.0
        units.append(current)
    return units


def encode_units(bits: str, M: float = DEFAULT_M, N: float = DEFAULT_N) -> list[float]:
    """Coding-layer thicknesses (units of h) of one copy, both markers included."""
    check_parameters(M, N)
    return [N, 1.0, 1.0, *data_units(bits, M), N]


def copy_units(bits: str, M: float = DEFAULT_M, N: float = DEFAULT_N) -> float:
    """Total thickness (units of h) of one copy, both markers included."""
    return sum(encode_units(bits, M, N))


def bits_from_units(units: list[float], M: float = DEFAULT_M) -> str:
    """Bits read from consecutive thicknesses: 0 for equal neighbours, 1 for a ratio of M."""
    threshold = math.log(M) / 2
    return "".join(
        "1" if abs(math.log(b) - math.log(a)) >= threshold else "0" for a, b in zip(units, units[1:])
    )


def frame_from_pair_bits(pair_bits: str) -> str | None:
    """Data bits (printed order) from the bits read between two markers, or None.

    ``pair_bits`` are the ratio bits between consecutive non-marker layers of one copy, read
    in either direction: forwards they are ``0 <data> 1``; backwards ``1 <reversed data> 0``.
    A string that fits neither is not a LayerCode string.
    """
    if len(pair_bits) < 3 or any(c not in "01" for c in pair_bits):
        return None
    if pair_bits[0] == "0" and pair_bits[-1] == "1":
        return pair_bits[1:-1]
    if pair_bits[0] == "1" and pair_bits[-1] == "0":
        return pair_bits[::-1][1:-1]
    return None


def decode_units(units: list[float], M: float = DEFAULT_M, N: float = DEFAULT_N) -> str:
    """Invert :func:`encode_units`; also accepts the sequence read backwards.

    Thicknesses may be measured (not exact): markers are the layers thicker than
    ``(M + N) / 2``; bits come from the ratios of the layers between them.
    """
    check_parameters(M, N)
    if len(units) < 5:
        raise LayerCodeError(f"too few layers to hold a string ({len(units)})")
    cut = (M + N) / 2
    if not (units[0] >= cut and units[-1] >= cut):
        raise LayerCodeError("a copy must start and end with a thick marker layer")
    inner = units[1:-1]
    if any(u >= cut for u in inner):
        raise LayerCodeError("a marker layer inside the string: it holds more than one copy")
    bits = frame_from_pair_bits(bits_from_units(inner, M))
    if bits is None:
        raise LayerCodeError("the layers between the markers are not framed by the guard bits 0 … 1")
    return bits


def lemma1_bounds(T: int, M: float = DEFAULT_M, N: float = DEFAULT_N) -> tuple[float, float]:
    """Lemma 1: (lower, upper) thickness, in units of h, of a copy holding T bits."""
    if T < 1:
        raise LayerCodeError(f"a string holds at least one bit (got {T})")
    return (2 * N + 2 + T + M, 2 * N + 3 + T * M)


def capacity_bits(D: float, h: float, M: float = DEFAULT_M, N: float = DEFAULT_N) -> int:
    """Bits that a height D surely holds at baseline h: the largest T with upper bound ≤ D/h.

    This is the exact worst case of Lemma 1 (every bit pattern fits), so it is never more than
    the paper's ``ceil(D/(hM) - (2N+3)/M)``.
    """
    if h <= 0 or D <= 0:
        raise LayerCodeError(f"height and h must be positive (got D = {D}, h = {h})")
    T = math.floor((D / h - (2 * N + 3)) / M + 1e-9)
    return max(T, 0)


def max_h(D: float, T: int, M: float = DEFAULT_M, N: float = DEFAULT_N) -> float:
    """Largest h at which any T-bit string fits once in a height D (from Lemma 1's upper bound)."""
    return D / lemma1_bounds(T, M, N)[1]
