"""Benchmark: large phone-like photos read whole and at the size the readers need
(``python -m layercode.bench_photos``).

Real meshes from ../shared/data/meshes, each tagged with 2 copies of a 24-bit ID + CRC-8
along its longest axis, are rendered from sampled views at ``--size``² (default 6144², about
a 38 Mpx phone photo; 30–70 px stripes), composited on a grey table with sensor noise and
saved as JPEGs (quality 90, 4:2:0), as in :mod:`layercode.bench_meshes`. Each photo is read
twice from its file: whole (``read_photo``), and at the size the readers need
(``read_for_decoding``, which decodes a JPEG with wide stripes at 1/2–1/8 of its size). Prints
read / misread / refused for both, and the median seconds spent reading the file, decoding,
and both — what a quality check waits for after the photo is taken.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

from layercode.benchstats import Tally, percentile
from layercode.bench_meshes import DATA, tagged_meshes, views, write_jpeg_photo

COPIES = 2


def make_photos(folder: Path, limit: int, per_mesh: int, size: int, seed: int = 7) -> list[tuple[Path, int]]:
    """Render and save the photos into ``folder``: [(path, ID)]."""
    from layercode.render import render_plan

    rng = random.Random(seed)
    out = []
    for _, mesh, plan, code in tagged_meshes(limit, seed, COPIES):
        if plan is None:
            continue
        for view in views(per_mesh, rng):
            photo = folder / f"{code}_{view[0]:.0f}_{view[1]:.0f}.jpg"
            write_jpeg_photo(render_plan(mesh, plan, view=view, size=size), photo)
            out.append((photo, code))
    return out


def read_each(photos: list[tuple[Path, int]], reader: str = "both") -> dict[str, tuple[Tally, list, list]]:
    """Each photo read whole and at the size needed: {how: (tally of decode seconds, read
    seconds, read + decode seconds)}."""
    from layercode.decode import read_for_decoding, read_photo
    from layercode.decode.readers import read_tag

    ways = {"whole": read_photo, "at the size needed": read_for_decoding}
    out = {how: (Tally(f"{how}"), [], []) for how in ways}
    for path, code in photos:
        for how, read in ways.items():
            started = time.perf_counter()
            photo = read(path)
            reading = time.perf_counter() - started
            result = read_tag(photo, reader)
            tally, reads, totals = out[how]
            tally.add(result.found, result.id == code, result.seconds)
            reads.append(reading)
            totals.append(reading + result.seconds)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m layercode.bench_photos", description=__doc__.split("\n")[0])
    parser.add_argument("--limit", type=int, default=8, help="meshes (default 8)")
    parser.add_argument("--views", type=int, default=2, help="views per mesh (default 2)")
    parser.add_argument("--size", type=int, default=6144, help="photo size (default 6144)")
    args = parser.parse_args(argv)
    if not DATA.is_dir():
        print(f"photos: skipped, shared data absent ({DATA})")
        return 0
    with tempfile.TemporaryDirectory() as folder:
        photos = make_photos(Path(folder), args.limit, args.views, args.size)
        for how, (tally, reads, totals) in read_each(photos).items():
            print(f"{args.size}² JPEG, {tally.line()}")
            print(f"    reading the file {percentile(reads, 50):.3f} s, decoding {tally.percentile(50):.3f} s, "
                  f"both {percentile(totals, 50):.3f} s (medians)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
