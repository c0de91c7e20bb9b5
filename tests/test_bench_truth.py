"""The truth-told searches of bench_truth find a drawn code in each reader's measurements,
and do not find another code there."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from layercode import bench_truth, codec
from layercode.decode import decode_image, photo_from_array
from layercode.decode.scan import scan_decode

CODE = "100111111010001100111110"
OTHER = "101000011110001100011100"  # same length, 12 bits apart
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper"


def striped_photo(bits: str, h_px: float = 5.0, copies: int = 2, size: int = 520) -> np.ndarray:
    """Level stripes of ``copies`` copies of ``bits`` (copies sharing markers), tilted 15°,
    lightly shaded, on black."""
    units: list[float] = []
    for _ in range(copies):
        units += codec.encode_units(bits)[:-1]
    units.append(codec.DEFAULT_N)
    edges = np.concatenate([[0], np.cumsum(units)]) * h_px
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    t = np.deg2rad(15.0)
    u = (yy - size / 2) * np.cos(t) - (xx - size / 2) * np.sin(t) + edges[-1] / 2
    layer = np.searchsorted(edges, u, side="right") - 1
    inside = (layer >= 0) & (layer < len(units)) & (np.abs(xx - size / 2) < size * 0.4)
    colour = np.where((layer % 2 == 0)[..., None], [205.0, 95, 95], [95.0, 105, 150])
    shade = 1.0 - 0.2 * (xx / size)
    img = colour * shade[..., None] + np.random.default_rng(0).normal(0, 1.5, colour.shape)
    img[~inside] = 0
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def measured():
    photo = photo_from_array(striped_photo(CODE))
    detail = decode_image(photo, bits=24, check="none", keep_detail=True).detail
    scanned: dict = {}
    scan_decode(photo, bits=24, check="none", detail=scanned)
    return detail, scanned


def test_the_graph_holds_the_drawn_code_and_not_another(measured):
    detail, _ = measured
    graph, starts, log_m = detail["graph"], detail["starts"], detail["rule"].log_m
    right = bench_truth.right_paths(graph, starts, log_m, codec.encode_units(CODE))
    assert right.starts >= 2 and right.deepest == right.layers == 29
    other = bench_truth.right_paths(graph, starts, log_m, codec.encode_units(OTHER))
    assert other.starts == 0 and other.deepest < 29


def test_the_profiles_hold_the_drawn_code_and_not_another(measured):
    _, scanned = measured
    runs, log_m = scanned["runs"], scanned["log_m"]
    right = bench_truth.right_windows(runs, log_m, codec.encode_units(CODE))
    assert right.rows >= 3 and right.best < 0.25
    other = bench_truth.right_windows(runs, log_m, codec.encode_units(OTHER))
    assert other.rows == 0 and other.best > bench_truth.TOLERANCE


def test_a_crease_is_fitted_as_two_trends():
    # one copy whose layers are 2.5x wider past layer 12 (a second face seen at another angle)
    units = codec.encode_units(CODE)
    widths = np.array(units, float) * 4.0
    widths[12:] *= 2.5
    runs = bench_truth.Runs(widths, np.arange(len(widths), dtype=float), np.array([0, len(widths)]))
    log_m = np.log(2.0)
    assert bench_truth.right_windows(runs, log_m, units).rows == 1
    assert bench_truth.right_windows(runs, log_m, units, min_part=len(units)).rows == 0  # one trend only


def test_the_bench_reports_each_render(capsys):
    if not (DATA / "renders" / "successful").is_dir():
        pytest.skip(f"{DATA} is absent (the authors' renders)")
    assert bench_truth.main(["--sets", "successful"]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("  ")]
    assert len(lines) == len(list((DATA / "renders" / "successful").glob("*.png")))
    # every render read right has the right string somewhere in its measurements
    for line in lines:
        starts = re.search(r"graph +(\d+) starts", line)
        rows = re.search(r"profiles +(\d+) rows", line)
        held = int(starts.group(1)) if starts else 0, int(rows.group(1)) if rows else 0
        if " right " in line:
            assert max(held) > 0, line
    assert any(" right " in line for line in lines)
