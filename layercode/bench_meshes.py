"""Benchmark: render real meshes from ../shared/data/meshes tagged with their index, decode them
(and first the generated shapes, which need no shared data).

Each mesh is printed along its longest axis with 3 copies of a 24-bit ID + CRC-8 (as the
paper's virtual evaluation does), rendered from views sampled on the sphere without the poles,
and decoded in each of the :data:`READINGS`: without a length hint; with the plan's format
(`layercode decode --plan`); as a photo — composited on a grey table with sensor noise, saved
as a JPEG (quality 90, 4:2:0 chroma, as phones save) and read back from the file without a
hint — on an evenly lit table, on one lit unevenly (:func:`uneven_table`), and out of focus
(:data:`DEFOCUS`); with the camera rolled about its axis (:data:`ROLL`); and shrunk to a
quarter of its size (:data:`FARTHER`), as if photographed from farther away.
Prints images read, misread (a confident wrong answer), refused, and times.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import math
import random
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def sample_meshes(limit: int, seed: int) -> list[Path]:
    manifest = DATA / "MANIFEST.csv"
    with open(manifest, newline="") as handle:
        names = [row["file"] for row in csv.DictReader(handle)]
    names = sorted(n for n in names if (DATA / n).exists())
    random.Random(seed).shuffle(names)
    return [DATA / n for n in names[:limit]]


def views(count: int, rng: random.Random) -> list[tuple[float, float]]:
    """View directions uniform on the sphere, dropping those within 30° of the print axis."""
    out = []
    while len(out) < count:
        z = rng.uniform(-1, 1)
        elevation = math.degrees(math.asin(z))
        if abs(elevation) <= 60:
            out.append((rng.uniform(0, 360), elevation))
    return out


def tagged_meshes(limit: int, seed: int, copies: int = 3):
    """The sampled meshes, each tagged along its longest axis with ``copies`` copies of the
    24-bit ID 10,000,000 + its index with CRC-8: (file, mesh, plan, ID) each, the plan None
    where the mesh is too small for the tag."""
    import trimesh

    from layercode.errors import LayerCodeError
    from layercode.mesh import extent_along, longest_axis
    from layercode.payload import PayloadFormat
    from layercode.plan import make_plan

    fmt = PayloadFormat(bits=24, check="crc8")
    for index, path in enumerate(sample_meshes(limit, seed)):
        mesh = trimesh.load(gzip.open(path), file_type="ply")
        axis = longest_axis(mesh)
        low, high = extent_along(mesh, axis)
        code = 10_000_000 + index
        try:
            plan = make_plan(high - low, code, fmt, copies=copies, axis=axis)
        except LayerCodeError:
            plan = None
        yield path, mesh, plan, code


def run(limit: int = 40, per_mesh: int = 2, size: int = 2048, seed: int = 7, verbose: bool = False,
        reader: str = "both"):
    from layercode.benchstats import Tally

    tallies = {how: Tally(f"meshes {size}² at 1/{FARTHER} ({size // FARTHER}²)" if how == "farther"
                          else f"meshes {size}², {how}") for how in READINGS}
    skipped = 0
    rng = random.Random(seed)
    for path, mesh, plan, code in tagged_meshes(limit, seed):
        if plan is None:
            skipped += 1
            continue
        for view in views(per_mesh, rng):
            read_view(tallies, mesh, plan, code, view, size, reader, path.name if verbose else None)
    return tallies, skipped


READINGS = ("no hint", "with the plan", "JPEG photo", "uneven table", "out of focus", "camera rolled", "farther")
"""How :func:`read_view` reads each render, in order."""


def read_view(tallies: dict, mesh, plan, code: int, view, size: int, reader: str, label: str | None = None) -> None:
    """Render ``mesh`` tagged by ``plan`` from ``view`` (azimuth, elevation °) at ``size``²,
    read it with ``reader`` in each of the :data:`READINGS` that ``tallies`` (reading → Tally)
    holds, and add the outcomes there: "no hint" the render itself; "with the plan" with the
    plan's format; "JPEG photo", "uneven table" and "out of focus" as :func:`jpeg_photo` on an
    even grey table, on :func:`uneven_table` and blurred by :data:`DEFOCUS`; "camera rolled"
    turned by :data:`ROLL`; "farther" shrunk to 1/:data:`FARTHER` of its size. ``label``:
    print the outcomes so."""
    import cv2

    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag
    from layercode.render import render_plan

    rgba = render_plan(mesh, plan, view=view, size=size)
    photo_of = {"no hint": lambda: photo_from_array(rgba),
                "with the plan": lambda: photo_from_array(rgba),
                "JPEG photo": lambda: jpeg_photo(rgba, (128, 128, 136)),
                "uneven table": lambda: jpeg_photo(rgba, uneven_table(rgba.shape[:2])),
                "out of focus": lambda: jpeg_photo(rgba, (128, 128, 136), blur=DEFOCUS * size / 2048),
                "camera rolled": lambda: photo_from_array(rolled(rgba, ROLL)),
                "farther": lambda: photo_from_array(cv2.resize(rgba, (size // FARTHER, size // FARTHER),
                                                               interpolation=cv2.INTER_AREA))}
    for how in READINGS:
        if how not in tallies:
            continue
        options = plan.decode_options() if how == "with the plan" else {}
        result = read_tag(photo_of[how](), reader, **options)
        tallies[how].add(result.found, result.id == code, result.seconds)
        if label is not None:
            print(f"  {label} view {view[0]:.0f},{view[1]:.0f} ({how}): "
                  f"{'refused: ' + result.reason if not result.found else result.id}", file=sys.stderr)


def rolled(rgba, degrees: float):
    """``rgba`` (H×W×4 uint8) turned by ``degrees`` about its centre, as a camera rolled about
    its axis; the corners it uncovers are transparent."""
    import cv2

    h, w = rgba.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), degrees, 1.0)
    return cv2.warpAffine(rgba, turn, (w, h), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0, 0))


def uneven_table(shape: tuple[int, int], low: float = 100.0, high: float = 160.0, vignette: float = 0.25):
    """A grey table lit unevenly (float32 H×W×3 sRGB): a left-to-right ramp from ``low`` to
    ``high`` levels, darkened towards the corners by up to about ``vignette`` (a phone's
    vignette), slightly blue."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    level = (low + (high - low) * xx / w) * (1 - vignette * (np.hypot(xx - w / 2, yy - h / 2) / (0.7 * w)) ** 2)
    return np.stack([level, level, level * np.float32(1.05)], -1)


def write_jpeg_photo(rgba, path, background=(128, 128, 136), noise: float = 2.0, quality: int = 90,
                     blur: float = 0.0) -> None:
    """Save the render ``rgba`` (H×W×4 uint8) to ``path`` as a photo: composited on
    ``background`` (an sRGB colour, or a table image H×W×3, e.g. :func:`uneven_table`),
    blurred by a Gaussian of ``blur`` px (a lens out of focus), with Gaussian sensor noise
    (8-bit levels), as a JPEG with 4:2:0 chroma, as phones save."""
    from PIL import Image

    cover = rgba[..., 3:4].astype(np.float32) / 255
    rgb = rgba[..., :3] * cover + np.float32(background) * (1 - cover)
    if blur > 0:
        import cv2

        rgb = cv2.GaussianBlur(rgb, (0, 0), blur)
    rgb += np.random.default_rng(0).normal(0, noise, rgb.shape).astype(np.float32)
    Image.fromarray(np.clip(rgb + 0.5, 0, 255).astype(np.uint8)).save(path, quality=quality, subsampling=2)


def jpeg_photo(rgba, background=(128, 128, 136), noise: float = 2.0, quality: int = 90, blur: float = 0.0):
    """:func:`write_jpeg_photo` to a temporary file, read back by ``read_photo`` (no alpha;
    the decoder finds the object against the background)."""
    import os
    import tempfile

    from layercode.decode import read_photo

    handle, path = tempfile.mkstemp(suffix=".jpg")
    os.close(handle)
    try:
        write_jpeg_photo(rgba, path, background, noise, quality, blur)
        return read_photo(path)
    finally:
        os.unlink(path)


DEFOCUS = 2.0
"""Sigma (px at 2048², scaled with the size) of the blur of the "out of focus" reading: the
stripes' edges spread over about 5 px, as a phone focused a little behind the part."""

ROLL = 30.0
"""Degrees the "camera rolled" reading turns the render: the layers run aslant in the frame."""

FARTHER = 4
"""The renders are read a fifth time shrunk by this factor (area mean): the part as small in
the frame as from 4× farther away (2048² → 512², layers about 4 px instead of 16)."""

SHAPE_VIEWS = [(30.0, 15.0), (100.0, 0.0), (200.0, 25.0), (300.0, -10.0), (60.0, 30.0), (150.0, 10.0)]


def run_shapes(size: int = 768, verbose: bool = False, reader: str = "both"):
    """The generated shapes (vase, bracket, sphere, cheese wedge), 2 copies of ID 7654321 with
    crc8, from :data:`SHAPE_VIEWS`, decoded without a length hint: a Tally per shape."""
    from layercode import shapes
    from layercode.benchstats import Tally
    from layercode.plan import make_plan

    code, tallies = 7654321, []
    for shape in ("vase", "bracket", "sphere", "cheese_wedge"):
        mesh = getattr(shapes, shape)()
        plan = make_plan(float(mesh.bounds[1][2] - mesh.bounds[0][2]), code, copies=2)
        tally = Tally(f"{shape} {size}²")
        for view in SHAPE_VIEWS:
            read_view({"no hint": tally}, mesh, plan, code, view, size, reader, shape if verbose else None)
        tallies.append(tally)
    return tallies


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--limit", type=int, default=40, help="meshes (default 40)")
    parser.add_argument("--views", type=int, default=2, help="views per mesh (default 2)")
    parser.add_argument("--size", type=int, default=2048, help="photo size (default 2048, as the paper)")
    parser.add_argument("--reader", choices=("both", "scan", "graph"), default="both")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    for tally in run_shapes(verbose=args.verbose, reader=args.reader):
        print(tally.line())
    if not DATA.is_dir():
        print(f"meshes: skipped, shared data absent ({DATA})")
        return 0
    tallies, skipped = run(args.limit, args.views, args.size, verbose=args.verbose, reader=args.reader)
    for how, tally in tallies.items():
        print(tally.line() + (f" ({skipped} meshes too small for the tag)" if skipped and how == "no hint" else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
