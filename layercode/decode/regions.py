"""The region graph of the paper's §4.1: flood-filled regions, their adjacency, boundary
pixels with normals and per-boundary-pixel thickness samples.

Thickness is measured along the boundary normal: from a boundary point, march across each
of the two regions until the next region is entered; a march that leaves the object (into
unused pixels) gives only a lower bound and is flagged as censored.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from layercode.decode.segment import BLACK, WHITE


@dataclass
class Regions:
    """``ids`` (int32 H×W, 0 = none), and per region id (index 0 unused): ``colour`` (1/2)
    and ``area`` (px)."""

    ids: np.ndarray
    colour: np.ndarray
    area: np.ndarray

    @property
    def count(self) -> int:
        return len(self.colour) - 1


def label_regions(labels: np.ndarray, min_area: int = 4) -> Regions:
    """Flood-fill (4-connected) the black and the white pixels into regions of at least
    ``min_area`` px; smaller specks become id 0."""
    ids = None
    colour, area = [np.zeros(1, np.int8)], [np.zeros(1, np.int64)]
    next_id = 1
    for value in (BLACK, WHITE):
        n, comp = cv2.connectedComponents((labels == value).view(np.uint8), connectivity=4)
        sizes = np.bincount(comp.ravel(), minlength=n)  # (faster than the component statistics)
        keep = sizes >= min_area
        keep[0] = False
        new = np.zeros(n, np.int32)
        new[keep] = np.arange(next_id, next_id + int(keep.sum()), dtype=np.int32)
        if ids is None:
            ids = np.take(new, comp)  # (np.take: twice as fast as new[comp])
        else:
            ids += np.take(new, comp)
        next_id += int(keep.sum())
        colour.append(np.full(int(keep.sum()), value, np.int8))
        area.append(sizes[keep].astype(np.int64))
    return Regions(ids, np.concatenate(colour), np.concatenate(area))


def _differ(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(right, down): bool masks over the flat pixels of ``image`` (H×W) whose right (resp.
    lower) 4-neighbour differs from them, both non-zero (none from the last column to the right)."""
    w = image.shape[1]
    flat = image.ravel()
    used = flat > 0
    # each pixel against the next one (not across a row's end), then against the one below
    right = flat[:-1] != flat[1:]
    right &= used[:-1]
    right &= used[1:]
    right[w - 1::max(w, 1)] = False
    down = flat[:-w] != flat[w:]
    down &= used[:-w]
    down &= used[w:]
    return right, down


def _pair_index(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 4-neighbour pairs of :func:`boundary_pairs` as flat pixel indices into ``ids``
    (row-major; right-hand pairs first, then downward ones, each in row-major order)."""
    right, down = _differ(ids)
    at_right, at_down = np.flatnonzero(right), np.flatnonzero(down)
    return np.concatenate([at_right, at_down]), np.concatenate([at_right + 1, at_down + ids.shape[1]])


def _rows_cols(flat: np.ndarray, w: int) -> np.ndarray:
    """Flat pixel indices → int32 n×2 (y, x)."""
    out = np.empty((len(flat), 2), np.int32)
    out[:, 0], out[:, 1] = np.divmod(flat, w)
    return out


def boundary_pairs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-neighbour pixel pairs lying in two different regions.

    Returns (p, q): int32 arrays n×2 of (y, x) with ``ids[p] != ids[q]``, both non-zero.
    """
    fp, fq = _pair_index(ids)
    return _rows_cols(fp, ids.shape[1]), _rows_cols(fq, ids.shape[1])


def layer_width(labels: np.ndarray) -> float:
    """Mean width (px) of the black and white stripes, from used area / boundary length.

    For straight stripes of width w, 4-neighbour boundary pairs per pixel average 4/(π w).
    """
    area = float(np.count_nonzero(labels > 0))
    pairs = sum(map(np.count_nonzero, _differ(labels)))
    if pairs == 0:
        return float("inf")
    return 4.0 / np.pi * area / pairs


_INDICATOR = np.zeros((1, 256), np.float32)
_INDICATOR[0, BLACK], _INDICATOR[0, WHITE] = 1.0, -1.0
"""Label → black-minus-white indicator (1 black, −1 white, 0 unused)."""


def _indicator_gradient(labels: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(gx, gy), float32 H×W: the Sobel gradient of the Gaussian-smoothed (``sigma`` px)
    black-minus-white indicator."""
    f = cv2.LUT(labels.astype(np.uint8, copy=False), _INDICATOR)
    f = cv2.GaussianBlur(f, (0, 0), sigma)
    return cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)


def _unit(gx: np.ndarray, gy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.sqrt(gx * gx + gy * gy) + 1e-12
    return gx / norm, gy / norm


def normal_field(labels: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (nx, ny), float32 H×W, pointing from white towards black: the gradient
    of the Gaussian-smoothed (``sigma`` px) black-minus-white indicator."""
    return _unit(*_indicator_gradient(labels, sigma))


@dataclass
class Boundary:
    """Boundary points between adjacent regions, split into connected pieces.

    One row per 4-neighbour pixel pair (``p`` in region ``a``, ``q`` in region ``b``, a < b;
    (y, x) int32); ``segment`` numbers the connected boundary piece the pair lies on, a piece
    being one region pair and one quadrant of normal direction (so the two sides of a stripe
    are different pieces even where the boundary wraps round its tip). ``seg_a``/``seg_b``
    give each piece's regions and ``seg_map`` (int32 H×W, −1 = none) a piece at each pixel.
    """

    p: np.ndarray
    q: np.ndarray
    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    segment: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_map: np.ndarray

    @property
    def segments(self) -> int:
        return len(self.seg_a)


def boundary(ids: np.ndarray, labels: np.ndarray, sigma: float, cell_px: float = 0.0) -> Boundary:
    """All boundary pairs with their unit normal (from a into b, ``sigma`` px smoothing) and
    their piece: connected, one normal quadrant, and within one ``cell_px`` square of a grid
    (0 = no grid) so that a piece is local."""
    h, w = ids.shape
    fp, fq = _pair_index(ids)  # flat pixel indices; p is made the pixel in the lower id
    flat_ids = ids.ravel()
    ia, ib = np.take(flat_ids, fp), np.take(flat_ids, fq)
    swap = ia > ib
    fp, fq = np.where(swap, fq, fp), np.where(swap, fp, fq)
    ia, ib = np.minimum(ia, ib), np.maximum(ia, ib)
    p, q = _rows_cols(fp, w), _rows_cols(fq, w)
    # the normal field only where it is needed: at both pixels of every pair
    gx, gy = _indicator_gradient(labels, sigma)
    gx, gy = gx.ravel(), gy.ravel()
    nxp, nyp = _unit(np.take(gx, fp), np.take(gy, fp))
    nxq, nyq = _unit(np.take(gx, fq), np.take(gy, fq))
    g = np.stack([nxp + nxq, nyp + nyq], 1)
    square = g * g  # (np.linalg.norm(g, axis=1), its sum written out: faster for two columns)
    g /= (np.sqrt(square[:, 0] + square[:, 1]) + 1e-12)[:, None]
    # g points towards black; the normal from a into b points towards b's colour.
    b_black = np.take(labels.ravel(), fq) == BLACK
    normal = np.where(b_black[:, None], g, -g).astype(np.float32)
    ribbon = np.zeros(ids.shape, np.uint8)
    ribbon.ravel()[fp] = 1
    ribbon.ravel()[fq] = 1
    _, comp = cv2.connectedComponents(ribbon, connectivity=8)
    quadrant = ((np.arctan2(normal[:, 1], normal[:, 0]) + np.pi) / (np.pi / 2)).astype(np.int64) % 4
    pair = ia.astype(np.int64) * (int(ib.max(initial=0)) + 1) + ib
    key = np.take(comp.ravel(), fp).astype(np.int64) * 4 + quadrant
    if cell_px > 0:
        cols = int(ids.shape[1] // cell_px) + 1
        # (each row's and column's cell looked up: the division once per row and column)
        row_cell, col_cell = (np.arange(h) // cell_px).astype(np.int64), (np.arange(w) // cell_px).astype(np.int64)
        key = key * ((int(ids.shape[0] // cell_px) + 1) * cols) + np.take(row_cell, p[:, 0]) * cols \
            + np.take(col_cell, p[:, 1])
    key = key * (int(pair.max(initial=0)) + 1) + pair
    uniq, segment = np.unique(key, return_inverse=True)
    first = np.zeros(len(uniq), np.int64)
    first[segment[::-1]] = np.arange(len(segment))[::-1]
    seg_map = np.full(ids.shape, -1, np.int32)
    seg_map.ravel()[fp] = segment
    seg_map.ravel()[fq] = segment
    return Boundary(p, q, ia, ib, normal, segment.astype(np.int64, copy=False), ia[first], ib[first], seg_map)


def _piece_maps(bnd: Boundary, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(right, down): int32 H×W maps of the piece of the pair from each pixel to its right
    (resp. lower) neighbour, −1 where that pair is no boundary pair."""
    h, w = shape
    right = np.full(h * w, -1, np.int32)
    down = np.full(h * w, -1, np.int32)
    lo = np.minimum(bnd.p, bnd.q)
    lo = lo[:, 0].astype(np.int64) * w + lo[:, 1]
    across = bnd.p[:, 0] == bnd.q[:, 0]
    right[lo[across]] = bnd.segment[across]
    down[lo[~across]] = bnd.segment[~across]
    return right.reshape(shape), down.reshape(shape)


def far_piece(bnd: Boundary, ids: np.ndarray, region: np.ndarray, nxt: np.ndarray, at: np.ndarray,
              inside: np.ndarray, censored: np.ndarray) -> np.ndarray:
    """The boundary piece where each march left ``region`` into ``nxt`` (−1 when none).

    The exit step (last pixel inside → first pixel outside) is looked up as a boundary pair;
    a diagonal step is tried through either corner pixel; else the piece drawn at the exit
    pixel is used if it joins the right two regions.
    """
    h, w = ids.shape
    if "_piece_maps" not in bnd.__dict__:  # made once per boundary
        bnd.__dict__["_piece_maps"] = _piece_maps(bnd, (h, w))
    right, down = bnd.__dict__["_piece_maps"]
    right, down, flat_ids = right.ravel(), down.ravel(), ids.ravel()
    out = np.full(len(region), -1, np.int64)

    def lookup(y1, x1, y2, x2):
        """The piece of the pair (y1, x1)–(y2, x2) when they are 4-neighbours, else −1."""
        lo = np.minimum(y1, y2) * w + np.minimum(x1, x2)
        dy, dx = np.abs(y1 - y2), np.abs(x1 - x2)
        return np.where((dy == 0) & (dx == 1), np.take(right, lo),
                        np.where((dy == 1) & (dx == 0), np.take(down, lo), -1))

    # each try only on the (uncensored) marches the tries before left unresolved; pixels
    # off the image count as its edge pixels
    todo = np.flatnonzero(~censored)
    ay, ax = np.clip(at[todo, 0], 0, h - 1), np.clip(at[todo, 1], 0, w - 1)
    iy, ix = np.clip(inside[todo, 0], 0, h - 1), np.clip(inside[todo, 1], 0, w - 1)
    piece = lookup(iy, ix, ay, ax)
    for first_y in (True, False):  # corner (y inside, x at), then (y at, x inside)
        hit = piece >= 0
        out[todo[hit]] = piece[hit]
        left = ~hit
        todo, ay, ax, iy, ix = todo[left], ay[left], ax[left], iy[left], ix[left]
        cy, cx = (iy, ax) if first_y else (ay, ix)
        in_region = np.take(flat_ids, cy * w + cx) == region[todo]
        piece = lookup(np.where(in_region, cy, iy), np.where(in_region, cx, ix),
                       np.where(in_region, ay, cy), np.where(in_region, ax, cx))
    hit = piece >= 0
    out[todo[hit]] = piece[hit]
    out[todo[~hit]] = np.take(bnd.seg_map.ravel(), ay[~hit] * w + ax[~hit])
    ok = out >= 0
    pa, pb = bnd.seg_a[np.maximum(out, 0)], bnd.seg_b[np.maximum(out, 0)]
    match = ok & (((pa == region) & (pb == nxt)) | ((pb == region) & (pa == nxt)))
    return np.where(match, out, -1)


@dataclass
class Samples:
    """Thickness samples at boundary points, one row per sampled pair of a :class:`Boundary`.

    ``segment``: the boundary piece; ``point`` (x, y) px; ``normal`` unit (x, y) from a into b;
    ``h_a``, ``h_b``: thickness (px) of a and b along the normal; ``cens_a``/``cens_b``: the
    march left the object (the thickness is a lower bound); ``far_a``/``far_b``: the boundary
    piece reached on the far side of a (resp. b), −1 when none.
    """

    segment: np.ndarray
    a: np.ndarray
    b: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    h_a: np.ndarray
    h_b: np.ndarray
    cens_a: np.ndarray
    cens_b: np.ndarray
    far_a: np.ndarray
    far_b: np.ndarray

    def __len__(self) -> int:
        return len(self.a)


def argsort_stable(key: np.ndarray, values: np.ndarray | None = None) -> np.ndarray:
    """``np.argsort(key, kind="stable")``, faster: the (vectorised) default sort, which
    gives the same permutation when no two keys are equal; else, or with NaN keys, the
    stable sort. With ``values`` (what the caller reads in key order), ties between equal
    keys holding equal values may stay in any order: only the values read are the same."""
    order = np.argsort(key)
    if len(order) > 1:
        ordered = key[order]
        tied = ordered[1:] == ordered[:-1]
        if values is not None:
            v = values[order]
            tied &= ~(v[1:] == v[:-1])
        if ordered[-1] != ordered[-1] or tied.any():
            return np.argsort(key, kind="stable")
    return order


def pick_per_group(group: np.ndarray, limit: int, seed: int = 0) -> np.ndarray:
    """Indices of at most ``limit`` random rows per value of ``group``."""
    rng = np.random.default_rng(seed)
    order = argsort_stable(group + rng.random(len(group)))  # by group, then at random
    sorted_key = group[order]
    starts = np.r_[0, np.nonzero(np.diff(sorted_key))[0] + 1]
    rank = np.arange(len(group)) - np.repeat(starts, np.diff(np.r_[starts, len(group)]))
    return np.sort(order[rank < limit])


def bilinear(field: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """``field`` (H×W float32) at sub-pixel positions ``pos`` (n×2 (x, y))."""
    if len(pos) == 0:
        return np.zeros(0, np.float32)
    mx = np.ascontiguousarray(pos[:, 0], np.float32).reshape(1, -1)
    my = np.ascontiguousarray(pos[:, 1], np.float32).reshape(1, -1)
    return cv2.remap(field, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]


def march(ids: np.ndarray, start: np.ndarray, direction: np.ndarray, region: np.ndarray,
          max_len: float, step: float = 1.0, score: np.ndarray | None = None,
          sign: np.ndarray | None = None, pixels: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walk from ``start`` (n×2 (x, y)) along ``direction`` while inside ``region`` (n,).

    Returns (length px, censored bool, region reached, pixel reached and last pixel inside
    (n×2 (y, x) each)). The exit
    lies within the last step; with a colour ``score`` field (> 0 inside when multiplied by
    ``sign``) it is placed at the score's zero crossing (sub-pixel), else mid-step. Censored
    when the walk met unused pixels, the image edge or ``max_len``. ``pixels`` False leaves
    the two pixels at 0 (when only the lengths are wanted).

    The steps go to t = step/2, 3·step/2, … ≤ ``max_len`` px (pixel = rint(start + t ·
    direction) in float32); each walk's first step out is found first, everything else is
    worked out from it at the end.
    """
    n = len(start)
    h, w = ids.shape
    sx, sy = start[:, 0].astype(np.float32), start[:, 1].astype(np.float32)
    dx, dy = direction[:, 0].astype(np.float32), direction[:, 1].astype(np.float32)
    # the pixel stepped to is looked up by cv2.remap (nearest: rint, as np.rint, 0 off the
    # image; the coordinates laid 1024 to a row: it takes < 2**15 a row) or, on images of 2**15
    # px or more a side, by flat index in a frame of zeros wide enough that no step leaves it
    # (else one pixel wide and the steps clipped to it), computed in float32 (exact below 2**24
    # pixels; beyond, float64); region ids are looked up as uint16 where they fit (faster)
    reach = float(np.abs(direction).max(initial=0.0)) * (max_len + step) + 2
    pad = int(reach) + 1 if reach < 64 else 1
    small = n == 0 or (max(int(ids.max(initial=0)), int(region.max())) < 2 ** 16 and int(region.min()) >= 0)
    framed = np.zeros((h + 2 * pad, w + 2 * pad), np.uint16 if small else np.int32)
    framed[pad: pad + h, pad: pad + w] = ids
    flat = framed.ravel()
    by_remap = max(h, w) < 2 ** 15
    source = framed[pad: pad + h, pad: pad + w] if by_remap else None
    ftype = np.float32 if framed.size < 2 ** 24 else np.float64
    wide, offset = ftype(w + 2 * pad), ftype(pad * (w + 2 * pad) + pad)
    ts = []  # the distances stepped to, accumulated as t += step
    t = step / 2
    while t <= max_len:
        ts.append(t)
        t += step
    # the walks stepped: all of ``rows`` (indices into the n walks), of which ``live`` are
    # still inside after ``inside`` steps (a walk's exit step, once it is not live); the rows
    # are thinned out (and their exits stored) when fewer than 3/4 of them are live
    out_at = np.full(n, -1, np.int64)  # the step of each walk's exit (−1: none)
    rows = np.arange(n)
    live = np.ones(n, bool)
    inside = np.zeros(n, np.int16 if len(ts) < 2 ** 15 else np.int64)
    count = n
    ax, ay, adx, ady = sx, sy, dx, dy
    want = region.astype(framed.dtype)
    maps = np.zeros((2, -(-n // 1024), 1024), np.float32)  # (reused)
    xs, ys, done = maps[0].ravel(), maps[1].ravel(), np.empty(n, bool)
    for k, t in enumerate(ts):
        if not count:
            break
        tt = np.float32(t)
        m = rows.size
        xr, yr, out = xs[:m], ys[:m], done[:m]
        np.add(ax, np.multiply(tt, adx, out=xr), out=xr)
        np.add(ay, np.multiply(tt, ady, out=yr), out=yr)
        if by_remap:
            used = -(-m // 1024)
            found = cv2.remap(source, maps[0, :used], maps[1, :used], cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT).ravel()[:m]
        else:
            np.rint(xr, out=xr)
            np.rint(yr, out=yr)
            if pad == 1:
                np.clip(xr, -1, w, out=xr)
                np.clip(yr, -1, h, out=yr)
            lin = np.multiply(yr, wide, out=yr) if ftype is np.float32 else yr.astype(ftype) * wide
            lin += xr
            lin += offset
            found = np.take(flat, lin.astype(np.intp))
        np.not_equal(found, want, out=out)
        out &= live
        left = np.count_nonzero(out)
        live ^= out
        np.add(inside, live.view(np.uint8), out=inside)
        count -= left
        if count < 0.75 * m:
            out_at[rows] = inside
            keep = np.flatnonzero(live)
            rows, live, inside, want = rows[keep], live[keep], inside[keep], want[keep]
            ax, ay, adx, ady = ax[keep], ay[keep], adx[keep], ady[keep]
    out_at[rows] = np.where(live, -1, inside)
    # the exits: the pixel stepped to there and the one before (as computed on the way), for
    # every walk at once (the walks without one: at the first step, then put back)
    length = np.full(n, max_len, np.float32)
    reached = np.zeros(n, np.int32)
    where = np.zeros((n, 2), np.int64)
    last = np.zeros((n, 2), np.int64) if not pixels else np.rint(start[:, ::-1]).astype(np.int64)
    hit = out_at >= 0
    if hit.any():
        t64 = np.array(ts)[np.maximum(out_at, 0)]
        tt = t64.astype(np.float32)
        fx = np.add(sx, np.multiply(tt, dx, out=xs[:n]), out=xs[:n])
        fy = np.add(sy, np.multiply(tt, dy, out=ys[:n]), out=ys[:n])
        if pixels or not by_remap:
            xr, yr = np.minimum(np.maximum(np.rint(fx), -1), w), np.minimum(np.maximum(np.rint(fy), -1), h)
        if by_remap:
            found = cv2.remap(source, maps[0], maps[1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT).ravel()[:n]
        else:
            found = framed[yr.astype(np.intp) + pad, xr.astype(np.intp) + pad]
        reached = np.where(hit, found, 0).astype(np.int32)
        est = (t64 - step / 2).astype(np.float32)
        if score is not None:
            t0 = np.maximum(t64 - step, 0.0)
            f1 = bilinear(score, start + t0.astype(direction.dtype)[:, None] * direction) * sign
            f2 = bilinear(score, np.stack([sx + tt * dx, sy + tt * dy], 1)) * sign
            cross = (f1 > 0) & (f2 < 0)
            frac = np.where(cross, f1 / np.where(cross, f1 - f2, 1.0), 0.5)
            est = np.where(cross, t0.astype(np.float32) + (t64 - t0).astype(np.float32) * frac, est)
        length = np.where(hit, est, length)
        if pixels:
            where[:, 0], where[:, 1] = yr, xr
            where[~hit] = 0
            later = hit & (t64 > step)
            back = (t64 - step).astype(np.float32)
            last[later, 0] = np.minimum(np.maximum(np.rint(sy + back * dy), -1), h)[later]
            last[later, 1] = np.minimum(np.maximum(np.rint(sx + back * dx), -1), w)[later]
    return length, reached == 0, reached, where, last


def thickness_samples(ids: np.ndarray, bnd: Boundary, max_len: float, per_segment: int = 32,
                      seed: int = 0, score: np.ndarray | None = None,
                      colour: np.ndarray | None = None, far: bool = True) -> Samples:
    """Thickness of both regions at up to ``per_segment`` points of each boundary piece,
    measured by marching along the normal (at most ``max_len`` px); ``far``: also find the
    piece each march reached (else ``far_a``/``far_b`` are all −1).

    With the colour ``score`` field (float32 H×W, > 0 for white) and the regions' ``colour``
    the boundary points and the exits are placed sub-pixel at the score's zero crossings."""
    keep = pick_per_group(bnd.segment, per_segment, seed)
    p, q = np.take(bnd.p, keep, axis=0), np.take(bnd.q, keep, axis=0)  # (rows: faster than [keep])
    ia, ib = bnd.a[keep], bnd.b[keep]
    normal = np.take(bnd.normal, keep, axis=0)
    seg = bnd.segment[keep]
    point = ((p + q)[:, ::-1] / 2.0).astype(np.float32)
    sign_a = sign_b = None
    if score is not None and colour is not None:
        sign_a = np.where(colour[ia] == WHITE, 1.0, -1.0).astype(np.float32)
        sign_b = -sign_a
        fp = score[p[:, 0], p[:, 1]] * sign_a
        fq = score[q[:, 0], q[:, 1]] * sign_a
        ok = (fp > 0) & (fq < 0)
        lam = np.where(ok, fp / np.where(ok, fp - fq, 1.0), 0.5)
        point = (p[:, ::-1] + lam[:, None] * (q - p)[:, ::-1]).astype(np.float32)
    # into b along the normal and into a against it, as one march (each walk is on its own)
    n = len(seg)
    region = np.concatenate([ib, ia])
    marched = march(ids, np.concatenate([point, point]), np.concatenate([normal, -normal]), region, max_len,
                    score=score, sign=None if sign_a is None else np.concatenate([sign_b, sign_a]), pixels=far)
    length, cens = marched[0], marched[1]
    far_b = far_a = np.full(n, -1, np.int64)
    if far:
        far_b, far_a = np.split(far_piece(bnd, ids, region, *marched[2:], cens), [n])
    return Samples(seg, ia, ib, point, normal, length[n:], length[:n], cens[n:], cens[:n], far_a, far_b)
