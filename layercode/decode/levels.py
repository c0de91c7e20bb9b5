"""Thin and thick layers: the two thickness levels of the layers between two markers.

Both readers classify each layer of a string as thin (h) or thick (M·h) rather than
thresholding each neighbour ratio: blur at 2–4 px layers shrinks a thin layer between two
thin layers of the other colour and widens its neighbours, which flips two ratio bits but
leaves every layer on its side of the level threshold.
"""

from __future__ import annotations

import numpy as np

__all__ = ["two_levels"]


def two_levels(y: np.ndarray, order: int = 1, iterations: int = 8):
    """Split log widths into thin (0) and thick (1) layers on a polynomial trend.

    ``y`` is one string's log widths (n,) or several strings of one length (K×n). Fits
    y ≈ trend(i) + c·z (least squares, z ∈ {0, 1}, alternating with the reclassification
    z = y − trend > c/2). Returns (z, margin, c) — int8 K×n, float K×n, float K (without
    the K axis for a 1-D ``y``): ``margin`` per layer is |y − trend − c/2| / (c/2) (0 on the
    threshold, 1 on a level); c is NaN where a level is empty or c ≤ 0.05 (no two levels).
    Each row comes out bit for bit as it does alone: the least-squares sums run over the
    layers in order (an einsum over the batch adds in another order and changes last bits).
    """
    single = np.ndim(y) == 1
    y = np.atleast_2d(np.asarray(y, np.float64))
    k, n = y.shape
    if k == 0:
        return np.zeros((0, n), np.int8), np.zeros((0, n)), np.zeros(0)
    t = np.linspace(-1.0, 1.0, n)
    basis = np.stack([t ** p for p in range(order + 1)], 1)  # n×q
    z = (y > np.median(y, axis=1, keepdims=True)).astype(np.float64)
    ridge = 1e-9 * np.eye(order + 2)
    for _ in range(iterations):
        design = np.concatenate([np.broadcast_to(basis, (k, n, order + 1)), z[..., None]], 2)  # K×n×(q+1)
        gram = (design[:, :, :, None] * design[:, :, None, :]).sum(1) + ridge
        coef = np.linalg.solve(gram, (design * y[..., None]).sum(1)[..., None])[..., 0]
        c = coef[:, -1]
        trend = coef[:, 0:1] * basis[:, 0]
        for p in range(1, order + 1):
            trend = trend + coef[:, p:p + 1] * basis[:, p]
        new = (y - trend > c[:, None] / 2).astype(np.float64)
        if (new == z).all():
            break
        z = new  # (a row that has settled stays settled: its fit comes out the same again)
    both = z.any(1) & ~z.all(1)
    c = np.where(both & (c > 0.05), c, np.nan)
    margin = np.abs(y - trend - c[:, None] / 2) / (np.abs(c[:, None]) / 2)
    z = z.astype(np.int8)
    return (z[0], margin[0], c[0]) if single else (z, margin, c)
