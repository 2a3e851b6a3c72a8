"""Numba CPU kernels of global alignment (Needleman–Wunsch, thesis eq. 4.15–4.17).

The batched kernels are inter-sequence: a block of references sits in the vector lanes, so
the innermost loop runs over references with no dependency between iterations and LLVM
vectorises it, while the DP recurrence runs along the outer loops.  The substitution costs
come from a per-block profile P[k, j, b] = M[s_k, b_j] · w(b_j) over the distinct symbols
s_k of the observed string, and a rotation of the observed string is only a different
order of reading its rows.  Cells right of a reference's length are computed with the
padding values but never read: column j of the DP depends on columns ≤ j only, so padding
cannot change a cost.

All costs are float64 arrays laid out as ``alignment.py`` prepares them: observed
``a_code`` (compact codes into ``a_symbols``), ``a_w`` (weights), ``a_g`` (occlusion
costs); references ``b_code``, ``b_w``, ``b_g`` of shape (R, L) and ``b_len`` (R,).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["best_rotation_kernel", "doubled_lower_bound_kernel", "pair_matrix_kernel"]


@njit(cache=True)
def pair_matrix_kernel(a_code, a_w, a_g, b_code, b_w, b_g, matrix):
    """The full DP matrix V (m+1, n+1) of one global alignment; V[m, n] is its cost."""
    m = a_code.shape[0]
    n = b_code.shape[0]
    v = np.empty((m + 1, n + 1))
    v[0, 0] = 0.0
    for j in range(n):
        v[0, j + 1] = v[0, j] + b_g[j]
    for i in range(m):
        v[i + 1, 0] = v[i, 0] + a_g[i]
        for j in range(n):
            d = v[i, j] + a_w[i] * (matrix[a_code[i], b_code[j]] * b_w[j])
            u = v[i, j + 1] + a_g[i]
            h = v[i + 1, j] + b_g[j]
            best = d if d < u else u
            v[i + 1, j + 1] = best if best < h else h
    return v


@njit(cache=True)
def _block_profile(a_symbols, b_code, b_w, b_g, matrix, r0, count, lanes):
    """The profile P[k, j, b] and occlusion costs G[j, b] of references r0..r0+count−1."""
    n_sym = a_symbols.shape[0]
    length = b_code.shape[1]
    profile = np.zeros((n_sym, length, lanes))
    gap = np.zeros((length, lanes))
    for b in range(count):
        for j in range(length):
            gap[j, b] = b_g[r0 + b, j]
            code = b_code[r0 + b, j]
            w = b_w[r0 + b, j]
            for k in range(n_sym):
                profile[k, j, b] = matrix[a_symbols[k], code] * w
    return profile, gap


@njit(cache=True, inline="always")
def _row(v, diag, profile, code, wa, ga, ga0, gap, lanes, length):
    """One DP row in place: v holds row i on entry and row i+1 on exit (eq. 4.17).

    ``ga0`` is the occlusion cost added in column 0: ``ga`` for global alignment, 0 where a
    prefix of the observed string is free.
    """
    for b in range(lanes):
        diag[b] = v[0, b]
        v[0, b] = v[0, b] + ga0
    for j in range(length):
        for b in range(lanes):
            d = diag[b] + wa * profile[code, j, b]
            u = v[j + 1, b] + ga
            h = v[j, b] + gap[j, b]
            diag[b] = v[j + 1, b]
            best = d if d < u else u
            v[j + 1, b] = best if best < h else h


@njit(cache=True, parallel=True)
def best_rotation_kernel(
    a_code, a_symbols, a_w, a_g, b_code, b_w, b_g, b_len, matrix, n_rot, lanes
):
    """For every reference, min over rotations r < n_rot of GA(roll(a, r), b) and the first r.

    roll(a, r) reads the observed string from position r on, circularly.
    """
    m = a_code.shape[0]
    n_ref, length = b_code.shape
    n_block = (n_ref + lanes - 1) // lanes
    costs = np.empty(n_ref)
    shifts = np.empty(n_ref, np.int64)
    for block in prange(n_block):
        r0 = block * lanes
        count = min(lanes, n_ref - r0)
        profile, gap = _block_profile(a_symbols, b_code, b_w, b_g, matrix, r0, count, lanes)
        v = np.empty((length + 1, lanes))
        diag = np.empty(lanes)
        best = np.full(lanes, np.inf)
        best_shift = np.zeros(lanes, np.int64)
        for r in range(n_rot):
            v[0, :] = 0.0
            for j in range(length):
                for b in range(lanes):
                    v[j + 1, b] = v[j, b] + gap[j, b]
            for i in range(m):
                s = i + r
                if s >= m:
                    s -= m
                _row(v, diag, profile, a_code[s], a_w[s], a_g[s], a_g[s], gap, lanes, length)
            for b in range(count):
                c = v[b_len[r0 + b], b]
                if c < best[b]:  # strict: the first rotation reaching the minimum wins
                    best[b] = c
                    best_shift[b] = r
        for b in range(count):
            costs[r0 + b] = best[b]
            shifts[r0 + b] = best_shift[b]
    return costs, shifts


@njit(cache=True, parallel=True)
def doubled_lower_bound_kernel(a_code, a_symbols, a_w, a_g, b_code, b_w, b_g, b_len, matrix, lanes):
    """A lower bound of min_r GA(roll(a, r), b) for every reference.

    Every rotation of a is a substring of the doubled string aa, so the alignment of b
    against aa with free end gaps in aa (free deletion of a prefix and a suffix of aa) costs
    at most GA(roll(a, r), b) for every r: it minimises over a superset of the alignments.
    It takes 2m − 1 DP rows instead of the m² of all rotations (1/20 of them at m = 40).
    """
    m = a_code.shape[0]
    n_ref, length = b_code.shape
    n_block = (n_ref + lanes - 1) // lanes
    bounds = np.empty(n_ref)
    for block in prange(n_block):
        r0 = block * lanes
        count = min(lanes, n_ref - r0)
        profile, gap = _block_profile(a_symbols, b_code, b_w, b_g, matrix, r0, count, lanes)
        v = np.empty((length + 1, lanes))
        diag = np.empty(lanes)
        v[0, :] = 0.0
        for j in range(length):
            for b in range(lanes):
                v[j + 1, b] = v[j, b] + gap[j, b]
        best = np.empty(lanes)
        for b in range(count):
            best[b] = v[b_len[r0 + b], b]
        for i in range(2 * m - 1):
            s = i % m
            # no cost in column 0 frees the prefix of aa; the row minimum frees its suffix
            _row(v, diag, profile, a_code[s], a_w[s], a_g[s], 0.0, gap, lanes, length)
            for b in range(count):
                c = v[b_len[r0 + b], b]
                if c < best[b]:
                    best[b] = c
        for b in range(count):
            bounds[r0 + b] = best[b]
    return bounds
