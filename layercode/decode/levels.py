"""Thin and thick layers: the two thickness levels of the layers between two markers.

Both readers classify each layer of a string as thin (h) or thick (M·h) rather than
thresholding each neighbour ratio: blur at 2–4 px layers shrinks a thin layer between two
thin layers of the other colour and widens its neighbours, which flips two ratio bits but
leaves every layer on its side of the level threshold.
"""

from __future__ import annotations

import numpy as np

__all__ = ["two_levels"]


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
