"""Reading a photo at the size the readers need: a large JPEG with wide stripes is decoded
at a reduced size (its DCT scaled), anything else whole."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from layercode.decode import read_for_decoding, read_photo
from layercode.decode.readers import read_tag
from layercode.errors import LayerCodeError

sys.path.insert(0, str(Path(__file__).parent))
from test_decode_synthetic import CODE, stripe_photo  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


SIDE = 4928  # 24.3 Mpx: a camera's photo


def large(h_px: float, copies: int) -> np.ndarray:
    """A SIDE² photo of CODE with thin layers of ``h_px``: drawn at 2048², enlarged."""
    import cv2

    scale = SIDE / 2048
    img, _, _ = stripe_photo(size=2048, h_px=h_px / scale, copies=copies)
    return cv2.resize(img, (SIDE, SIDE), interpolation=cv2.INTER_CUBIC)


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    """A SIDE² JPEG photo (4:2:0) of two copies of CODE with 40 px thin layers."""
    path = tmp_path_factory.mktemp("wide") / "wide.jpg"
    Image.fromarray(large(40.0, 2)).save(path, quality=90, subsampling=2)
    return path


def test_a_jpeg_decoded_at_half_size(wide):
    whole, half = read_photo(wide), read_photo(wide, reduce=2)
    n = SIDE // 2
    assert half.rgb.shape == (n, n, 3) and half.file_scale == 0.5 and whole.file_scale == 1.0
    assert whole.chroma_step == 2
    assert half.chroma_step == 1  # the chroma's blocks are scaled less: a colour sample per pixel
    means = whole.rgb.reshape(n, 2, n, 2, 3).mean((1, 3))
    assert np.abs(half.rgb - means).mean() < 3.0  # the same picture, up to the JPEG's blocks


def test_only_jpegs_are_reduced_and_only_by_their_scales(tmp_path, wide):
    png = tmp_path / "wide.png"
    Image.open(wide).save(png)
    photo = read_photo(png, reduce=4)
    assert photo.rgb.shape == (SIDE, SIDE, 3) and photo.file_scale == 1.0
    with pytest.raises(ValueError, match="reduce must be one of"):
        read_photo(wide, reduce=3)


def test_wide_stripes_are_read_at_a_reduced_size_with_the_same_bits(wide):
    photo = read_for_decoding(wide)
    assert photo.file_scale == 0.5  # stripes of 40–80 px: 20–40 at half size, 10–20 at a quarter
    reduced = read_tag(photo, bits=24, check="none")
    whole = read_tag(read_photo(wide), bits=24, check="none")
    assert reduced.found and whole.found and reduced.bits == whole.bits == CODE


def test_narrow_stripes_smaller_photos_and_other_formats_are_read_whole(tmp_path, wide):
    narrow = tmp_path / "narrow.jpg"
    Image.fromarray(large(18.0, 2)).save(narrow, quality=90)
    assert read_for_decoding(narrow).file_scale == 1.0
    smaller = tmp_path / "smaller.jpg"  # 12 Mpx, a phone's photo: the look that decides would cost more
    Image.fromarray(large(40.0, 2)[:3000, :4000]).save(smaller, quality=90)
    assert read_for_decoding(smaller).file_scale == 1.0
    png = tmp_path / "wide.png"
    Image.open(wide).save(png)
    assert read_for_decoding(png).file_scale == 1.0


def test_a_bad_file_is_refused_as_before(tmp_path):
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(LayerCodeError, match="not an image file|cannot be read"):
        read_for_decoding(bad)


def test_the_cli_says_at_what_size_it_read(tmp_path, wide):
    def decode(*extra):
        proc = subprocess.run([sys.executable, "-m", "layercode", "decode", str(wide), "--raw", "--bits", "24",
                               "--json", *extra], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    line = decode()
    assert line["bits"] == CODE and line["stages"]["file_scale"] == 0.5
    overlay = tmp_path / "overlay.png"
    line = decode("--overlay", str(overlay))  # drawn on the photo as it is: read whole
    assert line["bits"] == CODE and "file_scale" not in line["stages"]
    assert Image.open(overlay).size == (SIDE, SIDE)
