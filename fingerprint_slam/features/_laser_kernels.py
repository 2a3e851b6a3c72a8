"""Numba kernel of split-and-merge (Douglas–Peucker) over the clusters of one scan.

Compiled once and cached on disk (``cache=True``); the Python side in ``laser.py`` only
builds the cluster-ordered point arrays and wraps the result in records.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fit_pieces", "split_merge_pieces"]


@njit(cache=True)
def _farthest(x, y, i, j):
    """Index and distance of the point of i..j farthest from the chord i→j."""
    ex, ey = x[j] - x[i], y[j] - y[i]
    length = np.sqrt(ex * ex + ey * ey)
    best, best_k = -1.0, i
    for k in range(i + 1, j):
        dx, dy = x[k] - x[i], y[k] - y[i]
        if length > 1e-12:
            d = abs(dx * ey - dy * ex) / length
        else:
            d = np.sqrt(dx * dx + dy * dy)
        if d > best:
            best, best_k = d, k
    return best_k, best


@njit(cache=True)
def split_merge_pieces(x, y, starts, stops, epsilon):
    """Pieces (K, 2) (inclusive indices into x, y; consecutive pieces of a cluster share
    their split point) of the clusters ``starts[c]..stops[c]`` (inclusive) of ordered
    points: recursive split beyond ``epsilon`` metres, then merge of consecutive pieces
    whose common chord keeps every point within ``epsilon``."""
    n = x.size
    out = np.empty((max(n, 1), 2), np.int64)
    stack = np.empty((max(2 * n, 2), 2), np.int64)
    count = 0
    for c in range(starts.size):
        first = count
        stack[0, 0], stack[0, 1] = starts[c], stops[c]
        top = 1
        while top > 0:
            top -= 1
            i, j = stack[top, 0], stack[top, 1]
            if j - i >= 2:
                k, d = _farthest(x, y, i, j)
                if d > epsilon:
                    stack[top, 0], stack[top, 1] = k, j
                    stack[top + 1, 0], stack[top + 1, 1] = i, k
                    top += 2
                    continue
            out[count, 0], out[count, 1] = i, j
            count += 1
        merged = True
        while merged and count - first > 1:
            merged = False
            write = first
            for p in range(first + 1, count):
                i0, j0 = out[write, 0], out[write, 1]
                i1, j1 = out[p, 0], out[p, 1]
                if j0 == i1 and j1 - i0 >= 2 and _farthest(x, y, i0, j1)[1] <= epsilon:
                    out[write, 1] = j1
                    merged = True
                else:
                    write += 1
                    out[write, 0], out[write, 1] = i1, j1
            count = write + 1
    return out[:count]


@njit(cache=True)
def fit_pieces(x, y, pieces):
    """Total-least-squares fits (K, 9) of the pieces (K, 2) of ordered points: columns
    r, α (x cos α + y sin α = r, r >= 0, α in [-π, π)), the (r, α) covariance entries
    c_rr, c_rα, c_αα (isotropic noise of the residual variance), and the first and last
    points projected on the line (sx, sy, ex, ey)."""
    k_count = pieces.shape[0]
    out = np.empty((k_count, 9))
    for p in range(k_count):
        i, j = pieces[p, 0], pieces[p, 1]
        n = j - i + 1
        mx, my = 0.0, 0.0
        for k in range(i, j + 1):
            mx += x[k]
            my += y[k]
        mx /= n
        my /= n
        sxx, syy, sxy = 0.0, 0.0, 0.0
        for k in range(i, j + 1):
            dx, dy = x[k] - mx, y[k] - my
            sxx += dx * dx
            syy += dy * dy
            sxy += dx * dy
        # the normal direction minimises the spread of the points
        alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
        c, s = np.cos(alpha), np.sin(alpha)
        r = mx * c + my * s
        if r < 0:
            r, alpha, c, s = -r, alpha + np.pi, -c, -s
        alpha = (alpha + np.pi) % (2.0 * np.pi) - np.pi
        res, spread = 0.0, 0.0
        for k in range(i, j + 1):
            dx, dy = x[k] - mx, y[k] - my
            u = dx * c + dy * s
            v = -dx * s + dy * c
            res += u * u
            spread += v * v
        var = res / max(n - 2, 1)
        var_a = var / spread if spread > 0 else np.inf
        lever = -mx * s + my * c  # dr/dα at the centroid
        out[p, 0], out[p, 1] = r, alpha
        out[p, 2] = var / n + lever * lever * var_a
        out[p, 3] = lever * var_a
        out[p, 4] = var_a
        for slot, k in ((5, i), (7, j)):
            off = x[k] * c + y[k] * s - r
            out[p, slot], out[p, slot + 1] = x[k] - off * c, y[k] - off * s
    return out
