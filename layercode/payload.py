"""Payload framing: an integer ID <-> the bit string the codec carries (standard library only).

Layout, most significant bit first: ``<id bits> <CRC bits> <Reed–Solomon parity>``.

- ``check`` is a CRC over the ID bits, MSB first, no reflection, initial value 0 and its
  result inverted in part (``xorout``): ``crc8`` is CRC-8/I-432-1 (ITU I.432.1, the ATM header
  check: poly 0x07, xorout 0x55), ``crc16`` CRC-16/GSM (poly 0x1021, xorout 0xFFFF), ``crc4``
  poly 0x3 with xorout 0xF. Without the xorout a string cut short by k zero bits (a reader
  that lost the last layers) would still pass, as would one lengthened by zeros: the cut
  string of a CRC codeword ending in k zeros is a codeword, so a string cut by k bits would
  pass one time in 2^k instead of 2^width. The initial value 0 keeps leading zeros harmless:
  an ID read with fewer leading zero bits is the same ID.
- ``ecc_symbols`` adds that many Reed–Solomon parity symbols over GF(16) (4-bit symbols,
  primitive polynomial x^4 + x + 1). The message (ID + CRC) is split into 4-bit symbols from
  the most significant end, left-padded with zero bits; ``ecc_symbols = 2t`` corrects ``t``
  symbol errors. At most 15 symbols (60 bits) per codeword.
  RS parity is linear too: without a CRC a word cut by a zero symbol (4 bits) still passes,
  so keep a CRC with it (the default).
- ``raw`` (``check="none"``, no ECC) is the authors' layout: the ID bits alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from layercode.errors import LayerCodeError

CRCS = {"crc4": (4, 0x3, 0xF), "crc8": (8, 0x07, 0x55), "crc16": (16, 0x1021, 0xFFFF)}  # width, poly, xorout
CHECKS = ("none", *CRCS)
MAX_ID_BITS = 128  # far beyond what fits on a part; keeps typos like --bits 240000 cheap


@dataclass(frozen=True)
class PayloadFormat:
    """How an ID is framed: ``bits`` ID bits, a CRC ``check`` and ``ecc_symbols`` RS parity symbols."""

    bits: int = 24
    check: str = "crc8"
    ecc_symbols: int = 0

    def __post_init__(self):
        if not isinstance(self.bits, int) or self.bits < 1:
            raise LayerCodeError(f"the ID needs at least 1 bit (got {self.bits})", "e.g. --bits 24")
        if self.bits > MAX_ID_BITS:
            raise LayerCodeError(f"{self.bits} ID bits is more than a printed tag can hold (at most {MAX_ID_BITS})",
                                 "24 bits give 16.7 million IDs; e.g. --bits 24")
        if self.check not in CHECKS:
            raise LayerCodeError(f"unknown check {self.check!r}", f"use one of {', '.join(CHECKS)}")
        if self.ecc_symbols < 0 or self.ecc_symbols % 2:
            raise LayerCodeError(
                f"ecc_symbols must be an even number ≥ 0 (got {self.ecc_symbols})",
                "2 parity symbols correct one 4-bit symbol error",
            )
        if self.ecc_symbols and _message_symbols(self) + self.ecc_symbols > 15:
            raise LayerCodeError(
                f"a Reed–Solomon codeword over GF(16) holds at most 15 symbols; "
                f"{_message_symbols(self)} message + {self.ecc_symbols} parity symbols do not fit",
                "use fewer ID bits or parity symbols",
            )

    @classmethod
    def raw(cls, bits: int = 24) -> "PayloadFormat":
        return cls(bits=bits, check="none", ecc_symbols=0)

    @property
    def is_raw(self) -> bool:
        return self.check == "none" and self.ecc_symbols == 0

    def to_dict(self) -> dict:
        return {"bits": self.bits, "check": self.check, "ecc_symbols": self.ecc_symbols}


@dataclass(frozen=True)
class PayloadResult:
    """A decoded payload: ``id`` (None when the check failed), ``check``, symbols corrected,
    and ``blank``: the bits hold no 1 (see :func:`decode_payload`)."""

    id: int | None
    check: str  # "ok", "failed" or "none"
    corrected: int = 0
    blank: bool = False


def crc_bits(fmt: PayloadFormat) -> int:
    return CRCS[fmt.check][0] if fmt.check in CRCS else 0


def _message_symbols(fmt: PayloadFormat) -> int:
    return -(-(fmt.bits + crc_bits(fmt)) // 4)


def total_bits(fmt: PayloadFormat) -> int:
    """Length of the framed bit string."""
    return fmt.bits + crc_bits(fmt) + 4 * fmt.ecc_symbols


def crc(value: int, nbits: int, check: str) -> int:
    """CRC of the ``nbits``-bit number ``value`` (MSB first)."""
    width, poly, xorout = CRCS[check]
    top = 1 << (width - 1)
    mask = (1 << width) - 1
    reg = 0
    for i in range(nbits - 1, -1, -1):
        bit = (value >> i) & 1
        feedback = bool(reg & top) ^ bit
        reg = (reg << 1) & mask
        if feedback:
            reg ^= poly
    return reg ^ xorout


def _to_bits(value: int, width: int) -> str:
    return format(value, f"0{width}b") if width else ""


def encode_payload(value: int, fmt: PayloadFormat = PayloadFormat()) -> str:
    """The framed bit string (MSB first) of ``value``."""
    if not isinstance(value, int) or value < 0:
        raise LayerCodeError(f"the ID must be a non-negative integer (got {value!r})", "e.g. --id 1234")
    if value == 0:  # zeros in the raw layout and with RS parity alone; a CRC does not vouch for an empty ID
        raise LayerCodeError("ID 0 frames to bits of 0 only: coding layers all of one thickness, "
                             "which a print without a tag shows too", "use an ID of 1 or more")
    if value >= 1 << fmt.bits:
        need = value.bit_length()
        raise LayerCodeError(
            f"ID {value} needs {need} bits but the tag has {fmt.bits}", f"use --bits {need} or more"
        )
    bits = _to_bits(value, fmt.bits)
    if fmt.check != "none":
        bits += _to_bits(crc(value, fmt.bits, fmt.check), crc_bits(fmt))
    if fmt.ecc_symbols:
        symbols = _symbols(bits, _message_symbols(fmt))
        parity = rs_parity(symbols, fmt.ecc_symbols)
        bits += "".join(_to_bits(s, 4) for s in parity)
    return bits


def decode_payload(bits: str, fmt: PayloadFormat = PayloadFormat()) -> PayloadResult:
    """Read an ID back; corrects symbol errors when the format carries Reed–Solomon parity.

    A string without a 1 — coding layers all of one thickness, as a print without a tag
    shows — is no ID (``blank``, check "failed"): RS parity passes it at every length, and no
    ID frames to it (:func:`encode_payload`).
    """
    if len(bits) != total_bits(fmt) or any(c not in "01" for c in bits):
        raise LayerCodeError(
            f"expected {total_bits(fmt)} bits for {fmt.bits} ID bits with check {fmt.check} "
            f"and {fmt.ecc_symbols} parity symbols, got {len(bits)}"
        )
    if "1" not in bits:
        return PayloadResult(None, "failed", blank=True)
    corrected = 0
    message = bits[: fmt.bits + crc_bits(fmt)]
    if fmt.ecc_symbols:
        k = _message_symbols(fmt)
        pad = 4 * k - len(message)
        word = _symbols(message, k) + _symbols(bits[len(message):], fmt.ecc_symbols)
        fixed = rs_correct(word, fmt.ecc_symbols)
        if fixed is None or (pad and fixed[0] >> (4 - pad)):
            return PayloadResult(None, "failed")
        corrected = sum(a != b for a, b in zip(word, fixed))
        message = "".join(_to_bits(s, 4) for s in fixed[:k])[pad:]
        if "1" not in message:  # corrected to the all-zero codeword
            return PayloadResult(None, "failed", corrected, blank=True)
    value = int(message[: fmt.bits], 2)
    if fmt.check == "none":
        return PayloadResult(value, "ok" if fmt.ecc_symbols else "none", corrected)
    stored = int(message[fmt.bits:], 2)
    if crc(value, fmt.bits, fmt.check) != stored:
        return PayloadResult(None, "failed", corrected)
    return PayloadResult(value, "ok", corrected)


def formats_for_length(length: int, check: str = "crc8", ecc_symbols: int = 0) -> PayloadFormat | None:
    """The format with the given check and parity whose framed length is ``length``, if any."""
    id_bits = length - (CRCS[check][0] if check in CRCS else 0) - 4 * ecc_symbols
    if id_bits < 1:
        return None
    try:
        return PayloadFormat(bits=id_bits, check=check, ecc_symbols=ecc_symbols)
    except LayerCodeError:
        return None


def format_for(length: int, bits: int | None = None, check: str = "crc8",
               ecc_symbols: int = 0) -> PayloadFormat | None:
    """The format a framed string of ``length`` bits is read with: the hinted one (``bits``
    ID bits) when its framed length is ``length``, without a hint the format of that length
    (:func:`formats_for_length`); None when there is none."""
    if bits is None:
        return formats_for_length(length, check, ecc_symbols)
    fmt = PayloadFormat(bits=bits, check=check, ecc_symbols=ecc_symbols)
    return fmt if total_bits(fmt) == length else None


def _symbols(bits: str, count: int) -> list[int]:
    bits = bits.rjust(4 * count, "0")
    return [int(bits[i : i + 4], 2) for i in range(0, len(bits), 4)]


# --- Reed–Solomon over GF(16) -----------------------------------------------------------------

_EXP = [0] * 30
_LOG = [0] * 16
_x = 1
for _i in range(15):
    _EXP[_i] = _EXP[_i + 15] = _x
    _LOG[_x] = _i
    _x <<= 1
    if _x & 0x10:
        _x ^= 0x13
del _x, _i


def _mul(a: int, b: int) -> int:
    return 0 if a == 0 or b == 0 else _EXP[_LOG[a] + _LOG[b]]


def _div(a: int, b: int) -> int:
    if b == 0:
        raise ZeroDivisionError("GF(16) division by zero")
    return 0 if a == 0 else _EXP[(_LOG[a] - _LOG[b]) % 15]


def _poly_eval(poly: list[int], x: int) -> int:
    """Evaluate a polynomial given highest degree first."""
    y = 0
    for c in poly:
        y = _mul(y, x) ^ c
    return y


def _generator(nsym: int) -> list[int]:
    g = [1]
    for i in range(nsym):
        root = _EXP[i]
        nxt = g + [0]
        for j, c in enumerate(g):
            nxt[j + 1] ^= _mul(c, root)
        g = nxt
    return g


def rs_parity(message: list[int], nsym: int) -> list[int]:
    """Systematic RS parity symbols (highest degree first) for ``message`` symbols."""
    gen = _generator(nsym)
    rem = list(message) + [0] * nsym
    for i in range(len(message)):
        coef = rem[i]
        if coef:
            for j in range(1, len(gen)):
                rem[i + j] ^= _mul(gen[j], coef)
    return rem[len(message):]


def rs_correct(word: list[int], nsym: int) -> list[int] | None:
    """Correct up to nsym/2 symbol errors (Berlekamp–Massey + Chien + Forney); None if it cannot."""
    n = len(word)
    synd = [_poly_eval(word, _EXP[i]) for i in range(nsym)]
    if not any(synd):
        return list(word)
    # Berlekamp–Massey, polynomials lowest degree first.
    sigma, prev = [1], [1]
    length, shift, last = 0, 1, 1
    for k in range(nsym):
        delta = synd[k]
        for i in range(1, length + 1):
            if i < len(sigma):
                delta ^= _mul(sigma[i], synd[k - i])
        if delta == 0:
            shift += 1
            continue
        scale = _div(delta, last)
        candidate = sigma + [0] * max(0, len(prev) + shift - len(sigma))
        for i, c in enumerate(prev):
            candidate[i + shift] ^= _mul(scale, c)
        if 2 * length <= k:
            prev, length, last, shift = sigma, k + 1 - length, delta, 1
        else:
            shift += 1
        sigma = candidate
    while len(sigma) > 1 and sigma[-1] == 0:
        sigma.pop()
    errors = len(sigma) - 1
    if errors * 2 > nsym:
        return None
    # Chien search: position p (0 = last symbol) is an error where sigma(alpha^-p) = 0.
    positions = [p for p in range(n) if _poly_eval(sigma[::-1], _EXP[(15 - p) % 15]) == 0]
    if len(positions) != errors:
        return None
    # Forney: omega = (S * sigma) mod x^nsym, lowest degree first.
    omega = [0] * nsym
    for i, s in enumerate(synd):
        for j, c in enumerate(sigma):
            if i + j < nsym:
                omega[i + j] ^= _mul(s, c)
    deriv = [sigma[i] if i % 2 else 0 for i in range(1, len(sigma))]
    fixed = list(word)
    for p in positions:
        x_inv = _EXP[(15 - p) % 15]
        num = _poly_eval(omega[::-1], x_inv)
        den = _poly_eval(deriv[::-1], x_inv)
        if den == 0:
            return None
        # With roots alpha^0..alpha^(nsym-1) (fcr = 0) the magnitude is X * omega / sigma'.
        fixed[n - 1 - p] ^= _mul(_EXP[p % 15], _div(num, den))
    if any(_poly_eval(fixed, _EXP[i]) for i in range(nsym)):
        return None
    return fixed
