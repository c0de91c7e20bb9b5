"""Thin/thick level classification (layercode.decode.levels) against the paper's ratio rule."""

from __future__ import annotations

import math

import numpy as np

from layercode import codec
from layercode.decode.levels import split_at_jumps, two_levels

BITS = "100110010010001101110010"


def inner_units(bits: str) -> np.ndarray:
    return np.array(codec.encode_units(bits)[1:-1])  # the layers between the two markers


def pair_bits_from_levels(z: np.ndarray) -> str:
    return "".join("1" if a != b else "0" for a, b in zip(z[:-1], z[1:]))


def test_levels_on_a_drifting_width():
    units = inner_units(BITS)
    drift = np.exp(np.linspace(0.0, 0.6, len(units)))  # the face turns away: widths grow 1.8×
    y = np.log(3.0 * units * drift)
    z, margin, c = two_levels(y)
    assert list(z) == [int(u > 1.5) for u in units]
    assert abs(c - math.log(2)) < 0.05 and margin.min() > 0.8
    assert codec.frame_from_pair_bits(pair_bits_from_levels(z)) == BITS


def test_levels_survive_the_blur_that_flips_ratio_bits():
    """Three thin layers where blur shrinks the middle one to 1.0 px and widens its
    neighbours to 4.3 px (measured on an authors' JPEG): two ratio bits flip, no level does."""
    units = inner_units(BITS)
    widths = 3.2 * units
    run = next(i for i in range(1, len(units) - 1) if units[i - 1] == units[i] == units[i + 1] == 1.0)
    widths[run - 1], widths[run], widths[run + 1] = 4.3, 1.0, 4.3
    y = np.log(widths)
    ratio_bits = "".join("1" if abs(b - a) >= math.log(2) / 2 else "0" for a, b in zip(y[:-1], y[1:]))
    assert codec.frame_from_pair_bits(ratio_bits) != BITS  # the paper's rule misreads
    z, _, _ = two_levels(y)
    assert codec.frame_from_pair_bits(pair_bits_from_levels(z)) == BITS


def test_batch_equals_one_by_one_and_one_level_is_refused():
    rng = np.random.default_rng(1)
    rows = np.log(3.0 * np.stack([inner_units(BITS) * np.exp(rng.normal(0, 0.05, 27)) for _ in range(5)]))
    z, margin, c = two_levels(rows)
    for k in range(5):
        zk, mk, ck = two_levels(rows[k])
        assert (zk == z[k]).all() and np.allclose(mk, margin[k]) and math.isclose(ck, c[k])
    _, _, flat = two_levels(np.log(np.full(20, 3.0)) + rng.normal(0, 0.01, 20))
    assert not np.isfinite(flat)  # equal layers: no two levels


def test_rows_equal_one_by_one_bit_for_bit():
    rng = np.random.default_rng(2)
    for n in (4, 9, 27, 40):
        units = rng.choice([1.0, 2.0], (30, n))
        rows = np.log(3.0 * units * np.exp(rng.normal(0, 0.12, (30, n))))
        rows[0] = np.log(3.0) + rng.normal(0, 0.01, n)  # one level only
        rows[1] = np.log(3.0 * units[1]) + np.linspace(0, 0.7, n)  # a drift
        for order in (1, 2):
            z, margin, c = two_levels(rows, order)
            assert z.dtype == np.int8 and (order > 1 or not np.isfinite(c[0]))  # one level: no contrast
            for k in range(len(rows)):
                zk, mk, ck = two_levels(rows[k], order)
                assert np.array_equal(zk, z[k]) and np.array_equal(mk, margin[k], equal_nan=True)
                assert np.array_equal(ck, c[k], equal_nan=True)
    z, margin, c = two_levels(np.zeros((0, 5)))
    assert z.shape == (0, 5) and c.shape == (0,)


def _two_levels_reference(y: np.ndarray, order: int = 1, iterations: int = 8):
    """The first two_levels (K×n rows of one length, every row refitted every time, the
    normal equations summed from the whole design matrix): the faster one must equal it."""
    y = np.atleast_2d(np.asarray(y, np.float64))
    k, n = y.shape
    t = np.linspace(-1.0, 1.0, n)
    basis = np.stack([t ** p for p in range(order + 1)], 1)
    z = (y > np.median(y, axis=1, keepdims=True)).astype(np.float64)
    ridge = 1e-9 * np.eye(order + 2)
    for _ in range(iterations):
        design = np.concatenate([np.broadcast_to(basis, (k, n, order + 1)), z[..., None]], 2)
        gram = (design[:, :, :, None] * design[:, :, None, :]).sum(1) + ridge
        coef = np.linalg.solve(gram, (design * y[..., None]).sum(1)[..., None])[..., 0]
        c = coef[:, -1]
        trend = coef[:, 0:1] * basis[:, 0]
        for p in range(1, order + 1):
            trend = trend + coef[:, p:p + 1] * basis[:, p]
        new = (y - trend > c[:, None] / 2).astype(np.float64)
        if (new == z).all():
            break
        z = new
    both = z.any(1) & ~z.all(1)
    c = np.where(both & (c > 0.05), c, np.nan)
    margin = np.abs(y - trend - c[:, None] / 2) / (np.abs(c[:, None]) / 2)
    return z.astype(np.int8), margin, c


def test_rows_of_many_lengths_at_once_equal_the_reference_bit_for_bit():
    """Rows of lengths 2–129 in one call (``sizes``), of trend orders 0–2, some with one level,
    each against the reference alone; long rows alone too (K = 1 must not sum pairwise)."""
    rng = np.random.default_rng(11)
    for _ in range(150):
        order = int(rng.integers(0, 3))
        sizes = rng.integers(2, 130, size=rng.integers(1, 12))
        y = rng.normal(0, 5, (len(sizes), sizes.max()))  # (past each row's end: ignored)
        for r, m in enumerate(sizes):
            y[r, :m] = (rng.integers(0, 2, m) * rng.uniform(0.1, 1.5) + rng.normal(0, rng.uniform(0.01, 0.5), m)
                        + np.linspace(0, rng.normal(0, 0.5), m) ** (1 + order))
            if rng.random() < 0.05:
                y[r, :m] = y[r, 0]
        z, margin, c = two_levels(y, order, sizes=sizes)
        for r, m in enumerate(sizes.tolist()):
            zr, mr, cr = _two_levels_reference(y[r, :m], order)
            assert np.array_equal(z[r, :m], zr[0]) and not z[r, m:].any()
            assert np.array_equal(margin[r, :m], mr[0], equal_nan=True)
            assert np.array_equal(c[r], cr[0], equal_nan=True)
            alone = two_levels(y[r, :m], order)
            assert np.array_equal(alone[1], mr[0], equal_nan=True) and np.array_equal(alone[2], cr[0], equal_nan=True)


# the layers of the authors' failed render 10058439_18 along a streamline from the top
# cylinder onto the sphere (working px): the width doubles at the crease after layer 16
CREASE = [3.8, 3.3, 7.2, 6.8, 6.9, 3.4, 6.6, 6.7, 6.4, 3.2, 3.3, 6.2, 3.1, 6.2, 3.1, 3.1, 5.9,
          15.0, 6.9, 12.6, 12.0, 10.8, 10.4, 4.9, 10.0, 4.5, 8.9]


def test_a_crease_gets_a_fit_on_each_side():
    y, log_m = np.log(CREASE), math.log(1.985)
    truth = format(10058439, "024b")
    z, margin, c = two_levels(y[None])
    assert codec.frame_from_pair_bits(pair_bits_from_levels(z[0])) != truth  # one trend: two layers wrong
    z2, margin2, c2 = split_at_jumps(y[None], z, margin, c, log_m, jump=1.3)
    assert codec.frame_from_pair_bits(pair_bits_from_levels(z2[0])) == truth
    assert margin2.min() > 0.8 and abs(c2[0] - log_m) < 0.1
    assert (z == two_levels(y[None])[0]).all()  # the inputs are not changed


def test_the_profile_reader_reads_a_crease_with_a_fit_on_each_side():
    from layercode.decode import scan

    y, log_m = np.log(CREASE)[None], math.log(1.985)
    split = scan.read_levels(y, log_m)[0]
    assert split is not None and split[0] == format(10058439, "024b")
    one_trend = scan.read_levels(y, log_m, settings=scan.ScanSettings(jump=0))[0]
    assert one_trend is None or one_trend[0] != split[0]


def test_a_lone_wide_layer_is_no_crease():
    # a thick layer measured too wide beside a thin one (a JPEG's blur) jumps by more than M,
    # but the width does not change on one side of it: the string keeps its one trend
    units = inner_units(BITS)
    y = np.log(3.0 * units)
    y[17] = np.log(3.0 * 2.9)  # after a thin layer (16), before a thick one (18)
    assert np.flatnonzero(np.abs(np.diff(y)) > 1.3 * math.log(2)).tolist() == [16]
    z, margin, c = two_levels(y[None])
    z2, margin2, c2 = split_at_jumps(y[None], z, margin, c, math.log(2), jump=1.3)
    assert (z2 == z).all() and (margin2 == margin).all() and (c2 == c).all()
