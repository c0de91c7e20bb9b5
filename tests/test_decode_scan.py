"""The profile-scan reader (layercode.decode.scan) on numpy-drawn stripes and the authors' renders."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from layercode import codec
from layercode.decode.scan import fit_log_m, run_lengths, scan_decode, strings_in_runs
from layercode.payload import PayloadFormat, encode_payload

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper"
RED, BLUE = (205, 95, 90), (95, 110, 165)


def layer_edges(units: list[float], h: float, copies: int) -> np.ndarray:
    """Cumulative layer boundaries (px) of ``copies`` copies sharing their markers."""
    seq = list(units)
    for _ in range(copies - 1):
        seq += units[1:]
    return np.concatenate([[0.0], np.cumsum(seq) * h])


def stripes(units: list[float], *, h: float = 5.0, size: int = 380, angle_deg: float = 0.0, bend_px: float = 0.0,
            hole: bool = False, copies: int = 3, seed: int = 0):
    """(RGB uint8, alpha uint8): a disk of two-colour layers, layer thicknesses ``units`` × ``h`` px
    along the direction ``angle_deg``, bent by ``bend_px`` (a sine across the layers), with an
    optional hole. Drawn 3× supersampled (anti-aliased edges) plus noise."""
    ss = 3
    n = size * ss
    y, x = (np.mgrid[0:n, 0:n].astype(np.float64) + 0.5) / ss - size / 2
    a = math.radians(angle_deg)
    u = x * math.cos(a) + y * math.sin(a)
    v = -x * math.sin(a) + y * math.cos(a)
    u = u + bend_px * np.sin(2 * math.pi * v / (1.2 * size))
    edges = layer_edges(units, h, copies)
    u = u + edges[-1] / 2
    layer = np.searchsorted(edges, u) % 2
    rgb = np.where(layer[..., None] == 0, np.array(RED), np.array(BLUE)).astype(np.float32)
    rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    yy, xx = np.mgrid[0:size, 0:size] - size / 2
    inside = xx ** 2 + yy ** 2 < (0.46 * size) ** 2
    if hole:
        inside &= (xx - 0.05 * size) ** 2 + (yy + 0.08 * size) ** 2 > (0.09 * size) ** 2
    shade = 0.75 + 0.25 * (xx / size + 0.5)[..., None]
    rng = np.random.default_rng(seed)
    rgb = np.clip(rgb * shade + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)
    alpha = np.where(inside, 255, 0).astype(np.uint8)
    rgb[~inside] = 0
    return rgb, alpha


FMT = PayloadFormat(bits=8, check="crc8")
ID = 0xA7
BITS = encode_payload(ID, FMT)


@pytest.mark.parametrize("kwargs", [dict(), dict(angle_deg=35.0), dict(angle_deg=-70.0, bend_px=25.0),
                                    dict(angle_deg=20.0, hole=True)], ids=["straight", "rotated", "bent", "hole"])
def test_reads_synthetic_stripes(kwargs):
    rgb, alpha = stripes(codec.encode_units(BITS), **kwargs)
    res = scan_decode(rgb, alpha, bits=8, check="crc8")
    assert res is not None
    assert res.id == ID and res.bits == BITS and res.check == "ok"
    assert res.profiles >= 8 and 0 < res.confidence <= 1
    assert abs(res.M - 2.0) < 0.25


def test_finds_the_length_and_reads_reversed_order():
    units = codec.encode_units(BITS)[::-1]  # printed the other way up
    rgb, alpha = stripes(units, angle_deg=10.0)
    res = scan_decode(rgb, alpha)  # no length hint, default crc8
    assert res is not None and res.id == ID and res.bits == BITS
    assert max(res.lengths, key=res.lengths.get) == len(BITS)


def test_reads_m3_without_being_told():
    units = codec.encode_units(BITS, M=3.0, N=5.0)
    rgb, alpha = stripes(units, h=4.0, angle_deg=-25.0, copies=2)
    res = scan_decode(rgb, alpha, bits=8, N=5.0)
    assert res is not None and res.id == ID
    assert abs(res.M - 3.0) < 0.4


def test_refuses_stripes_without_markers():
    rng = np.random.default_rng(3)
    units = list(codec.data_units("".join(rng.choice(["0", "1"], 120))))
    rgb, alpha = stripes(units, copies=1)
    stages: dict = {}
    assert scan_decode(rgb, alpha, bits=8, stages=stages) is None
    assert stages["reason"]


def test_refuses_a_single_colour_disk():
    rgb, alpha = stripes([1.0] * 3, h=400.0, copies=1)
    stages: dict = {}
    assert scan_decode(rgb, alpha, stages=stages) is None
    assert stages["reason"]


def test_refuses_a_wrong_check():
    """The same stripes, told that the last 8 bits are a CRC of the wrong width: no answer."""
    bad = encode_payload(ID, FMT)[:-1] + ("1" if BITS[-1] == "0" else "0")  # CRC broken
    rgb, alpha = stripes(codec.encode_units(bad), angle_deg=15.0)
    assert scan_decode(rgb, alpha, bits=8, check="crc8") is None


def test_run_lengths_subpixel_and_speckle():
    x = np.arange(0, 60, 0.5)
    edges = np.array([3.3, 10.3, 17.8, 18.2, 30.1, 41.6])  # 17.8–18.2: a 0.4 px speck
    inside = np.searchsorted(edges, x) % 2
    profile = np.convolve(inside.astype(float), np.ones(3) / 3, mode="same")
    lengths, _ = run_lengths(profile, step_px=0.5, min_run_px=1.0)
    np.testing.assert_allclose(lengths, [7.0, 19.8, 11.5], atol=0.3)


def test_mixture_and_strings_on_exact_runs():
    units = codec.encode_units(BITS)
    rng = np.random.default_rng(0)
    seq = np.array(units + units[1:]) * 6 * np.exp(rng.normal(0, 0.03, 2 * len(units) - 1))
    ratios = np.abs(np.diff(np.log(np.tile(seq, 5))))
    log_m = fit_log_m(ratios, math.log(4))
    assert log_m is not None and abs(log_m - math.log(2)) < 0.1
    found = strings_in_runs(seq, log_m, math.log(4))
    assert [s for s, _, _ in found] == [BITS, BITS]
    assert strings_in_runs(seq[::-1], log_m, math.log(4))[0][0] == BITS


@pytest.mark.skipif(not (DATA / "renders" / "successful").is_dir(), reason="the paper data is absent")
def test_never_misreads_the_successful_renders():
    from layercode.decode.io import read_photo

    files = sorted((DATA / "renders" / "successful").glob("*.png"))
    if not files:
        pytest.skip("the paper renders are absent")
    for f in files:
        res = scan_decode(read_photo(f), bits=24, check="none")
        assert res is None or res.id == int(f.stem.split("_")[0]), f.name


def test_read_tag_asks_the_graph_decoder_only_where_the_scan_abstains(monkeypatch):
    import layercode.decode.readers as readers
    from layercode.decode.io import photo_from_array
    from layercode.decode.result import DecodeResult

    rgb, alpha = stripes(codec.encode_units(BITS), angle_deg=35.0)
    photo = photo_from_array(rgb, alpha)
    calls = []
    refused = DecodeResult(found=False, reason="graph refused (forced by the test)", seconds=0.01)

    def fake_graph(photo, **kw):
        calls.append(kw)
        return refused

    monkeypatch.setattr(readers, "decode_image", fake_graph)
    assert readers.read_tag(photo, "graph", bits=8, check="crc8") is refused
    assert len(calls) == 1
    both = readers.read_tag(photo, "both", bits=8, check="crc8", keep_detail=True)
    assert both.found and both.id == ID and both.check == "ok"
    assert both.stages["reader"] == "scan" and len(calls) == 1  # the graph decoder was not asked
    assert both.format == FMT.to_dict()
    lines = both.detail["profile_lines"]
    assert lines and all(line.shape[1] == 2 for line in lines)
    assert all((line >= 0).all() and (line < 380).all() for line in lines)  # photo pixels
    scan_only = readers.read_tag(photo, "scan", bits=8, check="crc8")
    assert scan_only.found and scan_only.id == ID and len(calls) == 1
    # a scan refusal (wrong check width) hands over to the graph decoder
    handed = readers.read_tag(photo, "both", bits=12, check="crc8")
    assert not handed.found and len(calls) == 2 and handed.reason == refused.reason
    assert handed.stages["scan"]["reason"]


def test_read_tag_keeps_the_refusal_when_the_scan_refuses_too():
    from layercode.decode.io import photo_from_array
    from layercode.decode.readers import read_tag

    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 255, (200, 200, 3), dtype=np.uint8)
    result = read_tag(photo_from_array(rgb, np.full((200, 200), 255, np.uint8)), "both")
    assert not result.found and result.reason and "scan" in result.stages


def test_two_refused_readings_of_the_same_bits_are_taken_together(monkeypatch):
    import layercode.decode.readers as readers
    from layercode.decode.io import photo_from_array
    from layercode.decode.result import DecodeResult

    photo = photo_from_array(np.zeros((50, 50, 3), np.uint8))
    broken = BITS[:-1] + ("1" if BITS[-1] == "0" else "0")  # the CRC no longer matches

    def run(graph_bits, scan_bits, scan_margin):
        monkeypatch.setattr(readers, "decode_image", lambda photo, **kw: DecodeResult(
            False, bits=graph_bits, reason="graph refused (forced)", confidence=0.4))
        monkeypatch.setattr(readers, "_scan", lambda photo, options: (None, {
            "voted": scan_bits, "margin": scan_margin, "reason": "scan refused (forced)"}))
        return readers.read_tag(photo, "both", bits=8, check="crc8")

    agreed = run(BITS, BITS, 0.5)
    assert agreed.found and agreed.id == ID and agreed.check == "ok"
    assert agreed.stages["reader"] == "both agreeing"
    assert agreed.format == FMT.to_dict()
    assert not run(BITS, BITS, readers.AGREEING_MARGIN - 0.01).found  # the scan's vote too weak
    assert not run(BITS, BITS[::-1], 0.5).found                        # they disagree
    assert not run(broken, broken, 0.5).found                          # they agree on a failed check
    assert not run("", "", 0.5).found
