"""The profile-scan reader (layercode.decode.scan) on numpy-drawn stripes and the authors' renders."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from layercode import codec
from layercode.decode import profiles as prof
from layercode.decode import scan, walk
from layercode.decode.profiles import run_lengths
from layercode.decode.scan import fit_log_m, scan_decode, strings_in_runs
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
    span = layer_edges(units, 4.0, 2)[-1]  # both copies within the disk (0.92 of the size), whatever the code
    rgb, alpha = stripes(units, h=4.0, angle_deg=-25.0, copies=2, size=int(span / 0.8))
    res = scan_decode(rgb, alpha, bits=8, N=5.0)
    assert res is not None and res.id == ID
    assert abs(res.M - 3.0) < 0.4


def test_reads_past_a_layer_widened_like_a_marker_with_the_length_given():
    # a face parallel to the layers (the top of a step) widens the layer it shows: a thick
    # layer of every copy drawn 4 h splits the strings; with the length and check bits a
    # matched pair may hold it
    units = list(codec.encode_units(BITS))
    for at in (3, 8, 10):
        assert units[at] == 2.0
        rgb, alpha = stripes(units[:at] + [4.0] + units[at + 1:], angle_deg=10.0)
        res = scan_decode(rgb, alpha, bits=8)
        assert res is not None and res.id == ID and res.bits == BITS
        assert scan_decode(rgb, alpha, bits=8, settings=scan.ScanSettings(ledges=0)) is None
        assert scan_decode(rgb, alpha, bits=len(BITS), check="none") is None  # raw: nothing vouches


def test_marker_pairs_through_a_marker():
    log_m, log_n = math.log(2.0), math.log(4.0)
    above = np.zeros(60)
    above[[0, 20, 33, 53]] = log_n
    offsets = np.array([0, 60])
    _, i, j = scan.marker_pairs_rows(above, offsets, log_m, log_n, data_bits=29)
    assert list(zip(i, j)) == []
    _, i, j = scan.marker_pairs_rows(above, offsets, log_m, log_n, data_bits=29, through=1)
    assert list(zip(i, j)) == [(0, 33), (20, 53)]


def test_a_checked_vote_read_exactly_at_many_sites_needs_only_a_majority():
    """The upper 55 % of the disk printed right, the rest with one thick layer printed thin:
    the vote passes CRC-8 and 6 sites read it exactly, but two bits are contested (their
    majority under the 0.6 asked of raw bits). With passing check bits and ≥ 6 exact sites a
    strict majority is enough."""
    from dataclasses import replace

    units = list(codec.encode_units(BITS))
    misprinted = units[:10] + [1.0] + units[11:]
    assert units[10] == 2.0
    right, alpha = stripes(units)
    wrong, _ = stripes(misprinted)
    rgb = right.copy()
    rgb[int(0.55 * len(rgb)):] = wrong[int(0.55 * len(rgb)):]
    stages: dict = {}
    result = scan_decode(rgb, alpha, stages=stages)
    assert result is not None, stages.get("reason")
    assert result.id == ID and result.check == "ok" and result.exact >= 6 and 0.5 < stages["agreement"] < 0.6
    assert scan_decode(rgb, alpha, settings=replace(scan.ScanSettings(), checked_agreement=0.6)) is None


def test_thin_layers_keep_three_pixels_where_most_layers_are_thick():
    """M = 3 stripes of a code with more thick layers than thin: the median stripe is a
    thick one (12 px), and scaling it to 6 px would leave the thin layers 2 px wide; the
    scale keeps the narrowest quarter at min_thin_px (3 px) instead."""
    from dataclasses import replace

    from layercode.decode.io import photo_from_array

    units = codec.encode_units(BITS, M=3.0, N=5.0)
    assert units.count(3.0) > units.count(1.0)
    rgb, alpha = stripes(units, h=4.0, copies=2, size=500)
    got = scan.stripe_value(photo_from_array(rgb, alpha))
    plain = scan.stripe_value(photo_from_array(rgb, alpha), replace(scan.ScanSettings(), min_thin_px=0.0))
    scale, median_scale = got[3], plain[3]
    assert median_scale * 4.0 < 2.5  # the median's scale alone
    assert scale * 4.0 >= 3.0 - 1e-9


def test_a_thick_layer_is_no_marker_with_m3():
    """With M = 3 and N = 5 a marker stands out from a thick layer by log 5/3 only: the
    hinted pairs' looser cut comes off that step, not off log M, which would take two thick
    layers 20 runs apart for a string's markers."""
    log_m, log_n = math.log(3.0), math.log(5.0)
    above = np.zeros(50)
    above[[0, 20]] = log_n
    above[[25, 45]] = log_m
    assert scan.marker_pairs(above, log_m, log_n, data_bits=16) == [(0, 20)]
    above[[25, 45]] = (log_m + log_n) / 2 - 0.1 * math.log(5 / 3)  # markers measured a little thin: paired
    assert scan.marker_pairs(above, log_m, log_n, data_bits=16) == [(0, 20), (25, 45)]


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
    # two copies and the next one's first layers, as the pattern repeats along the print: a
    # profile ending right at a marker after thick layers sees only thick ones around it
    runs = units + units[1:] + units[1:4]
    seq = np.array(runs) * 6 * np.exp(rng.normal(0, 0.03, len(runs)))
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

    def run(graph_bits, scan_bits, scan_margin, graph_strings=()):
        paths = [walk.Path((k,), "0" + string + "1", start=k, forward=True)  # guards 0 … 1
                 for k, string in enumerate(graph_strings)]
        assert [p.data_bits for p in paths] == list(graph_strings)
        monkeypatch.setattr(readers, "decode_image", lambda photo, **kw: DecodeResult(
            False, bits=graph_bits, reason="graph refused (forced)", confidence=0.4,
            detail={"paths": paths} if kw.get("keep_detail") else None))
        monkeypatch.setattr(readers, "_scan", lambda photo, options, closer=False: (None, {
            "voted": scan_bits, "margin": scan_margin, "agreement": 0.9, "exact": 2, "share": 1.0,
            "reason": "scan refused (forced)"}))
        return readers.read_tag(photo, "both", bits=8, check="crc8")

    agreed = run(BITS, BITS, 0.5)
    assert agreed.found and agreed.id == ID and agreed.check == "ok"
    assert agreed.stages["reader"] == "both agreeing"
    assert agreed.format == FMT.to_dict()
    assert not run(BITS, BITS, readers.AGREEING_MARGIN - 0.01).found  # the scan's vote too weak
    assert not run(BITS, BITS[::-1], 0.5).found                        # they disagree
    assert not run(broken, broken, 0.5).found                          # they agree on a failed check
    assert not run("", "", 0.5).found
    # the graph voted otherwise, but two of its start crossings read the scan's vote exactly
    other = BITS[::-1]
    assert run(other, BITS, 0.5, [BITS, BITS, other]).found
    taken = run(other, BITS, 0.5, [BITS, BITS, other])
    assert taken.bits == BITS and abs(taken.confidence - 0.9 * 1.0 * 0.75 * 1.0) < 1e-3  # the scan's vote
    assert agreed.confidence == 0.675  # the larger of the two votes' confidences (the graph's: 0.4)
    assert not run(other, BITS, 0.5, [BITS, other, other]).found       # one start only
    assert not run(other, BITS, 0.1, [BITS, BITS, BITS]).found         # the scan's vote too weak
    assert not run(other, broken, 0.5, [broken, broken]).found         # exact, but the check fails
    assert run(other, BITS, 0.5, [BITS, BITS]).detail is None          # detail only when asked


def test_a_refused_vote_is_looked_at_again_closer_after_every_reader_refused(monkeypatch):
    import layercode.decode.readers as readers
    from layercode.decode.io import photo_from_array
    from layercode.decode.result import DecodeResult
    from layercode.decode.scan import ScanResult, ScanSettings

    photo = photo_from_array(np.zeros((50, 50, 3), np.uint8))
    looks, graph_calls = [], []
    read = ScanResult(bits=BITS, id=ID, check="ok", confidence=0.7, profiles=5, exact=4, seconds=0.03,
                      format=FMT.to_dict())

    def fake_scan(photo, options, closer=False):
        looks.append(closer)
        if closer:
            return read, {"seconds": 0.03, "scale": 0.75}
        return None, {"voted": BITS[::-1], "margin": 0.1, "reason": "scan refused (forced)", "seconds": 0.02,
                      "scale": 0.5}

    def fake_graph(photo, **kw):
        graph_calls.append(kw)
        return DecodeResult(False, reason="graph refused (forced)", seconds=0.05)

    monkeypatch.setattr(readers, "_scan", fake_scan)
    monkeypatch.setattr(readers, "decode_image", fake_graph)
    got = readers.read_tag(photo, "both", bits=8, check="crc8")
    assert got.found and got.id == ID and got.stages["reader"] == readers.CLOSER_SCAN
    assert looks == [False, True] and len(graph_calls) == 1  # the graph decoder was asked in between
    assert got.stages["first_look"]["scale"] == 0.5 and got.stages["scan"]["scale"] == 0.75
    assert got.stages["graph_reason"] == "graph refused (forced)"
    assert abs(got.seconds - 0.10) < 1e-9  # all three readings
    looks.clear()
    alone = readers.read_tag(photo, "scan", bits=8, check="crc8")
    assert alone.found and looks == [False, True] and len(graph_calls) == 1
    assert readers.read_tag(photo, "graph", bits=8, check="crc8").found is False and looks == [False, True]

    # a first look that found no string to vote on is not looked at again
    monkeypatch.setattr(readers, "_scan", lambda photo, options, closer=False: (
        looks.append(closer), (None, {"reason": "no complete string between two markers"}))[1])
    looks.clear()
    assert not readers.read_tag(photo, "both", bits=8, check="crc8").found and looks == [False]
    # a second refusal keeps both looks' reasons
    monkeypatch.setattr(readers, "_scan", lambda photo, options, closer=False: (None, {
        "voted": BITS, "margin": 0.1, "reason": "closer refused" if closer else "first refused", "seconds": 0.01}))
    twice = readers.read_tag(photo, "both", bits=8, check="crc8")
    assert not twice.found and twice.stages["scan"]["reason"] == "first refused"
    assert twice.stages["scan"]["closer"]["reason"] == "closer refused"
    assert abs(twice.seconds - 0.07) < 1e-9
    closer = ScanSettings().looking_closer()
    assert closer.target_width_px == 1.5 * ScanSettings().target_width_px and closer.closer == 1.0
    assert closer.min_thin_px == 1.5 * ScanSettings().min_thin_px


def test_the_graph_decoder_looks_closer_at_its_own_refused_vote(monkeypatch):
    import layercode.decode.readers as readers
    from layercode.decode.io import photo_from_array
    from layercode.decode.result import DecodeResult

    photo = photo_from_array(np.zeros((50, 50, 3), np.uint8))
    monkeypatch.setattr(readers, "_scan", lambda photo, options, closer=False: (None, {
        "reason": "no complete string between two markers", "seconds": 0.01}))
    looks = []

    def graph(first_bits, exact, again_found, again_bits):
        def fake(photo, **kw):
            closer = kw.get("settings") is not None
            looks.append(kw["settings"].target_width_px if closer else None)
            if closer:
                return DecodeResult(again_found, bits=again_bits, id=ID if again_found else None, check="ok",
                                    reason="" if again_found else "closer refused", seconds=0.2,
                                    stages={"exact_starts": 5, "scale": 0.75})
            return DecodeResult(False, bits=first_bits, reason="margin too small (forced)", seconds=0.1,
                                stages={"exact_starts": exact, "scale": 0.5})
        monkeypatch.setattr(readers, "decode_image", fake)
        looks.clear()
        return readers.read_tag(photo, "both", bits=8, check="crc8")

    got = graph(BITS, 3, True, BITS)
    assert got.found and got.id == ID and got.stages["reader"] == readers.CLOSER_GRAPH
    assert looks == [None, 1.5 * readers.Settings().target_width_px]
    assert got.stages["first_look"]["scale"] == 0.5 and "scan" in got.stages
    assert abs(got.seconds - 0.31) < 1e-9
    alone = readers.read_tag(photo, "graph", bits=8, check="crc8")  # the graph decoder alone looks closer too
    assert alone.found and alone.stages["reader"] == readers.CLOSER_GRAPH and abs(alone.seconds - 0.3) < 1e-9
    other = graph(BITS, 3, True, BITS[::-1])  # the closer look passes but reads other bits
    assert not other.found and other.stages["closer"]["reason"] == "the closer look read other bits"
    assert not graph(BITS, 3, False, BITS).found and looks == [None, 1.5 * readers.Settings().target_width_px]
    assert not graph(BITS, readers.Settings().closer_exact - 1, True, BITS).found and looks == [None]
    assert not graph("", 3, True, BITS).found and looks == [None]
    broken = BITS[:-1] + ("1" if BITS[-1] == "0" else "0")
    monkeypatch.setattr(readers, "decode_image", lambda photo, **kw: (looks.append(kw.get("settings")), DecodeResult(
        False, bits=broken, check="failed", reason="the check bits do not match", stages={"exact_starts": 9}))[1])
    looks.clear()  # the same bits would fail their check again: no second look
    assert not readers.read_tag(photo, "both", bits=8, check="crc8").found and looks == [None]


def test_the_closer_look_reads_an_authors_jpeg_the_first_refuses():
    """10046261_17: the first look's vote is right but one bit's layers stand 0.22 from the
    thin/thick threshold; at 1.5× the working scale they clear it."""
    path = DATA / "jpeg" / "10046261_17.jpg"
    if not path.exists():
        pytest.skip(f"the authors' images are absent ({DATA})")
    from layercode.decode import read_photo
    from layercode.decode.readers import CLOSER_SCAN, read_tag

    photo = read_photo(path)
    first = scan_decode(photo, bits=24, check="none", stages=(stages := {}))
    assert first is None and stages["voted"] == format(10046261, "024b")
    got = read_tag(photo, bits=24, check="none")
    assert got.found and got.id == 10046261 and got.stages["reader"] == CLOSER_SCAN


# --- the batched stages equal the first, one-profile code --------------------------------------------------------

def reference_trace(value, mask, nx, ny, coherence, seeds, step_px, turn_cos, min_coherence=0.3):
    """The streamline tracer as first written: every line at every step (dead ones masked),
    one column per line, profiles cut out one seed at a time."""
    h, w = value.shape
    s = len(seeds)
    max_steps = int(math.hypot(h, w) / step_px) + 1
    x = np.concatenate([seeds[:, 0], seeds[:, 0]]).astype(np.float32)
    y = np.concatenate([seeds[:, 1], seeds[:, 1]]).astype(np.float32)
    xi, yi = x.astype(np.int32), y.astype(np.int32)
    dx, dy = nx[yi, xi].copy(), ny[yi, xi].copy()
    dx[s:] *= -1
    dy[s:] *= -1
    alive = np.ones(2 * s, bool)
    values = np.full((max_steps, 2 * s), np.nan, np.float32)
    xs, ys = np.zeros_like(values), np.zeros_like(values)
    field = cv2.merge([nx, ny, (mask & (coherence >= min_coherence)).astype(np.float32)])
    last = 0
    for k in range(max_steps):
        got = cv2.remap(field, x[None], y[None], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)[0]
        ex, ey = got[:, 0], got[:, 1]
        dot = ex * dx + ey * dy
        alive &= (got[:, 2] > 0.5) & (np.abs(dot) >= turn_cos)
        if not alive.any():
            break
        sample = cv2.remap(value, x[None], y[None], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
        values[k] = np.where(alive, sample, np.nan)
        xs[k], ys[k] = x, y
        last = k + 1
        flip = np.where(dot < 0, np.float32(-1), np.float32(1))
        dx, dy = ex * flip, ey * flip
        x = x + np.float32(step_px) * dx * alive
        y = y + np.float32(step_px) * dy * alive
    values, xs, ys = values[:last], xs[:last], ys[:last]
    profiles, points = [], []
    for i in range(s):
        nf = int(np.isfinite(values[:, i]).sum())
        nb = int(np.isfinite(values[1:, s + i]).sum())
        profiles.append(np.concatenate([values[1:, s + i][:nb][::-1], values[:nf, i]]))
        px = np.concatenate([xs[1:, s + i][:nb][::-1], xs[:nf, i]])
        py = np.concatenate([ys[1:, s + i][:nb][::-1], ys[:nf, i]])
        points.append(np.stack([px, py], 1))
    return profiles, points


def reference_fit_log_m(abs_ratios, log_n, iterations=40):
    """fit_log_m as first written: one start after the other."""
    top = 0.85 * log_n
    x = np.asarray(abs_ratios, np.float64)
    x = x[x < top][:: max(1, len(x) // 6000)]
    if len(x) < 30:
        return None
    best = None
    for mu0 in (0.35, 0.6, 0.9, 1.2):
        if mu0 >= top:
            continue
        mu, sd, w = mu0, 0.12, np.array([0.45, 0.45, 0.1])
        for _ in range(iterations):
            p0 = w[0] * 2 * np.exp(-0.5 * (x / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
            p1 = w[1] * np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
            p2 = np.full_like(x, w[2] / top)
            tot = p0 + p1 + p2 + 1e-300
            r0, r1, r2 = p0 / tot, p1 / tot, p2 / tot
            w = np.array([r0.sum(), r1.sum(), r2.sum()]) / len(x)
            w = np.maximum(w, 1e-3)
            w /= w.sum()
            mu = float(np.clip((r1 * x).sum() / (r1.sum() + 1e-12), 0.2, top))
            var = ((r0 * x * x).sum() + (r1 * (x - mu) ** 2).sum()) / (r0.sum() + r1.sum() + 1e-12)
            sd = float(np.clip(math.sqrt(var), 0.03, 0.5))
        loglik = float(np.log(tot).sum())
        if w[1] > 0.1 and mu > 2.0 * sd and (best is None or loglik > best[0]):
            best = (loglik, mu)
    return None if best is None else best[1]


def reference_distinct_profiles(profiles, points, tolerance_px):
    """distinct_profiles as first written: one profile after the other, a set of end cells."""
    seen = set()
    keep_p, keep_q = [], []
    for prof, pts in zip(profiles, points):
        if len(pts) < 2:
            continue
        a = tuple(np.round(pts[0] / (2 * tolerance_px)).astype(int))
        b = tuple(np.round(pts[-1] / (2 * tolerance_px)).astype(int))
        key = (a, b) if a <= b else (b, a)
        if key in seen:
            continue
        seen.add(key)
        keep_p.append(prof)
        keep_q.append(pts)
    return keep_p, keep_q


def reference_level_profile(profile, window):
    """level_profile as first written: one running max/min per profile."""
    if window < 1 or len(profile) < 3:
        return profile
    p = np.ascontiguousarray(profile, np.float32)[None]
    kernel = np.ones((1, 2 * window + 1), np.uint8)
    hi = cv2.dilate(p, kernel, borderType=cv2.BORDER_REPLICATE)[0]
    lo = cv2.erode(p, kernel, borderType=cv2.BORDER_REPLICATE)[0]
    return profile - (hi + lo) / 2 + np.float32(0.5)


def reference_run_lengths(profile, step_px, min_run_px):
    """run_lengths as first written: crossings of one profile, the shortest run merged first."""
    b = profile > 0.5
    idx = np.nonzero(b[1:] != b[:-1])[0]
    if len(idx) < 2:
        return np.zeros(0), np.zeros(0)
    v0, v1 = profile[idx], profile[idx + 1]
    t = idx + (0.5 - v0) / (v1 - v0)
    starts, ends = list(t[:-1]), list(t[1:])
    while len(starts):
        lengths = (np.asarray(ends) - np.asarray(starts)) * step_px
        i = int(np.argmin(lengths))
        if lengths[i] >= min_run_px:
            break
        if i == 0 or i == len(starts) - 1:
            j0, j1 = (0, 2) if i == 0 else (i - 1, i + 1)
            del starts[j0:j1], ends[j0:j1]
        else:
            ends[i - 1] = ends[i + 1]
            del starts[i:i + 2], ends[i:i + 2]
    starts, ends = np.asarray(starts, np.float64), np.asarray(ends, np.float64)
    return (ends - starts) * step_px, (starts + ends) / 2


def reference_standing_out(logl, local_runs):
    """standing_out as first written: reflected padding and a sliding window per profile."""
    if len(logl) < local_runs + 2:
        return np.zeros(len(logl))
    pad = np.concatenate([logl[local_runs:0:-1], logl, logl[-2:-local_runs - 2:-1]])
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * local_runs + 1)
    return logl - np.partition(windows, local_runs // 2, axis=1)[:, local_runs // 2]


def reference_marker_pairs(above, log_m, log_n, data_bits=None, loose=0.25):
    """marker_pairs as first written, one profile."""
    n = len(above)
    if n < 6 or (data_bits is not None and n < data_bits + 5):
        return []
    cut = (log_m + log_n) / 2
    marker = above >= cut
    if data_bits is None:
        at = np.nonzero(marker)[0]
        return [(int(i), int(j)) for i, j in zip(at[:-1], at[1:]) if j - i >= 6]
    near = np.nonzero(above >= cut - loose * min(log_m, log_n - log_m))[0]
    gap = data_bits + 4
    ok = np.zeros(n + gap + 1, bool)
    ok[near] = True
    strong = np.cumsum(marker)
    i = near[(near + gap < n)]
    i = i[ok[i + gap] & (strong[np.minimum(i + gap - 1, n - 1)] == strong[i])]
    return [(int(a), int(a + gap)) for a in i]


def ragged(rows):
    """(values end to end, offsets) of a list of 1-D arrays."""
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    return np.concatenate([np.asarray(r) for r in rows]), offsets


@pytest.fixture(scope="module")
def traced():
    """Real inputs of the tracer (a bent, rotated synthetic disk) and both tracers' profiles."""
    from layercode.decode.io import photo_from_array

    rgb, alpha = stripes(codec.encode_units(BITS), angle_deg=-70.0, bend_px=25.0, hole=True)
    value, mask, width, _, _ = scan.stripe_value(photo_from_array(rgb, alpha))
    nx, ny, coh = prof.normal_field(value, mask, width)
    seeds = prof.seed_points(mask, 300, border_px=1.0)
    batched = prof.trace_streamlines(value, mask, nx, ny, coh, seeds, 1.0, 0.8)
    return batched, reference_trace(value, mask, nx, ny, coh, seeds, 1.0, 0.8), width, (value, mask, nx, ny, coh, seeds)


def test_trace_streamlines_equals_the_per_line_tracer(traced):
    batched, (profiles, points), _, inputs = traced
    assert len(batched) == len(profiles) > 100 and batched.sizes.max() > 50
    got_p, got_q = batched.lists()
    for a, b, c, d in zip(got_p, profiles, got_q, points):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(c, d)
    # any turn allowed (the usable mask alone stops a line), 0.5 px steps, a few seeds
    value, mask, nx, ny, coh, seeds = inputs
    got_p, got_q = prof.trace_profiles(value, mask, nx, ny, coh, seeds[::9], 0.5, 0.0)
    profiles, points = reference_trace(value, mask, nx, ny, coh, seeds[::9], 0.5, 0.0)
    assert len(got_p) == len(profiles) and sum(map(len, got_p)) > sum(map(len, batched.lists()[0][::9]))
    for a, b, c, d in zip(got_p, profiles, got_q, points):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(c, d)


def test_distinct_streamlines_equals_distinct_profiles(traced):
    batched, (profiles, points), _, _ = traced
    keep_p, keep_q = reference_distinct_profiles(profiles, points, 1.0)
    kept = prof.distinct_streamlines(batched, 1.0)
    listed = prof.distinct_profiles(profiles, points, 1.0)  # the list API
    assert len(listed[0]) == len(keep_p) and all(np.array_equal(a, b) for a, b in zip(listed[1], keep_q))
    assert 0 < len(kept) == len(keep_p) < len(batched)  # some lines were traced twice
    got_p, got_q = kept.lists()
    for a, b, c, d in zip(got_p, keep_p, got_q, keep_q):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(c, d)
    # the same line traced the other way (ends in one column), a one-sample line, an empty one
    down = np.stack([np.full(30, 10.0), np.arange(10.0, 40.0)], 1).astype(np.float32)
    lines = [down, down[::-1] + np.float32(0.3), down[:1], down[:0], down[::-1, ::-1]]
    values = [np.arange(len(q), dtype=np.float32) for q in lines]
    v, offsets = ragged(values)
    pts = np.concatenate(lines).reshape(-1, 2)
    kept = prof.distinct_streamlines(prof.Profiles(v, pts, offsets), 1.0)
    keep_p, keep_q = reference_distinct_profiles(values, lines, 1.0)
    assert len(kept) == len(keep_p) == 2
    for a, b in zip(kept.lists()[1], keep_q):
        np.testing.assert_array_equal(a, b)


def test_level_profiles_and_profile_runs_equal_the_one_profile_stages(traced):
    batched, _, width, _ = traced
    rng = np.random.default_rng(5)
    rows = batched.lists()[0] + [np.zeros(0, np.float32), np.float32([0.2, 0.9]),  # too short to level
                                 (rng.random(80) > 0.5).astype(np.float32)]         # speckle everywhere
    values, offsets = ragged(rows)
    speckled = 0
    for window in (0, 3, int(round(5 * width))):
        levelled = prof.level_profiles(values, offsets, window)
        runs = prof.profile_runs(levelled, offsets, 1.0, 1.5)
        assert len(runs) == len(rows)
        for r, row in enumerate(rows):
            one = reference_level_profile(row, window)
            np.testing.assert_array_equal(levelled[offsets[r]:offsets[r + 1]], one)
            np.testing.assert_array_equal(prof.level_profile(row, window), one)  # the one-profile API
            lengths, centres = reference_run_lengths(one, 1.0, 1.5)
            for got, want in zip(prof.run_lengths(one, 1.0, 1.5), (lengths, centres)):
                np.testing.assert_array_equal(got, want)
            a, b = runs.offsets[r], runs.offsets[r + 1]
            np.testing.assert_array_equal(runs.lengths[a:b], lengths)
            np.testing.assert_array_equal(runs.centres[a:b], centres)
            b_ = one > 0.5
            speckled += len(np.nonzero(b_[1:] != b_[:-1])[0]) - 1 > len(lengths)
    assert speckled > 3  # the sequential speckle merging was exercised


def test_standing_out_and_marker_pairs_rows_equal_the_one_profile_stages():
    rng = np.random.default_rng(2)
    seq = np.log(np.array(codec.encode_units(BITS) * 3) * 5)
    rows = [seq + rng.normal(0, 0.05, len(seq)) for _ in range(6)] + [seq[:5], seq[:9], seq[:0], seq[7:40]]
    logl, offsets = ragged(rows)
    log_m, log_n = math.log(2), math.log(4)
    above = scan.standing_out_rows(logl, offsets, 4)
    for r, row in enumerate(rows):
        np.testing.assert_array_equal(above[offsets[r]:offsets[r + 1]], reference_standing_out(row, 4))
        np.testing.assert_array_equal(scan.standing_out(row, 4), reference_standing_out(row, 4))
    for data_bits in (None, len(BITS), 3):
        rows_at, i, j = scan.marker_pairs_rows(above, offsets, log_m, log_n, data_bits)
        expected = [(r, a, b) for r, row in enumerate(rows)
                    for a, b in reference_marker_pairs(above[offsets[r]:offsets[r + 1]], log_m, log_n, data_bits)]
        assert list(zip(rows_at.tolist(), i.tolist(), j.tolist())) == expected
        for r, row in enumerate(rows):
            one = above[offsets[r]:offsets[r + 1]]
            assert scan.marker_pairs(one, log_m, log_n, data_bits) == reference_marker_pairs(one, log_m, log_n, data_bits)
        assert data_bits == 3 or len(expected) >= 6


def test_fit_log_m_on_counts_equals_one_value_at_a_time():
    rng = np.random.default_rng(4)
    quarter_bin = 0.85 * math.log(4) / 1024 / 4
    for n, m in ((9000, 2.0), (800, 3.0), (25000, 1.6)):
        x = np.abs(np.concatenate([rng.normal(0, 0.1, n), rng.normal(math.log(m), 0.1, n), rng.random(n // 10)]))
        rng.shuffle(x)
        for iterations in (2, 5, 40):  # few iterations: every update still shows in log M
            got = fit_log_m(x, math.log(4), iterations)
            assert got is not None and abs(got - reference_fit_log_m(x, math.log(4), iterations)) < quarter_bin
    assert fit_log_m(np.abs(rng.normal(0, 0.1, 20)), math.log(4)) is None


def reference_read_levels(logl, log_m, order=1):
    """read_levels as first written: one row after the other, the pair bits as a string."""
    z, margin, contrast = scan.two_levels(logl, order)
    out = []
    for zr, mr, c in zip(z, margin, contrast):
        if not 0.5 * log_m < c < 1.6 * log_m:
            out.append(None)
            continue
        pair_bits = "".join("1" if a != b else "0" for a, b in zip(zr[:-1], zr[1:]))
        forwards = zr[0] == 0 and zr[1] == 0 and pair_bits[-1] == "1"
        backwards = zr[-1] == 0 and zr[-2] == 0 and pair_bits[0] == "1"
        data = codec.frame_from_pair_bits(pair_bits) if forwards != backwards else None
        if not data:
            out.append(None)
            continue
        bit_margin = np.minimum(mr[:-1], mr[1:])
        out.append((data, bit_margin[1:-1] if forwards else bit_margin[::-1][1:-1]))
    return out


def reference_vote(strings):
    """vote as first written: the strings added one after the other."""
    weight = {}
    for string in strings:
        weight[string[1]] = weight.get(string[1], 0) + 1
    ones = np.zeros(len(strings[0][0]))
    total = 0.0
    for string in strings:
        w = 1.0 / weight[string[1]]
        ones += w * (np.frombuffer(string[0].encode(), np.uint8) == ord("1"))
        total += w
    share = ones / total
    bits = "".join("1" if s > 0.5 else "0" for s in share)
    agreement = float(np.min(np.maximum(share, 1 - share)))
    exact = len({string[1] for string in strings if string[0] == bits})
    margin = float(np.min(np.median(np.stack([string[2] for string in strings]), axis=0)))
    return bits, agreement, len(weight), exact, margin


def reference_normal_field(value, mask, width):
    """normal_field as first written."""
    f = np.where(mask, np.clip(value, 0, 1) - 0.5, 0).astype(np.float32)
    f = cv2.GaussianBlur(f, (0, 0), max(0.8, width / 3))
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    rho = max(1.5, 1.5 * width)
    jxx = cv2.GaussianBlur(gx * gx, (0, 0), rho)
    jxy = cv2.GaussianBlur(gx * gy, (0, 0), rho)
    jyy = cv2.GaussianBlur(gy * gy, (0, 0), rho)
    theta = 0.5 * np.arctan2(2 * jxy, jxx - jyy)
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / (jxx + jyy + 1e-12)
    return np.cos(theta).astype(np.float32), np.sin(theta).astype(np.float32), coherence.astype(np.float32)


def test_read_levels_equals_the_row_loop():
    rng = np.random.default_rng(7)
    log_m = math.log(2)
    read = 0
    for n in (2, 3, 4, 5, 9, 20, 35):
        rows = []
        for _ in range(40):
            data = "".join(rng.choice(["0", "1"], max(1, n - 3)))
            level = np.cumsum([0] + [int(b) for b in "0" + data + "1"])[:n] % 2  # thin first, guard bits 0 … 1
            row = level * log_m + rng.normal(0, rng.choice([0.05, 0.3]), n) + rng.normal(0, 0.1) * np.linspace(-1, 1, n)
            rows.append(row[::-1] if rng.random() < 0.5 else row)  # read either way
            rows.append(rng.normal(0, 0.5, n))  # no string
        block = np.array(rows) + 1.5
        got = scan.read_levels(block, log_m, settings=scan.ScanSettings(jump=0))  # (the reference: one trend)
        want = reference_read_levels(block, log_m)
        assert len(got) == len(want)
        for a, b in zip(got, want):
            assert (a is None) == (b is None)
            if a is not None:
                assert a[0] == b[0]
                np.testing.assert_array_equal(a[1], b[1])
                read += 1
    assert read > 150


def test_vote_equals_one_string_at_a_time():
    rng = np.random.default_rng(8)
    for _ in range(300):
        count, length = int(rng.integers(1, 400)), int(rng.integers(1, 40))
        p = rng.random(length)
        strings = [("".join(np.where(rng.random(length) < p, "1", "0")), (int(k), 0), rng.random(length))
                   for k in rng.integers(0, max(1, count // 3), count)]
        assert scan.vote(strings) == reference_vote(strings)


def test_profile_runs_merge_speckle_as_the_one_profile_code():
    rng = np.random.default_rng(9)
    rows = [np.repeat(rng.random(int(rng.integers(1, 40))), rng.integers(1, 6, 1)).astype(np.float32)
            for _ in range(300)] + [np.zeros(0, np.float32), np.float32([0.2]), np.float32([0.2, 0.9, 0.1])]
    values, offsets = ragged(rows)
    for step, shortest in ((1.0, 1.5), (0.75, 1.0), (1.0, 4.0)):
        runs = prof.profile_runs(values, offsets, step, shortest)
        tangled = 0
        for r, row in enumerate(rows):
            lengths, centres = reference_run_lengths(row, step, shortest)
            a, b = runs.offsets[r], runs.offsets[r + 1]
            np.testing.assert_array_equal(runs.lengths[a:b], lengths)
            np.testing.assert_array_equal(runs.centres[a:b], centres)
            raw = reference_run_lengths(row, step, 0.0)[0] < shortest
            tangled += bool(np.any(raw[1:] & raw[:-1]))  # two speckles side by side: merged one after the other
        assert tangled > 10


def test_standing_out_rows_equals_the_sliding_window_for_any_window():
    rng = np.random.default_rng(10)
    rows = [rng.normal(0, 1, int(n)).round(1) for n in rng.integers(0, 30, 200)]  # (rounded: ties)
    logl, offsets = ragged(rows)
    for local_runs in (1, 2, 3, 4, 6):
        above = scan.standing_out_rows(logl, offsets, local_runs)
        for r, row in enumerate(rows):
            np.testing.assert_array_equal(above[offsets[r]:offsets[r + 1]], reference_standing_out(row, local_runs))


def test_normal_field_equals_the_first_code(traced):
    """Bit for bit where the tensor is averaged at full size (averaging scale < 4 px); at half
    size from 4 px on, the normals of the coherent stripes within 0.5° of the full-size ones
    (0.1° at the 99th percentile) and the coherence within 0.01."""
    value, mask = traced[3][:2]
    got, want = prof.normal_field(value, mask, 2.0), reference_normal_field(value, mask, 2.0)
    for a, b in zip(got, want):
        assert a.dtype == np.float32
        np.testing.assert_array_equal(a.view(np.int32), b.view(np.int32))  # the signs of zeros too
    (nx, ny, coh), (rx, ry, rcoh) = prof.normal_field(value, mask, 6.0), reference_normal_field(value, mask, 6.0)
    assert all(a.dtype == np.float32 and a.shape == value.shape for a in (nx, ny, coh))
    inside = mask & (rcoh > 0.3)
    off = np.degrees(np.arccos(np.clip(np.abs(nx * rx + ny * ry), 0, 1)))[inside]
    assert inside.sum() > 1000 and np.percentile(off, 99) < 0.1 and off.max() < 0.5
    assert np.abs(coh - rcoh)[inside].max() < 0.01


@pytest.mark.parametrize("subsampling, value", [(2, "luma"), (0, "colour")])
def test_a_subsampled_jpeg_with_thin_stripes_is_read_on_its_luma(tmp_path, subsampling, value):
    """4:2:0 keeps colour every other pixel: 3 px stripes are read on the luma, a 4:4:4 JPEG
    on the colour axis; both read the tag."""
    from PIL import Image

    from layercode.decode import read_photo

    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from test_decode_synthetic import CODE, stripe_photo

    img, _, _ = stripe_photo(h_px=2.5, size=420, copies=3, shading=0.2)
    path = tmp_path / "thin.jpg"
    Image.fromarray(img).save(path, quality=85, subsampling=subsampling)
    photo = read_photo(path)
    assert photo.chroma_step == (2 if subsampling else 1)
    stages = {}
    result = scan.scan_decode(photo, bits=24, check="none", stages=stages)
    assert stages["value"] == value
    assert result is not None and result.bits == CODE
