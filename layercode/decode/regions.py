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
    """``ids`` (int32 H×W, 0 = none), and per region id (index 0 unused): ``colour`` (1/2),
    ``area`` (px) and ``centroid`` ((x, y) px)."""

    ids: np.ndarray
    colour: np.ndarray
    area: np.ndarray
    centroid: np.ndarray

    @property
    def count(self) -> int:
        return len(self.colour) - 1


def label_regions(labels: np.ndarray, min_area: int = 4) -> Regions:
    """Flood-fill (4-connected) the black and the white pixels into regions of at least
    ``min_area`` px; smaller specks become id 0."""
    ids = np.zeros(labels.shape, np.int32)
    colour, area, centroid = [0], [0], [(0.0, 0.0)]
    next_id = 1
    for value in (BLACK, WHITE):
        n, comp, stats, cents = cv2.connectedComponentsWithStats((labels == value).astype(np.uint8), connectivity=4)
        sizes = stats[:, cv2.CC_STAT_AREA]
        keep = sizes >= min_area
        keep[0] = False
        new = np.zeros(n, np.int32)
        new[keep] = np.arange(next_id, next_id + int(keep.sum()), dtype=np.int32)
        ids += new[comp]
        next_id += int(keep.sum())
        colour += [value] * int(keep.sum())
        area += sizes[keep].tolist()
        centroid += [tuple(c) for c in cents[keep]]
    return Regions(ids, np.array(colour, np.int8), np.array(area, np.int64), np.array(centroid, np.float64))


def boundary_pairs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-neighbour pixel pairs lying in two different regions.

    Returns (p, q): int32 arrays n×2 of (y, x) with ``ids[p] != ids[q]``, both non-zero.
    """
    out_p, out_q = [], []
    for dy, dx in ((0, 1), (1, 0)):
        a = ids[: ids.shape[0] - dy, : ids.shape[1] - dx]
        b = ids[dy:, dx:]
        ys, xs = np.nonzero((a != b) & (a > 0) & (b > 0))
        p = np.stack([ys, xs], 1).astype(np.int32)
        out_p.append(p)
        out_q.append(p + np.array([dy, dx], np.int32))
    return np.concatenate(out_p), np.concatenate(out_q)


def layer_width(labels: np.ndarray) -> float:
    """Mean width (px) of the black and white stripes, from used area / boundary length.

    For straight stripes of width w, 4-neighbour boundary pairs per pixel average 4/(π w).
    """
    used = labels > 0
    area = float(used.sum())
    pairs = 0
    for dy, dx in ((0, 1), (1, 0)):
        a = labels[: labels.shape[0] - dy, : labels.shape[1] - dx]
        b = labels[dy:, dx:]
        pairs += int(((a != b) & (a > 0) & (b > 0)).sum())
    if pairs == 0:
        return float("inf")
    return 4.0 / np.pi * area / pairs


def normal_field(labels: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (nx, ny), float32 H×W, pointing from white towards black: the gradient
    of the Gaussian-smoothed (``sigma`` px) black-minus-white indicator."""
    f = (labels == BLACK).astype(np.float32) - (labels == WHITE).astype(np.float32)
    f = cv2.GaussianBlur(f, (0, 0), sigma)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    norm = np.sqrt(gx * gx + gy * gy) + 1e-12
    return gx / norm, gy / norm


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
    p, q = boundary_pairs(ids)
    ia, ib = ids[p[:, 0], p[:, 1]], ids[q[:, 0], q[:, 1]]
    swap = ia > ib
    p[swap], q[swap] = q[swap].copy(), p[swap].copy()
    ia, ib = np.minimum(ia, ib), np.maximum(ia, ib)
    nx, ny = normal_field(labels, sigma)
    g = np.stack([nx[p[:, 0], p[:, 1]] + nx[q[:, 0], q[:, 1]], ny[p[:, 0], p[:, 1]] + ny[q[:, 0], q[:, 1]]], 1)
    g /= np.linalg.norm(g, axis=1, keepdims=True) + 1e-12
    # g points towards black; the normal from a into b points towards b's colour.
    b_black = labels[q[:, 0], q[:, 1]] == BLACK
    normal = np.where(b_black[:, None], g, -g).astype(np.float32)
    ribbon = np.zeros(ids.shape, np.uint8)
    ribbon[p[:, 0], p[:, 1]] = 1
    ribbon[q[:, 0], q[:, 1]] = 1
    _, comp = cv2.connectedComponents(ribbon, connectivity=8)
    quadrant = ((np.arctan2(normal[:, 1], normal[:, 0]) + np.pi) / (np.pi / 2)).astype(np.int64) % 4
    pair = ia.astype(np.int64) * (int(ib.max(initial=0)) + 1) + ib
    key = comp[p[:, 0], p[:, 1]].astype(np.int64) * 4 + quadrant
    if cell_px > 0:
        cols = int(ids.shape[1] // cell_px) + 1
        key = key * ((int(ids.shape[0] // cell_px) + 1) * cols) + (p[:, 0] // cell_px).astype(np.int64) * cols \
            + (p[:, 1] // cell_px).astype(np.int64)
    key = key * (int(pair.max(initial=0)) + 1) + pair
    uniq, segment = np.unique(key, return_inverse=True)
    first = np.zeros(len(uniq), np.int64)
    first[segment[::-1]] = np.arange(len(segment))[::-1]
    seg_map = np.full(ids.shape, -1, np.int32)
    seg_map[p[:, 0], p[:, 1]] = segment
    seg_map[q[:, 0], q[:, 1]] = segment
    return Boundary(p, q, ia, ib, normal, segment.astype(np.int64), ia[first], ib[first], seg_map)


def _piece_maps(bnd: Boundary, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(right, down): int32 H×W maps of the piece of the pair from each pixel to its right
    (resp. lower) neighbour, −1 where that pair is no boundary pair."""
    right = np.full(shape, -1, np.int32)
    down = np.full(shape, -1, np.int32)
    lo = np.minimum(bnd.p, bnd.q)
    across = bnd.p[:, 0] == bnd.q[:, 0]
    right[lo[across, 0], lo[across, 1]] = bnd.segment[across]
    down[lo[~across, 0], lo[~across, 1]] = bnd.segment[~across]
    return right, down


def far_piece(bnd: Boundary, ids: np.ndarray, region: np.ndarray, nxt: np.ndarray, at: np.ndarray,
              inside: np.ndarray, censored: np.ndarray) -> np.ndarray:
    """The boundary piece where each march left ``region`` into ``nxt`` (−1 when none).

    The exit step (last pixel inside → first pixel outside) is looked up as a boundary pair;
    a diagonal step is tried through either corner pixel; else the piece drawn at the exit
    pixel is used if it joins the right two regions.
    """
    h, w = ids.shape
    right, down = bnd.__dict__.setdefault("_piece_maps", _piece_maps(bnd, (h, w)))
    n = len(region)
    out = np.full(n, -1, np.int64)
    at = np.clip(at, 0, [h - 1, w - 1])
    inside = np.clip(inside, 0, [h - 1, w - 1])

    def lookup(a, b, todo):
        lo = np.minimum(a, b)
        dy, dx = np.abs(a[:, 0] - b[:, 0]), np.abs(a[:, 1] - b[:, 1])
        piece = np.where((dy == 0) & (dx == 1), right[lo[:, 0], lo[:, 1]],
                         np.where((dy == 1) & (dx == 0), down[lo[:, 0], lo[:, 1]], -1))
        hit = todo & (piece >= 0)
        out[hit] = piece[hit]

    todo = ~censored
    lookup(inside, at, todo)
    corner1 = np.stack([inside[:, 0], at[:, 1]], 1)
    corner2 = np.stack([at[:, 0], inside[:, 1]], 1)
    for corner in (corner1, corner2):
        todo = (out < 0) & ~censored
        in_region = ids[corner[:, 0], corner[:, 1]] == region
        lookup(np.where(in_region[:, None], corner, inside), np.where(in_region[:, None], at, corner), todo)
    todo = (out < 0) & ~censored
    drawn = bnd.seg_map[at[:, 0], at[:, 1]]
    out[todo] = drawn[todo]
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


def pick_per_group(group: np.ndarray, limit: int, seed: int = 0) -> np.ndarray:
    """Indices of at most ``limit`` random rows per value of ``group``."""
    rng = np.random.default_rng(seed)
    order = np.argsort(group + rng.random(len(group)), kind="stable")  # by group, then at random
    sorted_key = group[order]
    starts = np.r_[0, np.nonzero(np.diff(sorted_key))[0] + 1]
    rank = np.arange(len(group)) - np.repeat(starts, np.diff(np.r_[starts, len(group)]))
    return np.sort(order[rank < limit])


def _bilinear(field: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """``field`` (H×W float32) at sub-pixel positions ``pos`` (n×2 (x, y))."""
    if len(pos) == 0:
        return np.zeros(0, np.float32)
    mx = np.ascontiguousarray(pos[:, 0], np.float32).reshape(1, -1)
    my = np.ascontiguousarray(pos[:, 1], np.float32).reshape(1, -1)
    return cv2.remap(field, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]


def march(ids: np.ndarray, start: np.ndarray, direction: np.ndarray, region: np.ndarray,
          max_len: float, step: float = 1.0, score: np.ndarray | None = None,
          sign: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walk from ``start`` (n×2 (x, y)) along ``direction`` while inside ``region`` (n,).

    Returns (length px, censored bool, region reached, pixel reached and last pixel inside
    (n×2 (y, x) each)). The exit
    lies within the last step; with a colour ``score`` field (> 0 inside when multiplied by
    ``sign``) it is placed at the score's zero crossing (sub-pixel), else mid-step. Censored
    when the walk met unused pixels, the image edge or ``max_len``.
    """
    n = len(start)
    length = np.full(n, np.nan, np.float32)
    reached = np.zeros(n, np.int32)
    where = np.zeros((n, 2), np.int64)
    last = np.rint(start[:, ::-1]).astype(np.int64)
    alive = np.arange(n)
    h, w = ids.shape
    t = step / 2
    # a one-pixel frame of zeros stands for "outside the image"
    framed = np.zeros((h + 2, w + 2), np.int32)
    framed[1:-1, 1:-1] = ids
    flat = framed.ravel()
    sx, sy = start[:, 0].astype(np.float32), start[:, 1].astype(np.float32)
    dx, dy = direction[:, 0].astype(np.float32), direction[:, 1].astype(np.float32)
    want = region.astype(np.int32)
    while alive.size and t <= max_len:
        xf = sx[alive] + np.float32(t) * dx[alive]
        yf = sy[alive] + np.float32(t) * dy[alive]
        xi = np.clip(np.rint(xf), -1, w).astype(np.int64)
        yi = np.clip(np.rint(yf), -1, h).astype(np.int64)
        value = flat[(yi + 1) * (w + 2) + xi + 1]
        done = value != want[alive]
        pos = np.stack([xf, yf], 1) if score is not None and done.any() else None
        idx = alive[done]
        est = np.full(idx.size, t - step / 2, np.float32)
        if score is not None and idx.size:
            t0 = max(t - step, 0.0)
            f1 = _bilinear(score, start[idx] + t0 * direction[idx]) * sign[idx]
            f2 = _bilinear(score, pos[done]) * sign[idx]
            cross = (f1 > 0) & (f2 < 0)
            frac = np.where(cross, f1 / np.where(cross, f1 - f2, 1.0), 0.5)
            est = np.where(cross, t0 + (t - t0) * frac, est).astype(np.float32)
        length[idx] = est
        reached[idx] = value[done]
        where[idx, 0], where[idx, 1] = yi[done], xi[done]
        if t > step:
            back = np.float32(t - step)
            last[idx, 0] = np.clip(np.rint(sy[idx] + back * dy[idx]), -1, h)
            last[idx, 1] = np.clip(np.rint(sx[idx] + back * dx[idx]), -1, w)
        alive = alive[~done]
        t += step
    censored = reached == 0
    length[np.isnan(length)] = max_len
    return length, censored, reached, where, last


def thickness_samples(ids: np.ndarray, bnd: Boundary, max_len: float, per_segment: int = 32,
                      seed: int = 0, score: np.ndarray | None = None,
                      colour: np.ndarray | None = None, far: bool = True) -> Samples:
    """Thickness of both regions at up to ``per_segment`` points of each boundary piece,
    measured by marching along the normal (at most ``max_len`` px); ``far``: also find the
    piece each march reached (else ``far_a``/``far_b`` are all −1).

    With the colour ``score`` field (float32 H×W, > 0 for white) and the regions' ``colour``
    the boundary points and the exits are placed sub-pixel at the score's zero crossings."""
    keep = pick_per_group(bnd.segment, per_segment, seed)
    p, q, ia, ib = bnd.p[keep], bnd.q[keep], bnd.a[keep], bnd.b[keep]
    normal = bnd.normal[keep]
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
    h_b, cens_b, next_b, at_b, in_b = march(ids, point, normal, ib, max_len, score=score, sign=sign_b)
    h_a, cens_a, next_a, at_a, in_a = march(ids, point, -normal, ia, max_len, score=score, sign=sign_a)
    if far:
        far_b = far_piece(bnd, ids, ib, next_b, at_b, in_b, cens_b)
        far_a = far_piece(bnd, ids, ia, next_a, at_a, in_a, cens_a)
    else:
        far_a = far_b = np.full(len(seg), -1, np.int64)
    return Samples(seg, ia, ib, point, normal, h_a, h_b, cens_a, cens_b, far_a, far_b)
