"""Ground truth of what the robot could perceive from a pose, for scoring extractors.

* **Corners** (laser): the vertices of the segments that cross the scanning plane --
  wall ends, wall junctions, door-leaf ends, furniture corners -- seen from the robot as a
  corner: the two walls around the robot's side of the vertex do not form a straight
  line (a free end counts), the line of sight is clear, and it is within ``max_distance``.
  A corner is *observable* when, besides, at least ``min_beams`` beams of the noise-free
  scan land on its walls within ``reach`` metres of it (a wall end of two distant beams is
  in view but cannot be extracted).
* **Vertical boundaries** (camera): the bearings of segment ends where the noise-free
  image differs on the two sides: strength = mean over rows of the absolute difference of
  the red/green mix between the columns just left and right of the bearing (hidden ends
  and ends between two look-alike surfaces have strength ~0).
* **Colour patches** (camera): runs of columns where one hue letter (the nearest letter to
  the true HSI hue of a saturated surface's colour) covers at least ``min_rows`` of the
  rows of the noise-free image.

Bearings are radians in the robot frame, positions metres in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fingerprint_slam.features.vision import circular_runs
from fingerprint_slam.fingerprint import HUE_LETTERS
from fingerprint_slam.sim.camera import CameraConfig, camera_azimuths, render_columns
from fingerprint_slam.sim.geometry import Geometry
from fingerprint_slam.sim.lidar import LaserConfig, laser_bearings, true_ranges
from fingerprint_slam.sim.raycast import hit_distances

__all__ = [
    "TrueBoundary",
    "TrueCorner",
    "TruePatch",
    "true_hue",
    "visible_boundaries",
    "visible_corners",
    "visible_patches",
]


_LASER = LaserConfig()
_CAMERA = CameraConfig()


@dataclass(frozen=True)
class TrueCorner:
    """A corner in view: world position (metres), robot-frame bearing (radians), distance
    (metres), and whether the laser can observe it (see the module doc)."""

    x: float
    y: float
    bearing: float
    distance: float
    observable: bool


@dataclass(frozen=True)
class TrueBoundary:
    """A vertical boundary: robot-frame bearing (radians) and contrast strength (mean
    absolute R/G-mix difference per row across it, intensity units)."""

    bearing: float
    strength: float


@dataclass(frozen=True)
class TruePatch:
    """A visible coloured region: hue letter, robot-frame bearings of its first and last
    columns (radians, the run goes counter-clockwise from ``low`` to ``high``) and the
    largest number of rows it covers in one column."""

    letter: str
    low: float
    high: float
    rows: int

    def contains(self, bearing: float, margin: float = 0.0) -> bool:
        """Whether ``bearing`` lies in the run, widened by ``margin`` radians each side."""
        width = (self.high - self.low) % (2.0 * math.pi)
        return (bearing - self.low + margin) % (2.0 * math.pi) <= width + 2.0 * margin


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


# --------------------------------------------------------------------------- corners


@lru_cache(maxsize=16)
def _vertices(
    geometry: Geometry, height: float
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Vertices of the segments crossing the plane at ``height``: positions (K, 2), the
    world directions of the walls leaving each vertex, and the segments touching it."""
    crossing = np.flatnonzero(
        (geometry.zlo <= height) & (geometry.zhi >= height) & geometry.structural
    )
    a, b = geometry.start[crossing], geometry.end[crossing]
    ends = np.concatenate([a, b])
    keys = np.round(ends / 1e-6).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    verts = ends[np.sort(first)]
    arms: list[np.ndarray] = []
    touching: list[np.ndarray] = []
    e = b - a
    length = np.hypot(e[:, 0], e[:, 1])
    for v in verts:
        d = v - a
        s = np.einsum("ij,ij->i", d, e) / length**2
        off = np.abs(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]) / length
        on = (off < 1e-6) & (s > -1e-9) & (s < 1 + 1e-9)
        directions = []
        for k in np.flatnonzero(on):
            ang = math.atan2(e[k, 1], e[k, 0])
            if s[k] * length[k] > 1e-6:  # something of the segment lies before v
                directions.append(ang + math.pi)
            if (1 - s[k]) * length[k] > 1e-6:  # and after v
                directions.append(ang)
        arms.append(np.sort(np.mod(directions, 2.0 * math.pi)))
        touching.append(crossing[on])
    return verts, arms, touching


def _corner_like(arms: np.ndarray, towards_robot: float, min_angle: float) -> bool:
    """Whether the walls bounding the robot's side of the vertex make a corner."""
    if arms.size <= 1:
        return True
    phi = towards_robot % (2.0 * math.pi)
    k = np.searchsorted(arms, phi)
    low, high = arms[k - 1], arms[k % arms.size]
    sector = (high - low) % (2.0 * math.pi)
    return abs(sector - math.pi) > min_angle


def visible_corners(
    geometry: Geometry,
    pose: np.ndarray,
    config: LaserConfig = _LASER,
    max_distance: float | None = None,
    min_beams: int = 6,
    reach: float = 1.0,
    min_angle_deg: float = 20.0,
) -> list[TrueCorner]:
    """The corners in view from ``pose`` (x, y metres, θ radians); see the module doc.
    ``max_distance`` defaults to the laser's max range minus 0.5 m."""
    pose = np.asarray(pose, dtype=float)
    verts, arms, touching = _vertices(geometry, config.height)
    if verts.shape[0] == 0:
        return []
    max_distance = config.max_range - 0.5 if max_distance is None else max_distance
    rel = verts - pose[:2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    world_bearing = np.arctan2(rel[:, 1], rel[:, 0])
    bearing = _wrap(world_bearing - pose[2])
    candidates = np.flatnonzero((dist <= max_distance) & (dist > 0.05))
    if candidates.size == 0:
        return []
    crossing = np.flatnonzero((geometry.zlo <= config.height) & (geometry.zhi >= config.height))
    t = hit_distances(
        pose[:2], world_bearing[candidates], geometry.start[crossing], geometry.end[crossing]
    )
    blocked = (t < dist[candidates, None] - 0.01).any(axis=1)
    allowed = _in_beams(bearing[candidates], config)
    beams = laser_bearings(config)
    ranges, hit = true_ranges(geometry, pose, beams, config.height)
    hits = pose[:2] + ranges[:, None] * np.stack(
        [np.cos(beams + pose[2]), np.sin(beams + pose[2])], axis=1
    )
    in_range = ranges < config.max_range
    out = []
    min_angle = math.radians(min_angle_deg)
    for c, is_blocked, ok in zip(candidates, blocked, allowed, strict=True):
        if is_blocked or not ok:
            continue
        if not _corner_like(arms[c], world_bearing[c] + math.pi, min_angle):
            continue
        near = in_range & np.isin(hit, touching[c])
        near &= np.hypot(*(hits - verts[c]).T) <= reach
        out.append(
            TrueCorner(
                float(verts[c, 0]), float(verts[c, 1]), float(bearing[c]), float(dist[c]),
                bool(np.count_nonzero(near) >= min_beams),
            )
        )  # fmt: skip
    return out


def _in_beams(bearing: np.ndarray, config: LaserConfig) -> np.ndarray:
    """Bearings outside the blind zones (with a one-degree margin)."""
    deg = np.degrees(bearing)
    ok = np.ones(bearing.shape, dtype=bool)
    for low, high in config.blind_zones_deg:
        ok &= ~(((deg - (low - 1.0)) % 360.0) < (high - low + 2.0))
    return ok


# --------------------------------------------------------------------------- boundaries


def visible_boundaries(
    geometry: Geometry,
    pose: np.ndarray,
    config: CameraConfig = _CAMERA,
    delta_deg: float = 0.3,
    min_strength: float = 0.005,
) -> list[TrueBoundary]:
    """Vertical boundaries seen from ``pose`` with contrast at least ``min_strength``,
    sorted by bearing; ends closer than 2·``delta_deg`` are one (the stronger)."""
    pose = np.asarray(pose, dtype=float)
    ends = np.concatenate([geometry.start, geometry.end])
    rel = ends - pose[:2]
    bearing = _wrap(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
    bearing = np.unique(np.round(bearing, 6))
    delta = math.radians(delta_deg)
    columns = np.concatenate([bearing - delta, bearing + delta])
    colours, _, _ = render_columns(geometry, pose, columns, config)
    mix = 0.5 * (colours[..., 0] + colours[..., 1])
    m = bearing.size
    strength = np.abs(mix[:, :m] - mix[:, m:]).mean(axis=0)
    order = np.argsort(-strength)
    kept: list[int] = []
    for i in order:
        if strength[i] < min_strength:
            break
        if all(abs(_wrap(bearing[i] - bearing[k])) >= 2 * delta for k in kept):
            kept.append(int(i))
    return sorted(
        (TrueBoundary(float(bearing[i]), float(strength[i])) for i in kept),
        key=lambda b: b.bearing,
    )


# --------------------------------------------------------------------------- colours


def true_hue(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hue on [0, 256) and saturation of RGB (..., 3), by the chromaticity angle
    atan2(√3 (G − B), 2R − G − B) (the HSI hue, computed without arccos)."""
    rgb = np.asarray(rgb, dtype=float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hue = np.mod(np.arctan2(math.sqrt(3.0) * (g - b), 2.0 * r - g - b), 2.0 * math.pi)
    total = r + g + b
    with np.errstate(divide="ignore", invalid="ignore"):
        sat = np.where(total > 0, 1.0 - 3.0 * np.min(rgb, axis=-1) / total, 0.0)
    return hue * (256.0 / (2.0 * math.pi)), sat


def visible_patches(
    geometry: Geometry,
    pose: np.ndarray,
    config: CameraConfig = _CAMERA,
    saturation: tuple[float, float] = (0.25, 0.95),
    min_rows: int = 1,
) -> list[TruePatch]:
    """Visible coloured regions from ``pose``: runs of the panorama's columns where one
    hue letter covers at least ``min_rows`` rows of the noise-free image (one ray per
    column), sorted by their first bearing."""
    pose = np.asarray(pose, dtype=float)
    azimuths = camera_azimuths(config.width)
    _, ids, _ = render_columns(geometry, pose, azimuths, config)
    hue, sat = true_hue(geometry.rgb)
    letters = np.mod(np.floor(hue / 16.0 + 0.5).astype(int), 16)
    coloured = (sat >= saturation[0]) & (sat <= saturation[1])
    pixel_letter = np.where(
        ids >= 0, np.where(coloured[np.maximum(ids, 0)], letters[np.maximum(ids, 0)], -1), -1
    )
    out = []
    for letter in np.unique(pixel_letter[pixel_letter >= 0]):
        rows = np.count_nonzero(pixel_letter == letter, axis=0)
        mask = rows >= min_rows
        for run in circular_runs(mask):
            out.append(
                TruePatch(
                    HUE_LETTERS[int(letter)], float(azimuths[run[0]]), float(azimuths[run[-1]]),
                    int(rows[run].max()),
                )
            )  # fmt: skip
    return sorted(out, key=lambda p: p.low)
