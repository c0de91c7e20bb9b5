"""The benchmark tallies and the paper benchmark's per-set run."""

from pathlib import Path

import pytest

from layercode.benchstats import Tally, percentile
from layercode import bench_decode


def test_tally_counts_outcomes_and_splits_the_times():
    t = Tally("x")
    t.add(True, True, 0.1, candidate_right=True)
    t.add(True, False, 0.2)
    t.add(False, False, 0.5, candidate_right=True)
    t.add(False, False, 0.7)
    d = t.to_dict()
    assert (d["images"], d["correct"], d["misread"], d["refused"], d["candidate_right"]) == (4, 1, 1, 2, 2)
    assert d["median_found_s"] in (0.1, 0.2) and d["median_refused_s"] in (0.5, 0.7)
    assert d["p95_s"] == 0.7
    assert "1 misread" in t.line() and "refused" in t.line()


def test_percentile_of_nothing_is_nan():
    assert percentile([], 50) != percentile([], 50)
    assert percentile([3.0, 1.0, 2.0], 50) == 2.0


def test_run_set_reads_an_authors_render():
    folder = bench_decode.DATA / "renders" / "successful"
    files = sorted(folder.glob("10104559_*.png"))
    if not files:
        pytest.skip(f"the authors' renders are absent ({folder})")
    tally = bench_decode.run_set("successful", files, hint=True, verbose=False)
    assert (tally.total, tally.read, tally.misread) == (1, 1, 0)
    assert tally.candidate_right == 1 and len(tally.read_seconds) == 1


def test_tallies_merge():
    a, b = Tally("a"), Tally("b")
    a.add(True, True, 0.1)
    b.add(False, False, 0.3, candidate_right=True)
    b.add(True, False, 0.2)
    a.merge(b)
    assert (a.total, a.read, a.misread, a.refused, a.candidate_right) == (3, 1, 1, 1, 1)
    assert sorted(a.seconds) == [0.1, 0.2, 0.3] and a.refused_seconds == [0.3]


def test_line_of_a_set_with_nothing_refused():
    t = Tally("x")
    t.add(True, True, 0.25)
    assert "refused –" in t.line() and "250.0 ms" in t.line()


def test_noise_is_seeded_small_and_keeps_the_alpha():
    import numpy as np

    from layercode.decode import photo_from_array

    rgb = np.random.default_rng(5).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    rgb[:8] = 255  # clipped at the top, not wrapped round
    alpha = np.ones((64, 64), np.float32)
    photo = photo_from_array(rgb, alpha)
    a, b, c = (bench_decode.with_noise(photo, 1.0, seed) for seed in (0, 0, 1))
    assert np.array_equal(a.rgb, b.rgb) and not np.array_equal(a.rgb, c.rgb)
    assert a.alpha is photo.alpha and a.rgb.dtype == np.uint8 and np.array_equal(photo.rgb, rgb)
    change = a.rgb[8:].astype(int) - rgb[8:]
    assert 0.9 < change.std() < 1.15 and np.abs(change).max() <= 6
    assert a.rgb[:8].min() >= 248 and a.rgb[:8].max() == 255
    looked = photo.shrunk(0.5)  # the looks a decode keeps are not carried over to the noisy copy
    assert not np.array_equal(bench_decode.with_noise(photo, 1.0, 0).shrunk(0.5), looked)
    grey = bench_decode.with_noise(photo_from_array(rgb[..., 0]), 1.0, 0)
    assert grey.grey and (grey.rgb[..., 0] == grey.rgb[..., 2]).all() and not np.array_equal(grey.rgb[..., 0], rgb[..., 0])


def test_run_set_with_seeds_reads_each_image_that_many_times():
    folder = bench_decode.DATA / "renders" / "successful"
    files = sorted(folder.glob("10104559_*.png"))
    if not files:
        pytest.skip(f"the authors' renders are absent ({folder})")
    tally = bench_decode.run_set("successful", files, hint=True, verbose=False, noise=1.0, seeds=2)
    assert (tally.total, tally.read, tally.misread) == (2, 2, 0)
