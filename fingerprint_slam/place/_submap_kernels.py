"""Numba CPU kernels of the laser-submap place model (see :mod:`laser_submap`).

* :func:`polar_counts` -- points per (ring, sector) bin of a polar grid around the origin;
* :func:`splat_likelihood` -- the likelihood field of a point set on a square grid,
  cell value max_k exp(−|c − p_k|² / 2σ²);
* :func:`max_pyramid` -- level h holds, per cell, the maximum of level 0 over the
  2^h × 2^h block that starts at the cell (Cartographer's precomputation grids);
* :func:`branch_and_bound` -- the exact best (rotation, integer translation) of a
  discretised point set on such a pyramid, depth-first with the best score as the bound.

Cell (i, j) of a grid is row i (y) and column j (x); a point at (x, y) lies in column
floor((x − x0) / res), row floor((y − y0) / res).  Lookups outside a grid score 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "branch_and_bound",
    "discretise",
    "mark_free",
    "max_pyramid",
    "mean_nearest_likelihood",
    "polar_counts",
    "splat_likelihood",
]


@njit(cache=True)
def polar_counts(points, radius, rings, sectors):
    """(rings, sectors) float32 counts of the (P, 2) points per polar bin: ring
    floor(r / radius · rings) for r < radius, sector floor(φ / 2π · sectors) with the
    bearing φ = atan2(y, x) taken in [0, 2π)."""
    out = np.zeros((rings, sectors), dtype=np.float32)
    two_pi = 2.0 * math.pi
    for k in range(points.shape[0]):
        x = points[k, 0]
        y = points[k, 1]
        r = math.sqrt(x * x + y * y)
        if not r < radius:
            continue
        phi = math.atan2(y, x)
        if phi < 0.0:
            phi += two_pi
        i = int(r / radius * rings)
        j = int(phi / two_pi * sectors)
        if i >= rings:
            i = rings - 1
        if j >= sectors:
            j = sectors - 1
        out[i, j] += 1.0
    return out


@njit(cache=True)
def splat_likelihood(points, x0, y0, res, rows, cols, sigma, reach):
    """(rows, cols) float32 likelihood field: cell (i, j), centred at
    (x0 + (j + ½) res, y0 + (i + ½) res), holds max over the points of
    exp(−d² / 2σ²), d the distance to the point, for points within ``reach`` cells on
    each axis (the Gaussian is separable: one exp per row and per column of the patch)."""
    grid = np.zeros((rows, cols), dtype=np.float32)
    inv = 1.0 / (2.0 * sigma * sigma)
    gx = np.empty(2 * reach + 1)
    gy = np.empty(2 * reach + 1)
    for k in range(points.shape[0]):
        fx = (points[k, 0] - x0) / res - 0.5
        fy = (points[k, 1] - y0) / res - 0.5
        cj = math.floor(fx + 0.5)
        ci = math.floor(fy + 0.5)
        for u in range(2 * reach + 1):
            d = (cj - reach + u - fx) * res
            gx[u] = math.exp(-d * d * inv)
            d = (ci - reach + u - fy) * res
            gy[u] = math.exp(-d * d * inv)
        for i in range(max(ci - reach, 0), min(ci + reach + 1, rows)):
            wy = gy[i - ci + reach]
            for j in range(max(cj - reach, 0), min(cj + reach + 1, cols)):
                v = wy * gx[j - cj + reach]
                if v > grid[i, j]:
                    grid[i, j] = v
    return grid


@njit(cache=True)
def mark_free(grid, origins, points, owner, x0, y0, res, margin, value):
    """Set to ``value`` the cells of ``grid`` (rows, cols) crossed by the rays from
    origins[owner[k]] to points[k] up to ``margin`` metres short of the point, sampled
    every ``res`` metres along the ray; cells already above 0 (near an endpoint) are kept."""
    rows, cols = grid.shape
    step = res
    for k in range(points.shape[0]):
        ox = origins[owner[k], 0]
        oy = origins[owner[k], 1]
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        length = math.sqrt(dx * dx + dy * dy) - margin
        if length <= 0.0:
            continue
        n = int(length / step)
        ux = dx / (length + margin) * step
        uy = dy / (length + margin) * step
        for t in range(n + 1):
            j = math.floor((ox + t * ux - x0) / res)
            i = math.floor((oy + t * uy - y0) / res)
            if 0 <= i < rows and 0 <= j < cols and grid[i, j] <= 0.0:
                grid[i, j] = value
    return grid


@njit(cache=True)
def discretise(points, thetas, dx, dy, x0, y0, res):
    """(n_rot, P, 2) int64 column, row of each of the (P, 2) points turned by thetas[r] and
    moved by (dx, dy) on the grid of cell ``res`` metres from (x0, y0)."""
    out = np.empty((thetas.shape[0], points.shape[0], 2), dtype=np.int64)
    for r in range(thetas.shape[0]):
        c = math.cos(thetas[r])
        s = math.sin(thetas[r])
        for k in range(points.shape[0]):
            x = c * points[k, 0] - s * points[k, 1] + dx
            y = s * points[k, 0] + c * points[k, 1] + dy
            out[r, k, 0] = math.floor((x - x0) / res)
            out[r, k, 1] = math.floor((y - y0) / res)
    return out


@njit(cache=True)
def mean_nearest_likelihood(query, points, px, py, ptheta, sigma):
    """Mean over the (Q, 2) query points of exp(−d² / 2σ²), d the distance to the nearest
    of the (P, 2) points placed at the pose (px, py, ptheta), when below 3σ (else the term
    is 0); the placed points are bucketed in cells of 3σ."""
    n = points.shape[0]
    if n == 0 or query.shape[0] == 0:
        return 0.0
    c = math.cos(ptheta)
    s = math.sin(ptheta)
    placed = np.empty((n, 2))
    for k in range(n):
        placed[k, 0] = c * points[k, 0] - s * points[k, 1] + px
        placed[k, 1] = s * points[k, 0] + c * points[k, 1] + py
    cell = 3.0 * sigma
    x0 = placed[:, 0].min() - cell
    y0 = placed[:, 1].min() - cell
    cols = int((placed[:, 0].max() + cell - x0) / cell) + 2
    rows = int((placed[:, 1].max() + cell - y0) / cell) + 2
    start = np.zeros(rows * cols + 1, dtype=np.int64)
    code = np.empty(n, dtype=np.int64)
    for k in range(n):
        code[k] = int((placed[k, 1] - y0) / cell) * cols + int((placed[k, 0] - x0) / cell)
        start[code[k] + 1] += 1
    for b in range(rows * cols):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for k in range(n):
        order[fill[code[k]]] = k
        fill[code[k]] += 1
    inv = 1.0 / (2.0 * sigma * sigma)
    limit = cell * cell
    total = 0.0
    for q in range(query.shape[0]):
        qx = query[q, 0]
        qy = query[q, 1]
        j0 = math.floor((qx - x0) / cell)
        i0 = math.floor((qy - y0) / cell)
        best = limit
        for i in range(max(i0 - 1, 0), min(i0 + 2, rows)):
            for j in range(max(j0 - 1, 0), min(j0 + 2, cols)):
                b = i * cols + j
                for t in range(start[b], start[b + 1]):
                    k = order[t]
                    ddx = placed[k, 0] - qx
                    ddy = placed[k, 1] - qy
                    d2 = ddx * ddx + ddy * ddy
                    if d2 < best:
                        best = d2
        if best < limit:
            total += math.exp(-best * inv)
    return total / query.shape[0]


@njit(cache=True)
def max_pyramid(grid, levels):
    """(levels + 1, rows, cols) float32: level h at (i, j) is the max of ``grid`` over rows
    i .. i + 2^h − 1 and columns j .. j + 2^h − 1 (cells outside count as 0)."""
    rows, cols = grid.shape
    out = np.zeros((levels + 1, rows, cols), dtype=np.float32)
    out[0] = grid
    for h in range(1, levels + 1):
        step = 1 << (h - 1)
        prev = out[h - 1]
        cur = out[h]
        for i in range(rows):
            i2 = i + step
            for j in range(cols):
                j2 = j + step
                v = prev[i, j]
                if j2 < cols and prev[i, j2] > v:
                    v = prev[i, j2]
                if i2 < rows:
                    if prev[i2, j] > v:
                        v = prev[i2, j]
                    if j2 < cols and prev[i2, j2] > v:
                        v = prev[i2, j2]
                cur[i, j] = v
    return out


@njit(cache=True)
def _score(level, cells, n, ox, oy, rows, cols):
    total = 0.0
    for k in range(n):
        i = cells[k, 1] + oy
        j = cells[k, 0] + ox
        if 0 <= i < rows and 0 <= j < cols:
            total += level[i, j]
    return total


@njit(cache=True)
def branch_and_bound(pyramid, cells, counts, window, min_score):
    """The best (rotation r, translation (ox, oy) in cells) of a discretised point set.

    pyramid: (H + 1, rows, cols) from :func:`max_pyramid`; cells: (n_rot, P, 2) int64
    column, row of each point under rotation r at zero translation; counts: (n_rot,)
    the points of each rotation to use (the first counts[r]); window: translations
    −window .. +window cells on each axis.  The score of a pose is the sum of level 0 over
    the translated cells divided by the point count; the result is exact (leaf scores are
    only ever pruned by an upper bound no better than the best leaf found).

    Returns (r, ox, oy, score); r = −1 and score = min_score when no pose scores above
    ``min_score``.
    """
    levels = pyramid.shape[0] - 1
    rows = pyramid.shape[1]
    cols = pyramid.shape[2]
    n_rot = cells.shape[0]
    top = 1 << levels
    n_side = (2 * window) // top + 1
    n_top = n_rot * n_side * n_side
    t_rot = np.empty(n_top, dtype=np.int64)
    t_ox = np.empty(n_top, dtype=np.int64)
    t_oy = np.empty(n_top, dtype=np.int64)
    t_score = np.empty(n_top, dtype=np.float64)
    m = 0
    for r in range(n_rot):
        n = counts[r]
        scale = 1.0 / max(n, 1)
        for a in range(n_side):
            ox = -window + a * top
            for b in range(n_side):
                oy = -window + b * top
                t_rot[m] = r
                t_ox[m] = ox
                t_oy[m] = oy
                t_score[m] = _score(pyramid[levels], cells[r], n, ox, oy, rows, cols) * scale
                m += 1
    order = np.argsort(-t_score)
    best = min_score
    best_r = -1
    best_ox = 0
    best_oy = 0
    cap = 4 * levels + 8
    s_lvl = np.empty(cap, dtype=np.int64)
    s_rot = np.empty(cap, dtype=np.int64)
    s_ox = np.empty(cap, dtype=np.int64)
    s_oy = np.empty(cap, dtype=np.int64)
    s_score = np.empty(cap, dtype=np.float64)
    c_ox = np.empty(4, dtype=np.int64)
    c_oy = np.empty(4, dtype=np.int64)
    c_score = np.empty(4, dtype=np.float64)
    for t in range(n_top):
        q = order[t]
        if t_score[q] <= best:
            break
        sp = 0
        s_lvl[0] = levels
        s_rot[0] = t_rot[q]
        s_ox[0] = t_ox[q]
        s_oy[0] = t_oy[q]
        s_score[0] = t_score[q]
        sp = 1
        while sp > 0:
            sp -= 1
            lvl = s_lvl[sp]
            r = s_rot[sp]
            if s_score[sp] <= best:
                continue
            if lvl == 0:
                best = s_score[sp]
                best_r = r
                best_ox = s_ox[sp]
                best_oy = s_oy[sp]
                continue
            half = 1 << (lvl - 1)
            n = counts[r]
            scale = 1.0 / max(n, 1)
            nc = 0
            for a in range(2):
                ox = s_ox[sp] + a * half
                if ox > window:
                    continue
                for b in range(2):
                    oy = s_oy[sp] + b * half
                    if oy > window:
                        continue
                    sc = _score(pyramid[lvl - 1], cells[r], n, ox, oy, rows, cols) * scale
                    if sc > best:
                        c_ox[nc] = ox
                        c_oy[nc] = oy
                        c_score[nc] = sc
                        nc += 1
            # push the children worst first so that the best is expanded next
            for _ in range(nc):
                w = 0
                for u in range(1, nc):
                    if c_score[u] < c_score[w]:
                        w = u
                s_lvl[sp] = lvl - 1
                s_rot[sp] = r
                s_ox[sp] = c_ox[w]
                s_oy[sp] = c_oy[w]
                s_score[sp] = c_score[w]
                sp += 1
                c_score[w] = np.inf
    return best_r, best_ox, best_oy, best
