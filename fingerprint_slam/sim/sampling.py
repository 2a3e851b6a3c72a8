"""Random robot poses in a world's free space (for tests, experiments and kidnappings)."""

from __future__ import annotations

import numpy as np

from fingerprint_slam.sim.geometry import Geometry, region_at
from fingerprint_slam.sim.world import World

__all__ = ["clearance", "random_poses"]


def clearance(geometry: Geometry, points: np.ndarray, height: float | None = None) -> np.ndarray:
    """Distance (metres) from each of (M, 2) points to the nearest segment (of those that
    cross ``height`` metres above the floor, or all of them when None)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    keep = np.ones(len(geometry), dtype=bool)
    if height is not None:
        keep = (geometry.zlo <= height) & (geometry.zhi >= height)
    a, b = geometry.start[keep], geometry.end[keep]
    if a.shape[0] == 0:
        return np.full(pts.shape[0], np.inf)
    e = b - a
    d = pts[:, None, :] - a[None]
    t = np.clip(np.einsum("mnk,nk->mn", d, e) / np.einsum("nk,nk->n", e, e), 0.0, 1.0)
    nearest = a[None] + t[..., None] * e[None]
    return np.hypot(*(pts[:, None, :] - nearest).transpose(2, 0, 1)).min(axis=1)


def random_poses(
    world: World,
    geometry: Geometry,
    rng: np.random.Generator,
    n: int,
    min_clearance: float = 0.4,
    kinds: tuple[str, ...] | None = None,
) -> np.ndarray:
    """(n, 3) poses (x, y metres, θ radians uniform on [-π, π)) drawn uniformly over the
    area of the world's regions (only those of ``kinds`` when given), at least
    ``min_clearance`` metres from every segment that reaches the floor."""
    regions = [r for r in world.regions if kinds is None or r.kind in kinds]
    if not regions:
        raise ValueError(f"world {world.name!r} has no region of kinds {kinds}")
    boxes = np.array([[*np.min(r.polygon, axis=0), *np.max(r.polygon, axis=0)] for r in regions])
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    out = np.empty((0, 2))
    allowed = {r.id for r in regions}
    for _ in range(100):
        k = rng.choice(len(regions), size=4 * n, p=area / area.sum())
        pts = boxes[k, :2] + rng.random((4 * n, 2)) * (boxes[k, 2:] - boxes[k, :2])
        labels = region_at(world, pts)
        inside = np.array([lab in allowed for lab in labels])
        pts = pts[inside]
        pts = pts[clearance(geometry, pts, height=0.05) >= min_clearance]
        out = np.concatenate([out, pts])
        if out.shape[0] >= n:
            break
    else:
        raise ValueError(f"world {world.name!r}: found too few free poses ({out.shape[0]} of {n})")
    headings = rng.uniform(-np.pi, np.pi, size=n)
    return np.column_stack([out[:n], headings])
