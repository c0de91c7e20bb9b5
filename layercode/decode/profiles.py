"""Profiles across the stripes: where to trace, the streamlines, and the runs they cross.

From the working-scale stripe value (0 black, 1 white; :func:`layercode.decode.scan.stripe_value`)
the local stripe normal comes from the structure tensor (:func:`normal_field`); from seeds
spread over the object (:func:`seed_points`) streamlines are traced along the normal in both
directions, all seeds at once (:func:`trace_streamlines`), sampling the value; lines traced
twice are dropped (:func:`distinct_streamlines`). Each profile is cut at its local mid-level
(:func:`level_profiles`) and becomes a row of run lengths with sub-pixel boundaries at the
0.5 crossings (:func:`profile_runs`).

All profiles go through each stage together, stored end to end with row offsets
(:class:`Profiles`, :class:`Runs`); the one-profile functions (:func:`level_profile`,
:func:`run_lengths`, :func:`distinct_profiles`, :func:`trace_profiles`) are one-row calls
of the batched ones.

Units: ``_px`` at the working scale (stripes about 6 px wide).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Profiles", "Runs", "ragged_index", "normal_field", "seed_points", "trace_streamlines", "trace_profiles",
           "distinct_streamlines", "distinct_profiles", "level_profiles", "level_profiles_windows", "level_profile",
           "profile_runs", "run_lengths", "row_offsets", "row_of"]


def normal_field(value: np.ndarray, mask: np.ndarray, width: float):
    """Stripe normals (nx, ny) and coherence (0–1), float32 H×W, from the structure tensor
    of ``value`` (gradient scale ``width``/3 px, averaging scale 1.5 ``width`` px, done at
    half size from 4 px on: normals within 0.1° of the full-size ones at the 99th percentile,
    on a render's working picture). The sign of a normal is arbitrary."""
    f = (np.clip(value, 0, 1) - 0.5).astype(np.float32, copy=False)
    f = cv2.copyTo(f, np.asarray(mask, bool).view(np.uint8), np.zeros_like(f))  # 0 outside the mask
    f = cv2.GaussianBlur(f, (0, 0), max(0.8, width / 3))
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    rho = max(1.5, 1.5 * width)
    h, w = f.shape
    half_size = ((w + 1) // 2, (h + 1) // 2)

    def average(product):
        if rho < 4:
            return cv2.GaussianBlur(product, (0, 0), rho)
        # at half size: the tensor is smooth over rho, and the blur 8× cheaper
        half = cv2.GaussianBlur(cv2.resize(product, half_size, interpolation=cv2.INTER_AREA), (0, 0), rho / 2)
        return cv2.resize(half, (w, h), interpolation=cv2.INTER_LINEAR)

    jxx, jxy, jyy = average(gx * gx), average(gx * gy), average(gy * gy)
    diff = jxx - jyy
    theta = 0.5 * np.arctan2(2 * jxy, diff)
    coherence = np.sqrt(diff ** 2 + 4 * jxy ** 2) / (jxx + jyy + 1e-12)
    return tuple(a.astype(np.float32, copy=False) for a in (np.cos(theta), np.sin(theta), coherence))


def seed_points(mask: np.ndarray, count: int, border_px: float = 2.0) -> np.ndarray:
    """About ``count`` seeds (x, y) on a square grid over ``mask`` at least ``border_px`` inside."""
    inner = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3) > border_px
    area = int(inner.sum())
    if area == 0:
        return np.zeros((0, 2), np.float32)
    spacing = max(1, int(math.sqrt(area / count)))
    off = spacing // 2
    ys, xs = np.nonzero(inner[off::spacing, off::spacing])
    return np.stack([xs * spacing + off, ys * spacing + off], 1).astype(np.float32)


class _Rows:
    """Rows stored end to end, row ``r`` at ``offsets[r]:offsets[r + 1]``."""

    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.offsets) - 1

    @property
    def sizes(self) -> np.ndarray:
        """Items per row (int64)."""
        return np.diff(self.offsets)


@dataclass(frozen=True)
class Profiles(_Rows):
    """Profiles stored end to end: profile ``i`` is ``values[offsets[i]:offsets[i + 1]]``
    (float32, the stripe value sampled every ``step_px`` from one end of its line to the
    other) and its samples' working-px (x, y) are the same rows of ``points`` (float32 n×2);
    ``offsets`` int64 (profiles + 1,)."""

    values: np.ndarray
    points: np.ndarray
    offsets: np.ndarray

    def lists(self) -> tuple[list, list]:
        """(values, points) as one array per profile."""
        cut = self.offsets[1:-1]
        return np.split(self.values, cut), np.split(self.points, cut)

    def take(self, which: np.ndarray) -> "Profiles":
        """The profiles ``which`` (indices), in that order."""
        which = np.asarray(which, np.int64)
        sizes = self.sizes[which]
        index = ragged_index(self.offsets[which], sizes)
        return Profiles(self.values[index], _take_points(self.points, index), row_offsets(sizes))


@dataclass(frozen=True)
class Runs(_Rows):
    """Run lengths of several profiles end to end: row ``r`` has the runs
    ``lengths[offsets[r]:offsets[r + 1]]`` (px, float64) with their centres (sample index
    along the profile, float64) in the same places of ``centres``; ``offsets`` int64."""

    lengths: np.ndarray
    centres: np.ndarray
    offsets: np.ndarray

    @staticmethod
    def join(parts: list) -> "Runs":
        """The rows of several :class:`Runs`, one after the other."""
        return Runs(np.concatenate([r.lengths for r in parts]), np.concatenate([r.centres for r in parts]),
                    row_offsets(np.concatenate([r.sizes for r in parts])))


def row_offsets(sizes: np.ndarray) -> np.ndarray:
    """Row offsets (int64, rows + 1) from row sizes."""
    out = np.zeros(len(sizes) + 1, np.int64)
    np.cumsum(sizes, out=out[1:])
    return out


def ragged_index(starts: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The indices ``starts[r] + 0 … sizes[r] − 1`` of every row ``r``, end to end (int64)."""
    sizes = np.asarray(sizes, np.int64)
    total = int(sizes.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    shift = np.asarray(starts, np.int64) - row_offsets(sizes)[:-1]
    return np.arange(total, dtype=np.int64) + np.repeat(shift, sizes)


def _take_points(points: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``points[index]`` of (x, y) float32 rows, each moved as one 8-byte item (fancy
    indexing a 2-D array is several times slower)."""
    points = np.ascontiguousarray(points, np.float32)
    return points.view(np.int64)[index, 0].view(np.float32).reshape(-1, 2)


def row_of(offsets: np.ndarray) -> np.ndarray:
    """The row of every element of a ragged array (int64)."""
    return np.repeat(np.arange(len(offsets) - 1, dtype=np.int64), np.diff(offsets))


def trace_streamlines(value, mask, nx, ny, coherence, seeds, step_px: float = 0.75, turn_cos: float = 0.8,
                      min_coherence: float = 0.3, max_steps: int | None = None) -> Profiles:
    """Streamlines along the normal from every seed, both ways, all seeds at once.

    Returns one profile per seed (:class:`Profiles`, possibly empty): the ``value``
    sampled (bilinear) every ``step_px`` along the seed's line, from one end to the other,
    and the (x, y) of every sample. A line stops at the mask edge, where the normal turns
    by more than acos(``turn_cos``) in one step or where the stripes lose coherence
    (``coherence`` < ``min_coherence``). ``nx``, ``ny``, ``coherence``: float32 H×W
    (:func:`normal_field`); ``seeds`` (x, y) working px.

    Each step gathers the field (nearest pixel) only at the lines still running; the
    samples are put in profile order once at the end and the value read there in one go.
    """
    h, w = value.shape
    s = len(seeds)
    if max_steps is None:
        max_steps = int(math.hypot(h, w) / step_px) + 1
    if s == 0:
        return Profiles(np.zeros(0, np.float32), np.zeros((0, 2), np.float32), np.zeros(1, np.int64))
    x = np.concatenate([seeds[:, 0], seeds[:, 0]]).astype(np.float32)  # lines 0…s−1 forwards, s…2s−1 back
    y = np.concatenate([seeds[:, 1], seeds[:, 1]]).astype(np.float32)
    xi, yi = x.astype(np.int32), y.astype(np.int32)
    dx, dy = nx[yi, xi].astype(np.float32), ny[yi, xi].astype(np.float32)
    dx[s:] *= -1
    dy[s:] *= -1
    line = np.arange(2 * s, dtype=np.int32)
    usable = mask & (coherence >= min_coherence)
    if turn_cos > 0:  # a zero normal where the field is not usable: |dot| = 0 < turn_cos stops the line
        normal = cv2.merge([np.asarray(nx, np.float32), np.asarray(ny, np.float32)])
        field = cv2.copyTo(normal, np.asarray(usable, bool).view(np.uint8), np.zeros_like(normal))
    else:
        field = cv2.merge([nx, ny, usable.astype(np.float32)])
    step = np.float32(step_px)
    got_lines, got_x, got_y = [], [], []
    for _ in range(max_steps):
        got = cv2.remap(field, x[None], y[None], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=(0, 0, 0, 0))[0]
        ex, ey = got[:, 0], got[:, 1]
        dot = ex * dx + ey * dy
        keep = np.abs(dot) >= turn_cos
        if turn_cos <= 0:
            keep &= got[:, 2] > 0.5
        if not keep.all():
            line, x, y, ex, ey, dot = line[keep], x[keep], y[keep], ex[keep], ey[keep], dot[keep]
            if not len(line):
                break
        got_lines.append(line)
        got_x.append(x)
        got_y.append(y)
        # the normal flipped to point ahead (sign: ±1, as |dot| ≥ turn_cos > 0 on every running line)
        flip = np.sign(dot) if turn_cos > 0 else np.where(dot < 0, np.float32(-1), np.float32(1))
        dx, dy = ex * flip, ey * flip
        if step != 1:
            x, y = x + step * dx, y + step * dy
        else:
            x, y = x + dx, y + dy
    if not got_lines:
        return Profiles(np.zeros(0, np.float32), np.zeros((0, 2), np.float32), np.zeros(s + 1, np.int64))
    # step-major records → profile order; at step 0 the backward lines (the last ones) repeat the seed
    n0 = int(np.searchsorted(got_lines[0], s))
    lines = np.concatenate([got_lines[0][:n0]] + got_lines[1:])
    k = np.repeat(np.arange(len(got_lines)), [n0] + [len(a) for a in got_lines[1:]])  # step
    count = np.bincount(lines, minlength=2 * s)
    forward, back = count[:s], count[s:]
    offsets = row_offsets(forward + back)
    seed_at = offsets[:-1] + back  # where a profile's seed sample goes
    k[lines >= s] *= -1  # the backward line runs towards the profile's start
    where = np.concatenate([seed_at, seed_at])[lines] + k
    xy = np.empty((len(where), 2), np.float32)
    xy[:, 0] = np.concatenate([got_x[0][:n0]] + got_x[1:])
    xy[:, 1] = np.concatenate([got_y[0][:n0]] + got_y[1:])
    points = np.empty((offsets[-1], 2), np.float32)
    points.view(np.int64)[where, 0] = xy.view(np.int64)[:, 0]  # (x, y) moved as one 8-byte item
    # the value at every sample (bilinear), in one go: per sample the same as step by step
    value = np.ascontiguousarray(value, np.float32)
    values = np.empty(len(points), np.float32)
    for i in range(0, len(points), 32000):  # (remap takes fewer than 2¹⁵ columns)
        values[i:i + 32000] = cv2.remap(value, points[None, i:i + 32000], None, cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REPLICATE)[0]
    return Profiles(values, points, offsets)


def trace_profiles(value, mask, nx, ny, coherence, seeds, step_px: float = 0.75, turn_cos: float = 0.8,
                   min_coherence: float = 0.3, max_steps: int | None = None):
    """:func:`trace_streamlines` as lists: (profiles, points), per seed the sampled
    ``value`` along its line (float32) and the (x, y) of every sample (n×2)."""
    return trace_streamlines(value, mask, nx, ny, coherence, seeds, step_px, turn_cos, min_coherence,
                             max_steps).lists()


def distinct_streamlines(profiles: Profiles, tolerance_px: float) -> Profiles:
    """:func:`distinct_profiles` on all profiles at once: the profiles of two or more
    samples whose two ends (rounded to cells of 2 ``tolerance_px``, either way round) no
    earlier profile had, in their order."""
    ok = np.nonzero(profiles.sizes >= 2)[0]
    a = np.round(profiles.points[profiles.offsets[ok]] / (2 * tolerance_px)).astype(int)
    b = np.round(profiles.points[profiles.offsets[ok + 1] - 1] / (2 * tolerance_px)).astype(int)
    swap = ((a[:, 0] > b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] > b[:, 1])))[:, None]
    cells = np.concatenate([np.where(swap, b, a), np.where(swap, a, b)], 1)
    if not len(cells):
        return profiles.take(ok)
    cells -= cells.min(0)
    _, first = np.unique(np.ravel_multi_index(cells.T, cells.max(0) + 1), return_index=True)  # one number per key
    return profiles.take(ok[np.sort(first)])


def distinct_profiles(profiles: list, points: list, tolerance_px: float) -> tuple[list, list]:
    """Drop the profiles traced again from another seed on the same streamline (both ends
    within ``tolerance_px`` of an earlier profile's ends, either way round): they read the
    same runs and would only repeat the same votes. Lists in and out (:func:`distinct_streamlines`)."""
    offsets = row_offsets(np.array([len(p) for p in profiles], np.int64))
    values = np.concatenate(profiles).astype(np.float32) if profiles else np.zeros(0, np.float32)
    pts = np.concatenate(points).reshape(-1, 2).astype(np.float32) if points else np.zeros((0, 2), np.float32)
    return distinct_streamlines(Profiles(values, pts, offsets), tolerance_px).lists()


def level_profile(profile: np.ndarray, window: int) -> np.ndarray:
    """``profile`` shifted so that its local midpoint is 0.5: the midpoint of the running
    maximum and minimum over ± ``window`` samples (shading darkens both colours alike, so a
    fixed 0.5 cut would merge layers in shadow; the window must span a marker). One
    profile of :func:`level_profiles`."""
    return level_profiles(profile, np.array([0, len(profile)], np.int64), window)


def run_lengths(profile: np.ndarray, step_px: float = 0.75, min_run_px: float = 1.0):
    """Complete runs of one profile: (lengths px, centre sample index), speckle merged.

    Boundaries are the 0.5 crossings of the interpolated value; the runs before the first
    and after the last boundary are cut by the line's ends and dropped. A run shorter than
    ``min_run_px`` joins its two neighbours into one run. One profile of :func:`profile_runs`.
    """
    runs = profile_runs(profile, np.array([0, len(profile)], np.int64), step_px, min_run_px)
    return runs.lengths, runs.centres


def level_profiles(values: np.ndarray, offsets: np.ndarray, window: int) -> np.ndarray:
    """:func:`level_profile` of every profile at once (``values`` float32 end to end, rows
    at ``offsets``; the result has the same rows).

    Each row is padded with ``window`` copies of its first and last sample, so one running
    maximum and minimum over all rows sees what the row alone would with replicated ends."""
    return level_profiles_windows(values, offsets, [window])[0]


def level_profiles_windows(values: np.ndarray, offsets: np.ndarray, windows: list) -> list:
    """:func:`level_profiles` for each of ``windows``, the rows padded once for the widest: a
    narrower window reaches no further into the copies, which all equal the end sample."""
    values = np.asarray(values, np.float32)
    sizes = np.diff(offsets)
    widest = max(windows)
    if widest < 1 or not len(values):
        return [values for _ in windows]
    first, last = offsets[:-1][sizes > 0], offsets[1:][sizes > 0] - 1
    copies = np.ones(len(values), np.int64)
    copies[first] += widest
    copies[last] += widest
    p = np.repeat(values, copies)[None]
    at = np.cumsum(copies) - copies  # where the copies of each sample start
    at[first] += widest
    short = np.repeat(sizes < 3, sizes)  # rows of fewer than 3 samples stay as they are
    out = []
    for window in windows:
        if window < 1:
            out.append(values)
            continue
        kernel = np.ones((1, 2 * window + 1), np.uint8)
        hi = cv2.dilate(p, kernel, borderType=cv2.BORDER_REPLICATE)[0][at]
        lo = cv2.erode(p, kernel, borderType=cv2.BORDER_REPLICATE)[0][at]
        levelled = values - (hi + lo) / 2 + np.float32(0.5)
        levelled[short] = values[short]
        out.append(levelled)
    return out


def _merge_speckle(starts: list, ends: list, step_px: float, min_run_px: float):
    """The speckle merging of :func:`run_lengths` on one row's runs (lists of boundaries),
    the shortest run first."""
    lengths = [(e - s) * step_px for s, e in zip(starts, ends)]
    while lengths:
        shortest = min(lengths)
        if shortest >= min_run_px:
            break
        i = lengths.index(shortest)
        if i == 0 or i == len(starts) - 1:  # at a line end: its merged run would be cut
            j0, j1 = (0, 2) if i == 0 else (i - 1, i + 1)
            del starts[j0:j1], ends[j0:j1], lengths[j0:j1]
        else:
            ends[i - 1] = ends[i + 1]
            lengths[i - 1] = (ends[i - 1] - starts[i - 1]) * step_px
            del starts[i:i + 2], ends[i:i + 2], lengths[i:i + 2]
    return np.asarray(starts, np.float64), np.asarray(ends, np.float64)


def profile_runs(values: np.ndarray, offsets: np.ndarray, step_px: float = 0.75, min_run_px: float = 1.0) -> Runs:
    """:func:`run_lengths` of every profile at once (``values`` end to end, rows at
    ``offsets``): one :class:`Runs` row per profile.

    Crossings and run lengths come from array operations on all rows. A short run with no
    other one within two runs of it merges the same in any order, so those merge all at
    once; only the rows with two short runs that close go through the (sequential)
    speckle merging."""
    values = np.asarray(values)
    rows = len(offsets) - 1
    if len(values) < 2:
        return Runs(np.zeros(0), np.zeros(0), np.zeros(rows + 1, np.int64))
    row = row_of(offsets)
    b = values > 0.5
    idx = np.nonzero((b[1:] != b[:-1]) & (row[1:] == row[:-1]))[0]  # a boundary between idx and idx + 1
    crow = row[idx]
    v0, v1 = values[idx], values[idx + 1]
    t = (idx - offsets[crow]) + (0.5 - v0) / (v1 - v0)  # sub-pixel boundary, samples from the row's start
    pair = np.nonzero(crow[1:] == crow[:-1])[0]  # boundaries pair[k] and pair[k] + 1 bound a complete run
    starts, ends = t[pair], t[pair + 1]
    run_row = crow[pair]
    lengths = (ends - starts) * step_px
    sizes = np.bincount(run_row, minlength=rows)
    short = np.nonzero(lengths < min_run_px)[0]
    if len(short):
        run_offsets = row_offsets(sizes)
        srow = run_row[short]
        tangled = np.unique(srow[1:][(srow[1:] == srow[:-1]) & (np.diff(short) < 3)])
        one = short[~np.isin(srow, tangled)]
        at, n = one - run_offsets[run_row[one]], sizes[run_row[one]]
        inner = (at > 0) & (at < n - 1)
        ends[one[inner] - 1] = ends[one[inner] + 1]  # the run before takes in the speckle and the run after
        keep = np.ones(len(starts), bool)
        keep[one] = False
        keep[one[at < n - 1] + 1] = False
        keep[one[(at == n - 1) & (at > 0)] - 1] = False  # (at the line's end a speckle goes with the run before)
        for r in tangled.tolist():
            a, e = run_offsets[r], run_offsets[r + 1]
            s, f = _merge_speckle(list(starts[a:e]), list(ends[a:e]), step_px, min_run_px)
            starts[a:a + len(s)], ends[a:a + len(s)] = s, f
            keep[a + len(s):e] = False
        starts, ends = starts[keep], ends[keep]
        sizes = np.bincount(run_row[keep], minlength=rows)
        lengths = (ends - starts) * step_px
    return Runs(lengths, (starts + ends) / 2, row_offsets(sizes))
