"""Thin and thick layers: the two thickness levels of the layers between two markers.

Both readers classify each layer of a string as thin (h) or thick (M·h) rather than
thresholding each neighbour ratio: blur at 2–4 px layers shrinks a thin layer between two
thin layers of the other colour and widens its neighbours, which flips two ratio bits but
leaves every layer on its side of the level threshold.
"""

from __future__ import annotations

import numpy as np

__all__ = ["two_levels", "split_at_jumps"]


def two_levels(y: np.ndarray, order: int = 1, iterations: int = 8, sizes: np.ndarray | None = None):
    """Split log widths into thin (0) and thick (1) layers on a polynomial trend.

    ``y`` is one string's log widths (n,) or several strings (K×n), all of length n or, with
    ``sizes`` (K,), each row r of its first ``sizes[r]`` values (the rest is ignored). Fits
    y ≈ trend(i) + c·z (least squares, z ∈ {0, 1}, alternating with the reclassification
    z = y − trend > c/2). Returns (z, margin, c) — int8 K×n, float K×n, float K (without
    the K axis for a 1-D ``y``): ``margin`` per layer is |y − trend − c/2| / (c/2) (0 on the
    threshold, 1 on a level; z and margin are 0 past a row's size); c is NaN where a level is
    empty or c ≤ 0.05 (no two levels).
    Each row comes out bit for bit as it does alone: the least-squares sums run over the
    layers in order (an einsum over the batch adds in another order and changes last bits),
    and a shorter row's places past its end add zeros after them.
    """
    single = np.ndim(y) == 1
    y = np.atleast_2d(np.asarray(y, np.float64))
    k, n = y.shape
    if k == 0:
        return np.zeros((0, n), np.int8), np.zeros((0, n)), np.zeros(0)
    sizes = np.full(k, n) if sizes is None else np.asarray(sizes, np.int64)
    valid = np.arange(n) < sizes[:, None]
    y = np.where(valid, y, 0.0)
    # layers first, rows last (n×m×K): a sum over axis 0 adds the layers in order, as for one
    # row alone (and with m ≥ 2 even for K = 1, where a contiguous axis would be summed pairwise)
    q = order + 1
    lengths, which = np.unique(sizes, return_inverse=True)
    table = np.zeros((n, q, len(lengths)))  # each length's trend terms t**p, t from −1 to 1 over its layers
    for j, size in enumerate(lengths.tolist()):
        t = np.linspace(-1.0, 1.0, size)
        table[:size, :, j] = np.stack([t ** p for p in range(q)], 1)
    basis = np.take(table, which, axis=2)
    fixed = np.take((table[:, :, None, :] * table[:, None, :, :]).sum(0), which, axis=2)  # q×q×K
    yt = np.ascontiguousarray(y.T)
    ordered = np.sort(np.where(valid, y, np.inf), axis=1)  # (each row's median, as np.median takes it)
    rows = np.arange(k)
    low, high = ordered[rows, (sizes - 1) // 2], ordered[rows, sizes // 2]
    median = np.where(sizes % 2 == 1, low, (low + high) / 2)
    z = ((yt > median) & valid.T).astype(np.float64)  # n×K
    ridge = 1e-9 * np.eye(q + 1)
    trend, c = np.zeros((n, k)), np.zeros(k)
    live = rows  # the rows not settled yet: a settled row's fit would come out the same again
    for step in range(iterations):
        every = len(live) == k
        b, zl, yl = (basis, z, yt) if every else (basis[:, :, live], z[:, live], yt[:, live])
        design = np.concatenate([b, zl[:, None, :]], 1)  # the normal equations of (trend terms, z)
        with_z = (design * zl[:, None, :]).sum(0)
        gram = np.empty((len(live), q + 1, q + 1))
        gram[:, :q, :q] = (fixed if every else fixed[:, :, live]).transpose(2, 0, 1)
        gram[:, :q, q] = gram[:, q, :q] = with_z[:q].T
        gram[:, q, q] = with_z[q]
        rhs = (design * yl[:, None, :]).sum(0)
        coef = np.linalg.solve(gram + ridge, rhs.T[..., None])[..., 0]
        fit = coef[:, 0] * b[:, 0]
        for p in range(1, q):
            fit = fit + coef[:, p] * b[:, p]
        trend[:, live], c[live] = fit, coef[:, -1]
        new = ((yl - fit > coef[:, -1] / 2) & (valid.T if every else valid.T[:, live])).astype(np.float64)
        moved = (new != zl).any(0)
        z[:, live] = new  # (after the last fit: the last classification, as the rows stand)
        live = live[moved]
        if not len(live):
            break
    thick = z.T.astype(bool)
    both = thick.any(1) & ~(thick | ~valid).all(1)
    c = np.where(both & (c > 0.05), c, np.nan)
    margin = np.where(valid, np.abs(y - trend.T - c[:, None] / 2) / (np.abs(c[:, None]) / 2), 0.0)
    z = thick.astype(np.int8)
    return (z[0], margin[0], c[0]) if single else (z, margin, c)


def split_at_jumps(y: np.ndarray, z: np.ndarray, margin: np.ndarray, c: np.ndarray, log_m: float,
                   jump: float, order: int = 1, sizes: np.ndarray | None = None, min_part: int = 6,
                   min_step: float = 1.0):
    """Refit the strings whose layers jump in width by more than ``jump`` × log M from one
    layer to the next — more than a code of thin and thick layers can (a thin layer beside a
    thick one differs by log M): the projected width changed at once there (a crease between
    two faces, a cylinder meeting a sphere). Each part between such jumps gets a
    :func:`two_levels` fit of its own; a row is refitted only where every part has at least
    ``min_part`` layers and both levels, with a contrast near log M, and where the parts' thin
    levels (their linear trends) differ at every cut by at least ``min_step`` × log M — a
    thin layer on one side as wide as a thick one on the other, which no single trend fits
    (a lone layer measured too wide or narrow leaves the levels on both sides alike), and
    where the parts' weakest layer stands clearer of its threshold than the one trend's.
    ``y``, ``sizes`` and (z, margin, c) as for and from :func:`two_levels` (K×n); returns
    (z, margin, c), new arrays with the refitted rows changed (the inputs as they are when
    no row is refitted)."""
    y = np.atleast_2d(np.asarray(y, np.float64))
    k, n = y.shape
    sizes = np.full(k, n) if sizes is None else np.asarray(sizes, np.int64)
    # each row's part bounds: 0, the layer after every jump, the row's size
    bounds = np.zeros((k, n + 1), bool)
    bounds[:, 1:n] = (np.abs(np.diff(y, axis=1)) > jump * log_m) & (np.arange(1, n) < sizes[:, None])
    jumped = bounds.any(1)
    if not jumped.any():
        return z, margin, c
    bounds[:, 0] = True
    bounds[np.arange(k), sizes] = True
    row, at = np.nonzero(bounds[jumped])
    row = np.flatnonzero(jumped)[row]
    inner = row[1:] == row[:-1]  # consecutive bounds of one row: a part between them
    part_row, a, b = row[1:][inner], at[:-1][inner], at[1:][inner]
    shortest = np.full(k, n + 1)
    np.minimum.at(shortest, part_row, b - a)
    keep = (shortest >= min_part)[part_row]
    part_row, a, b = part_row[keep], a[keep], b[keep]
    if not len(part_row):
        return z, margin, c
    size = b - a
    width = int(size.max())
    index = np.minimum(a[:, None] + np.arange(width), n - 1)
    parts = y[part_row[:, None], index]
    zp, mp, cp = two_levels(parts, order, sizes=size)  # every part as alone
    rows = np.unique(part_row)
    slot = np.searchsorted(rows, part_row)
    fine = np.isfinite(cp) & (cp > 0.5 * log_m) & (cp < 1.6 * log_m)
    ok = np.ones(len(rows), bool)
    np.logical_and.at(ok, slot, fine)
    # each part's thin level a0 + a1·i (i: layer index in the row): least squares on y − c·z
    valid = np.arange(width) < size[:, None]
    i = np.where(valid, a[:, None] + np.arange(width), 0).astype(np.float64)
    t = np.where(valid, parts - np.nan_to_num(cp)[:, None] * zp, 0.0)
    s1, si, sii = size.astype(np.float64), i.sum(1), (i * i).sum(1)
    st, sit = t.sum(1), (i * t).sum(1)
    slope = (s1 * sit - si * st) / (s1 * sii - si * si)
    level = (st - slope * si) / s1
    same = slot[1:] == slot[:-1]  # the cut between two consecutive parts of one row, at b of the first
    cut = b[:-1].astype(np.float64) - 0.5
    step = np.abs(level[1:] - level[:-1] + (slope[1:] - slope[:-1]) * cut)
    np.logical_and.at(ok, slot[1:][same], step[same] >= min_step * log_m)
    # the parts must classify every layer more clearly than the one trend did
    weakest = np.full(len(rows), np.inf)
    np.minimum.at(weakest, slot, np.where(valid, np.nan_to_num(mp, nan=-np.inf), np.inf).min(1))  # (NaN: no two levels)
    before = np.where(np.arange(n) < sizes[rows, None], margin[rows], np.inf).min(1)
    ok &= weakest > before
    if not ok.any():
        return z, margin, c
    z, margin, c = z.copy(), margin.copy(), c.copy()
    take = ok[slot]
    for q in np.flatnonzero(take).tolist():
        r, lo, hi = int(part_row[q]), int(a[q]), int(b[q])
        z[r, lo:hi], margin[r, lo:hi] = zp[q, :hi - lo], mp[q, :hi - lo]
    sums = np.bincount(slot, np.nan_to_num(cp), len(rows))
    counts = np.bincount(slot, minlength=len(rows))
    c[rows[ok]] = (sums / counts)[ok]
    return z, margin, c
