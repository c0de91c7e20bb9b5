"""Benchmark: false accepts on striped objects that carry no tag of ours:
``python -m layercode.bench_untagged``.

The real meshes of ``bench_meshes``, printed in the same two colours along their longest
axis, but with layers that are not a LayerCode tag with check bits:

- ``foreign tag``: a raw 32-bit tag (random bits, no check bits: a tag of another format,
  like the paper authors' images) — markers, ratios and copies all as ours, so the reader
  finds a consistent string and only the CRC-8 can refuse it (it passes 1 time in 256);
- ``random layers``: alternating colours, thicknesses drawn uniformly from 0.6–4.4 h;
- ``even layers``: alternating colours, all h thick (an ordinary two-colour striped print).

Each is rendered at 2048² from one view and read by the default reader without a length
hint (24-bit IDs + CRC-8 expected), from the render (alpha) and as a JPEG photo
(:func:`layercode.bench_meshes.jpeg_photo`). Every tag reported is a false accept.
"""

from __future__ import annotations

import argparse
import gzip
import random
import sys

import numpy as np

KINDS = ("foreign tag", "random layers", "even layers")


def layer_edges(kind: str, height: float, h: float, rng: random.Random) -> np.ndarray:
    """Layer boundaries (mm from the part's lowest point to its ``height``) of ``random
    layers`` or ``even layers`` with baseline thickness ``h`` (mm); the foreign tag's are its
    plan's (:func:`layercode.render.plan_bands`)."""
    edges = [0.0]
    while edges[-1] < height:
        edges.append(edges[-1] + (h if kind == "even layers" else rng.uniform(0.6, 4.4) * h))
    edges[-1] = height
    return np.asarray(edges)


def run(limit: int = 40, size: int = 2048, seed: int = 7, verbose: bool = False, reader: str = "both"):
    """{(kind, "render" | "JPEG photo"): Tally} over the first ``limit`` meshes."""
    import trimesh

    from layercode.bench_meshes import jpeg_photo, sample_meshes, views
    from layercode.benchstats import Tally
    from layercode.decode import photo_from_array
    from layercode.decode.readers import read_tag
    from layercode.errors import LayerCodeError
    from layercode.mesh import extent_along, longest_axis
    from layercode.payload import PayloadFormat
    from layercode.plan import make_plan
    from layercode.render import DEFAULT_COLORS, plan_bands, render_photo

    tallies = {(kind, how): Tally(f"{kind}, {how}") for kind in KINDS for how in ("render", "JPEG photo")}
    rng = random.Random(seed)
    colours = [DEFAULT_COLORS["black"], DEFAULT_COLORS["white"]]
    for path in sample_meshes(limit, seed):
        mesh = trimesh.load(gzip.open(path), file_type="ply")
        axis = longest_axis(mesh)
        low, high = extent_along(mesh, axis)
        try:
            plan = make_plan(high - low, rng.getrandbits(32) | 1, PayloadFormat(bits=32, check="none"),
                             copies=3, axis=axis)
        except LayerCodeError:
            continue
        for kind in KINDS:
            if kind == "foreign tag":
                edges, bands = plan_bands(plan)
            else:
                edges = layer_edges(kind, high - low, plan.h_mm, rng)
                bands = [colours[i % 2] for i in range(len(edges) - 1)]
            view = views(1, rng)[0]
            rgba = render_photo(mesh, edges, bands, axis, view=view, size=size)
            for how, photo in (("render", photo_from_array(rgba)), ("JPEG photo", jpeg_photo(rgba))):
                result = read_tag(photo, reader)
                tallies[kind, how].add(result.found, False, result.seconds)
                if verbose:
                    verdict = f"FALSE ACCEPT id {result.id}" if result.found else f"refused: {result.reason}"
                    print(f"  {path.name} {kind} view {view[0]:.0f},{view[1]:.0f} ({how}): {verdict}",
                          file=sys.stderr)
    return tallies


def line(tally) -> str:
    median = tally.percentile(50)
    ms = "–" if median != median else f"{median * 1000:.1f} ms"
    return (f"{tally.name:<28} {tally.total:>5} images: {tally.misread:>3} false accepts, "
            f"{tally.refused:>5} refused; median {ms:>9} per image")


def main(argv=None) -> int:
    from layercode.bench_meshes import DATA

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--limit", type=int, default=40, help="meshes (default 40)")
    parser.add_argument("--size", type=int, default=2048, help="photo size (default 2048)")
    parser.add_argument("--reader", choices=("both", "scan", "graph"), default="both")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    if not DATA.is_dir():
        print(f"untagged meshes: skipped, shared data absent ({DATA})")
        return 0
    tallies = run(args.limit, args.size, verbose=args.verbose, reader=args.reader)
    for tally in tallies.values():
        print(line(tally))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
