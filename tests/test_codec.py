import math

import pytest
from hypothesis import given, strategies as st

from layercode import codec
from layercode.errors import LayerCodeError

bitstrings = st.text(alphabet="01", min_size=1, max_size=64)
ratios = st.sampled_from([(2.0, 4.0), (1.5, 4.0), (3.0, 6.0), (2.0, 5.0)])


def test_paper_example_units():
    # bit 0 keeps the thickness, bit 1 switches h <-> M·h; guard 1 then the end marker
    assert codec.encode_units("0110", M=2, N=4) == [4, 1, 1, 1, 2, 1, 1, 2, 4]


@given(bitstrings, ratios)
def test_round_trip(bits, mn):
    M, N = mn
    units = codec.encode_units(bits, M, N)
    assert codec.decode_units(units, M, N) == bits


@given(bitstrings, ratios)
def test_round_trip_read_backwards(bits, mn):
    M, N = mn
    units = codec.encode_units(bits, M, N)
    assert codec.decode_units(units[::-1], M, N) == bits


@given(bitstrings, st.floats(min_value=0.85, max_value=1.15), st.randoms(use_true_random=False))
def test_round_trip_with_measurement_noise(bits, scale, rnd):
    units = [u * scale * rnd.uniform(0.9, 1.1) for u in codec.encode_units(bits)]
    assert codec.decode_units(units) == bits


@given(bitstrings, ratios)
def test_lemma1_bounds_hold(bits, mn):
    M, N = mn
    lo, hi = codec.lemma1_bounds(len(bits), M, N)
    assert lo - 1e-9 <= codec.copy_units(bits, M, N) <= hi + 1e-9


@pytest.mark.parametrize("T", [1, 5, 24, 40])
def test_lemma1_bounds_are_tight(T):
    # all-zero data gives the lower bound (only the guard layer is thick) ...
    assert codec.copy_units("0" * T) == codec.lemma1_bounds(T)[0]
    # ... a leading 1 then zeros keeps every data layer thick: only the guard layer is thin
    assert codec.copy_units("1" + "0" * (T - 1)) == codec.lemma1_bounds(T)[1]


@given(st.floats(min_value=5, max_value=500), st.floats(min_value=0.05, max_value=2), ratios)
def test_capacity_fits_every_string(D, h, mn):
    M, N = mn
    T = codec.capacity_bits(D, h, M, N)
    if T:
        assert codec.lemma1_bounds(T, M, N)[1] * h <= D + 1e-6
    assert codec.lemma1_bounds(T + 1, M, N)[1] * h > D
    assert T <= max(0, math.ceil(D / (h * M) - (2 * N + 3) / M))


def test_frame_from_pair_bits_both_directions():
    assert codec.frame_from_pair_bits("0" + "1101" + "1") == "1101"
    assert codec.frame_from_pair_bits("1" + "1011" + "0") == "1101"
    assert codec.frame_from_pair_bits("0110") is None
    assert codec.frame_from_pair_bits("0000") is None
    assert codec.frame_from_pair_bits("01") is None


@pytest.mark.parametrize("M,N", [(1.0, 4.0), (0.5, 4.0), (2.0, 2.0), (3.0, 2.5)])
def test_bad_parameters_refused(M, N):
    with pytest.raises(LayerCodeError):
        codec.encode_units("01", M, N)


def test_bad_bits_refused():
    for bad in ("", "012", "abc"):
        with pytest.raises(LayerCodeError):
            codec.encode_units(bad)
