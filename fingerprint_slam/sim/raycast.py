"""Vectorised ray casting: all rays against all segments at once (numpy broadcasting).

A ray leaves ``origin`` (metres) along world bearing φ (radians); a segment runs from
``start`` to ``end``.  The hit solves origin + t·(cos φ, sin φ) = start + s·(end − start)
with t > 0 (metres along the ray) and 0 <= s <= 1 (position along the segment).
"""

from __future__ import annotations

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.sim._raycast_numba import nearest_layers_kernel

__all__ = ["hit_distances", "nearest_hits", "nearest_layers", "nearest_layers_brute"]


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
    dist, index = nearest_layers(origin, bearings, start, end, 1)
    return dist[:, 0], index[:, 0]


def nearest_layers(
    origin: np.ndarray, bearings: np.ndarray, start: np.ndarray, end: np.ndarray, layers: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``layers`` nearest hits of each ray, nearest first: distances (M, L) in metres
    (inf: none) and segment indices (M, L) (-1: none); among equal distances the lower
    segment index first.  The distances are those of :func:`hit_distances`, bit for bit
    (:func:`nearest_layers_brute` is the same answer from the full matrix)."""
    if isinstance(layers, bool) or not isinstance(layers, int | np.integer) or layers < 1:
        raise DomainError(f"nearest_layers: layers = {layers!r} must be an integer >= 1")
    bearings = np.asarray(bearings, dtype=float)
    origin = np.asarray(origin, dtype=float)
    return nearest_layers_kernel(
        float(origin[0]), float(origin[1]), np.cos(bearings), np.sin(bearings),
        np.ascontiguousarray(start, dtype=float), np.ascontiguousarray(end, dtype=float),
        int(layers))


def nearest_layers_brute(
    origin: np.ndarray, bearings: np.ndarray, start: np.ndarray, end: np.ndarray, layers: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`nearest_layers` by sorting the full (M, N) matrix of :func:`hit_distances`
    (a stable sort, so ties also go to the lower index): the reference of the kernel."""
    m, n = bearings.shape[0], start.shape[0]
    if n == 0:
        return np.full((m, layers), np.inf), np.full((m, layers), -1)
    t = hit_distances(origin, bearings, start, end)
    k = min(layers, n)
    index = np.argsort(t, axis=1, kind="stable")[:, :k]
    dist = np.take_along_axis(t, index, axis=1)
    if k < layers:
        dist = np.concatenate([dist, np.full((m, layers - k), np.inf)], axis=1)
        index = np.concatenate([index, np.full((m, layers - k), -1)], axis=1)
    return dist, np.where(np.isfinite(dist), index, -1)
