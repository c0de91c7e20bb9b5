import random

import pytest
from hypothesis import assume, given, strategies as st

from layercode.errors import LayerCodeError
from layercode.payload import PayloadFormat, crc, decode_payload, encode_payload, formats_for_length, total_bits


@st.composite
def formats(draw):
    check = draw(st.sampled_from(["none", "crc4", "crc8", "crc16"]))
    bits = draw(st.integers(min_value=1, max_value=40))
    ecc = draw(st.sampled_from([0, 2, 4]))
    try:
        return PayloadFormat(bits=bits, check=check, ecc_symbols=ecc)
    except LayerCodeError:
        assume(False)


@given(formats(), st.data())
def test_round_trip(fmt, data):
    value = data.draw(st.integers(min_value=1, max_value=(1 << fmt.bits) - 1))
    bits = encode_payload(value, fmt)
    assert len(bits) == total_bits(fmt)
    result = decode_payload(bits, fmt)
    assert result.id == value
    assert result.check == ("none" if fmt.is_raw else "ok")


def test_raw_is_the_authors_layout():
    # 24 bits, most significant bit first, no check bits
    assert encode_payload(10061258, PayloadFormat.raw(24)) == format(10061258, "024b")
    assert decode_payload(format(11065032, "024b"), PayloadFormat.raw(24)).id == 11065032


@given(formats())
def test_id_0_and_strings_without_a_1_are_no_tag(fmt):
    """ID 0 frames to zeros in the raw layout and with RS parity alone: coding layers of one
    thickness, as an untagged print shows. It is refused when encoding in every format, and a
    string of zeros decodes to no ID."""
    with pytest.raises(LayerCodeError, match="ID of 1 or more"):
        encode_payload(0, fmt)
    result = decode_payload("0" * total_bits(fmt), fmt)
    assert result.blank and result.id is None and result.check == "failed"


def test_a_word_corrected_to_zeros_is_no_tag():
    fmt = PayloadFormat(bits=8, check="crc8", ecc_symbols=2)
    near_zero = "0" * (total_bits(fmt) - 2) + "11"  # one symbol away from the zero codeword
    result = decode_payload(near_zero, fmt)
    assert result.blank and result.id is None
    assert not decode_payload(encode_payload(1, fmt), fmt).blank


def test_known_crc_values():
    """The catalogued check values (CRC of the ASCII bytes "123456789"): CRC-8/I-432-1 0xA1,
    CRC-16/GSM 0xCE3C."""
    check = int.from_bytes(b"123456789", "big")
    assert crc(check, 72, "crc8") == 0xA1
    assert crc(check, 72, "crc16") == 0xCE3C


@given(st.sampled_from(["crc4", "crc8", "crc16"]), st.integers(min_value=4, max_value=40), st.data())
def test_a_string_cut_short_or_lengthened_by_zeros_fails_the_check(check, bits, data):
    """A reader that loses the last k bits of a string (or reads k more zero bits) frames it at
    another length: for k up to 3 (crc4), 6 (crc8) or 11 (crc16) the CRC refuses it, whatever
    the ID (beyond, a cut string passes about as often as a random one). Without the xorout
    the cut string of a codeword ending in k zeros is a codeword: one in 2^k would pass."""
    fmt = PayloadFormat(bits=bits, check=check)
    value = data.draw(st.integers(min_value=1, max_value=(1 << bits) - 1))
    sure = {"crc4": 3, "crc8": 6, "crc16": 11}[check]
    k = data.draw(st.integers(min_value=1, max_value=min(sure, bits - 1)))
    framed = encode_payload(value, fmt)
    for other in (framed[:-k], framed + "0" * k):
        assert decode_payload(other, formats_for_length(len(other), check)).check == "failed"


@given(st.integers(min_value=1, max_value=(1 << 24) - 1), st.integers(min_value=0, max_value=31))
def test_crc_detects_any_single_bit_error(value, position):
    fmt = PayloadFormat(bits=24, check="crc8")
    bits = list(encode_payload(value, fmt))
    bits[position] = "1" if bits[position] == "0" else "0"
    assert decode_payload("".join(bits), fmt).check == "failed"


@given(st.integers(min_value=1, max_value=(1 << 24) - 1), st.randoms(use_true_random=False))
def test_reed_solomon_corrects_two_symbols(value, rnd):
    fmt = PayloadFormat(bits=24, check="crc8", ecc_symbols=4)
    bits = list(encode_payload(value, fmt))
    for symbol in rnd.sample(range(len(bits) // 4), 2):
        for j in range(4):
            if rnd.random() < 0.6:
                bits[4 * symbol + j] = "1" if bits[4 * symbol + j] == "0" else "0"
    result = decode_payload("".join(bits), fmt)
    assert result.id == value and result.check == "ok"


def test_reed_solomon_beyond_capacity_is_never_silently_accepted():
    fmt = PayloadFormat(bits=24, check="crc8", ecc_symbols=2)
    rnd = random.Random(4)
    wrong = 0
    for _ in range(500):
        value = rnd.getrandbits(24)
        bits = list(encode_payload(value, fmt))
        for symbol in rnd.sample(range(len(bits) // 4), 3):
            bits[4 * symbol] = "1" if bits[4 * symbol] == "0" else "0"
        result = decode_payload("".join(bits), fmt)
        wrong += result.id is not None and result.id != value
    assert wrong <= 5  # the CRC catches what RS miscorrects (≈1/256 slips through)


def test_id_too_large():
    with pytest.raises(LayerCodeError, match="needs 25 bits"):
        encode_payload(1 << 24, PayloadFormat(bits=24))


def test_formats_for_length():
    assert formats_for_length(32) == PayloadFormat(bits=24, check="crc8")
    assert formats_for_length(24, check="none") == PayloadFormat.raw(24)
    assert formats_for_length(8) is None


@pytest.mark.parametrize("kwargs", [dict(bits=0), dict(check="md5"), dict(ecc_symbols=3), dict(bits=60, ecc_symbols=4)])
def test_bad_formats(kwargs):
    with pytest.raises(LayerCodeError):
        PayloadFormat(**kwargs)


def test_format_for_a_length_with_and_without_a_hint():
    from layercode.payload import format_for

    hinted = PayloadFormat(bits=24, check="crc8")
    assert format_for(32, 24, "crc8") == hinted
    assert format_for(31, 24, "crc8") is None          # the hint fixes the length
    assert format_for(32, None, "crc8") == hinted        # without one the length gives the format
    assert format_for(8, None, "crc8") is None           # no ID bits left beside the CRC
    assert format_for(24, None, "none").is_raw
