"""Vectorised ray casting: all rays against all segments at once (numpy broadcasting).

A ray leaves ``origin`` (metres) along world bearing φ (radians); a segment runs from
``start`` to ``end``.  The hit solves origin + t·(cos φ, sin φ) = start + s·(end − start)
with t > 0 (metres along the ray) and 0 <= s <= 1 (position along the segment).
"""

from __future__ import annotations

import numpy as np

__all__ = ["hit_distances", "nearest_hits", "nearest_layers"]


def hit_distances(
    origin: np.ndarray, bearings: np.ndarray, start: np.ndarray, end: np.ndarray
) -> np.ndarray:
    """(M, N) distance t in metres along each of M rays to each of N segments; inf where
    the ray misses the segment (parallel, behind the origin, or beyond its ends)."""
    dx, dy = np.cos(bearings)[:, None], np.sin(bearings)[:, None]
    ex, ey = (end - start)[:, 0], (end - start)[:, 1]
    wx, wy = start[:, 0] - origin[0], start[:, 1] - origin[1]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (wx * ey - wy * ex) / denom
        s = (wx * dy - wy * dx) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (s >= 0.0) & (s <= 1.0)
    return np.where(ok, t, np.inf)


def nearest_hits(
    origin: np.ndarray,
    bearings: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (M,) in metres to the first segment each ray hits (inf: none) and that
    segment's index (M,) (-1: none)."""
    if start.shape[0] == 0:
        return np.full(bearings.shape, np.inf), np.full(bearings.shape, -1)
    t = hit_distances(origin, bearings, start, end)
    index = np.argmin(t, axis=1)
    dist = t[np.arange(t.shape[0]), index]
    return dist, np.where(np.isfinite(dist), index, -1)


def nearest_layers(
    origin: np.ndarray, bearings: np.ndarray, start: np.ndarray, end: np.ndarray, layers: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``layers`` nearest hits of each ray, nearest first: distances (M, L) in metres
    (inf: none) and segment indices (M, L) (-1: none)."""
    m, n = bearings.shape[0], start.shape[0]
    if n == 0:
        return np.full((m, layers), np.inf), np.full((m, layers), -1)
    t = hit_distances(origin, bearings, start, end)
    k = min(layers, n)
    part = (
        np.argpartition(t, k - 1, axis=1)[:, :k] if k < n else np.broadcast_to(np.arange(n), (m, n))
    )
    dist = np.take_along_axis(t, part, axis=1)
    order = np.argsort(dist, axis=1)
    dist = np.take_along_axis(dist, order, axis=1)
    index = np.take_along_axis(part, order, axis=1)
    if k < layers:
        dist = np.concatenate([dist, np.full((m, layers - k), np.inf)], axis=1)
        index = np.concatenate([index, np.full((m, layers - k), -1)], axis=1)
    return dist, np.where(np.isfinite(dist), index, -1)
