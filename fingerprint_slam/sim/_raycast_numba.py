"""Numba kernel of the ray caster: each ray keeps its L nearest hits while it scans the
segments, so no (rays × segments) matrix is built or sorted.

The arithmetic is that of :func:`fingerprint_slam.sim.raycast.hit_distances`, operation for
operation and without fast-math, so a hit distance is the same float64 either way; the
ray directions come in precomputed so that both paths share one cos/sin.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["nearest_layers_kernel"]


@njit(cache=True)
def nearest_layers_kernel(ox, oy, dx, dy, start, end, layers):
    """Distances (M, L) in metres (inf: none) and segment indices (M, L) (-1: none) of the
    ``layers`` nearest hits of each ray from (ox, oy) along (dx[i], dy[i]), nearest first;
    among equal distances the lower segment index comes first."""
    m = dx.shape[0]
    n = start.shape[0]
    dist = np.full((m, layers), np.inf)
    index = np.full((m, layers), -1, dtype=np.int64)
    ex = np.empty(n)
    ey = np.empty(n)
    wx = np.empty(n)
    wy = np.empty(n)
    for j in range(n):
        ex[j] = end[j, 0] - start[j, 0]
        ey[j] = end[j, 1] - start[j, 1]
        wx[j] = start[j, 0] - ox
        wy[j] = start[j, 1] - oy
    for i in range(m):
        cx = dx[i]
        cy = dy[i]
        for j in range(n):
            denom = cx * ey[j] - cy * ex[j]
            if not abs(denom) > 1e-12:
                continue
            t = (wx[j] * ey[j] - wy[j] * ex[j]) / denom
            if not t > 1e-9 or not t < dist[i, layers - 1]:
                continue
            s = (wx[j] * cy - wy[j] * cx) / denom
            if not (s >= 0.0 and s <= 1.0):
                continue
            slot = layers - 1
            while slot > 0 and t < dist[i, slot - 1]:
                dist[i, slot] = dist[i, slot - 1]
                index[i, slot] = index[i, slot - 1]
                slot -= 1
            dist[i, slot] = t
            index[i, slot] = j
    return dist, index
