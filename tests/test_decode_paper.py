"""The decoder on the paper authors' images (../shared/data/paper), read as ``--raw --bits 24``.

Truth: the file name ``<code>_<view>``, the code in decimal, 24 bits, MSB first. Each image
must be read right or refused (no misreads); the share read is held to at least the floors
measured when this was written with the default reader (the issue's targets: all 10 successful renders,
4 of the 7 failed ones, half the JPEGs — see docs/decoder.md for the figures).
"""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper"
SUCCESSFUL = sorted((DATA / "renders" / "successful").glob("*.png"))
FAILED = sorted((DATA / "renders" / "failed").glob("*.png"))
JPEG_SAMPLE = sorted((DATA / "jpeg").glob("*.jpg"))[::20]  # 75 fixed images

FLOOR_SUCCESSFUL = 7   # measured 7 (default reader: profile reader, then the graph decoder; 10061258_03
                       # reads only through the graph decoder's closer look: see its test)
FLOOR_NOISY = 14       # measured 14 of the 20 reads of the successful renders under noise, below
FLOOR_FAILED = 2       # measured 2
FLOOR_JPEG = 56        # measured 57 of the 75; one image of slack for floating-point differences


def need(files):
    if not files:
        pytest.skip(f"the paper data in {DATA} is absent")


@functools.lru_cache(maxsize=None)
def decoded(path: Path):
    from layercode.decode import read_photo
    from layercode.decode.readers import read_tag

    return read_tag(read_photo(path), bits=24, check="none")  # the default reader, as the CLI


def truth(path: Path) -> int:
    return int(path.stem.split("_")[0])


@pytest.mark.parametrize("path", SUCCESSFUL or [None], ids=lambda p: p.name if p else "absent")
def test_successful_render_is_read_right_or_refused(path):
    need(SUCCESSFUL)
    result = decoded(path)
    if result.found:
        assert result.id == truth(path), f"misread {result.id} (confidence {result.confidence:.2f})"
        assert result.bits == format(truth(path), "024b")
    else:
        assert result.id is None and result.reason


def test_successful_renders_floor():
    need(SUCCESSFUL)
    correct = sum(decoded(p).found and decoded(p).id == truth(p) for p in SUCCESSFUL)
    assert correct >= FLOOR_SUCCESSFUL


def test_a_successful_render_reads_through_the_graph_decoders_closer_look():
    """10061258_03: the graph decoder's first vote is right, read exactly from 6 starts, but
    one bit's ratio stands 0.17 from the threshold (0.25 needed); at 1.5× its working scale
    it reads the same bits with every limit met."""
    path = DATA / "renders" / "successful" / "10061258_03.png"
    if not path.exists():
        pytest.skip(f"the paper data in {DATA} is absent")
    from layercode.decode.readers import CLOSER_GRAPH

    result = decoded(path)
    assert result.found and result.id == truth(path) and result.stages["reader"] == CLOSER_GRAPH
    first = result.stages["first_look"]
    assert first["exact_starts"] >= 6 and first["min_margin"] < 0.25 <= result.stages["min_margin"]


def test_successful_renders_under_imperceptible_noise():
    """Each successful render read twice more with noise of σ = 1 level (seeds 0 and 1, as
    ``bench_decode --seeds``): a read that holds only on the exact pixels is luck. Measured
    14 of 20 (10061258_03, refused on its exact pixels for one bit's margin, reads in 9 of
    10 seeds; the code before the halving resize read it there, and in 5 of 10 seeds)."""
    need(SUCCESSFUL)
    from layercode.bench_decode import with_noise
    from layercode.decode import read_photo
    from layercode.decode.readers import read_tag

    right = misread = 0
    for path in SUCCESSFUL:
        photo = read_photo(path)
        for seed in (0, 1):
            result = read_tag(with_noise(photo, 1.0, seed), bits=24, check="none")
            right += result.found and result.id == truth(path)
            misread += result.found and result.id != truth(path)
    assert misread == 0
    assert right >= FLOOR_NOISY


def test_failed_renders_no_misread():
    need(FAILED)
    results = [decoded(p) for p in FAILED]
    assert not [p.name for p, r in zip(FAILED, results) if r.found and r.id != truth(p)]
    assert sum(r.found for r in results) >= FLOOR_FAILED


def test_jpeg_sample_no_confident_misread():
    need(JPEG_SAMPLE)
    results = [decoded(p) for p in JPEG_SAMPLE]
    misread = [p.name for p, r in zip(JPEG_SAMPLE, results) if r.found and r.id != truth(p)]
    assert not misread
    assert sum(r.found for r in results) >= FLOOR_JPEG


def test_luma_reads_more_of_the_subsampled_jpegs():
    """The authors' JPEGs subsample the chroma (4:2:0) and most layers are 2–4 px wide: the
    profile reader reads their luma (``value`` "luma") and reads more than on the colour axis."""
    from layercode.decode import read_photo
    from layercode.decode.scan import ScanSettings, scan_decode

    need(JPEG_SAMPLE)
    right = {}
    for name, settings in (("luma", ScanSettings()), ("colour", ScanSettings(luma_widths=0.0))):
        stages, results = [], []
        for p in JPEG_SAMPLE:
            photo = read_photo(p)
            assert photo.chroma_step == 2
            stages.append({})
            results.append(scan_decode(photo, bits=24, check="none", settings=settings, stages=stages[-1]))
        assert not [p.name for p, r in zip(JPEG_SAMPLE, results) if r is not None and r.id != truth(p)]
        right[name] = sum(r is not None for r in results)
        if name == "luma":
            assert sum(st.get("value") == "luma" for st in stages) >= 50
    assert right["luma"] >= right["colour"] + 5, right


def test_cli_on_a_render():
    need(SUCCESSFUL)
    path = next((p for p in SUCCESSFUL if decoded(p).found), None)
    if path is None:
        pytest.fail("no successful render was read")
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-m", "layercode", "decode", "--raw", "--bits", "24", "--json",
                           str(path)], cwd=root, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["found"] and out["id"] == truth(path) and out["check"] == "none"
