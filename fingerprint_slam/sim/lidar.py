"""The simulated 360° laser: two back-to-back scanners by vectorised ray casting.

Defaults follow the thesis (§2.3): 0.5° resolution, 8 m range, σ = 5 mm range noise.  The
scanning plane is ``height`` metres above the floor: only segments that cross it (walls,
door leaves, furniture; not posters high on a wall) return the beam.  ``blind_zones_deg``
lists bearing intervals (robot frame, degrees, [low, high)) where the two scanners leave
no beam, e.g. ``((-92, -88), (88, 92))`` for the left/right blind zones of Fig. 2.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fingerprint_slam.sensors import LaserScan
from fingerprint_slam.sim.geometry import Geometry
from fingerprint_slam.sim.raycast import nearest_hits

__all__ = ["LaserConfig", "laser_bearings", "simulate_scan", "true_ranges"]


@dataclass(frozen=True)
class LaserConfig:
    """Laser constants: resolution (degrees), ranges (metres), noise σ (metres), scanning
    plane height (metres) and blind zones (robot-frame degree intervals)."""

    resolution_deg: float = 0.5
    max_range: float = 8.0
    min_range: float = 0.02
    sigma: float = 0.005
    height: float = 0.35
    blind_zones_deg: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not 0 < self.resolution_deg <= 45:
            raise ValueError(
                f"LaserConfig.resolution_deg must lie in (0, 45], got {self.resolution_deg}"
            )
        if not self.max_range > self.min_range >= 0:
            raise ValueError("LaserConfig needs max_range > min_range >= 0")
        if self.sigma < 0:
            raise ValueError(f"LaserConfig.sigma must be >= 0, got {self.sigma}")
        for low, high in self.blind_zones_deg:
            if not low < high:
                raise ValueError(f"LaserConfig.blind_zones_deg interval ({low}, {high}) is empty")


def laser_bearings(config: LaserConfig) -> np.ndarray:
    """Robot-frame beam bearings in radians: -180° + i·resolution, blind zones removed."""
    n = round(360.0 / config.resolution_deg)
    degrees = -180.0 + np.arange(n) * (360.0 / n)
    keep = np.ones(n, dtype=bool)
    for low, high in config.blind_zones_deg:
        wrapped = (degrees - low) % 360.0
        keep &= ~(wrapped < (high - low))
    return np.radians(degrees[keep])


def true_ranges(
    geometry: Geometry, pose: np.ndarray, bearings: np.ndarray, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free distance (metres, inf: nothing) along robot-frame ``bearings`` from
    ``pose`` (x, y metres, θ radians) to the first segment crossing the plane at
    ``height``, and that segment's index (-1: none)."""
    crossing = (geometry.zlo <= height) & (geometry.zhi >= height)
    idx = np.flatnonzero(crossing)
    dist, hit = nearest_hits(
        np.asarray(pose[:2], dtype=float),
        bearings + pose[2],
        geometry.start[idx],
        geometry.end[idx],
    )
    return dist, np.where(hit >= 0, idx[np.maximum(hit, 0)], -1)


def simulate_scan(
    geometry: Geometry,
    pose: np.ndarray,
    config: LaserConfig = LaserConfig(),
    rng: np.random.Generator | None = None,
    timestamp: float | None = None,
) -> LaserScan:
    """A scan from ``pose``: true ranges plus N(0, σ²) noise (none when rng is None);
    beams that hit nothing within max_range read max_range (no return)."""
    pose = np.asarray(pose, dtype=float)
    bearings = laser_bearings(config)
    dist, _ = true_ranges(geometry, pose, bearings, config.height)
    if rng is not None and config.sigma > 0:
        dist = dist + config.sigma * rng.standard_normal(dist.shape)
    ranges = np.where(dist < config.max_range, dist, config.max_range)
    return LaserScan(
        angles=bearings,
        ranges=ranges,
        max_range=config.max_range,
        min_range=config.min_range,
        pose=pose,
        timestamp=timestamp,
    )
