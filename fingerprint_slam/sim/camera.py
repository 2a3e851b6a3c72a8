"""The simulated omnidirectional camera: an unwarped 360° panorama rendered from the
world's geometry (the equiangular mirror of §2.4 makes rows equally spaced in elevation).

Column j looks along robot-frame azimuth -π + (j + ½)·2π/W; row i along elevation
``top - (i + ½)·(top - bottom)/H``.  A ray at elevation e that meets a segment at
distance d is at height z = camera_height + d·tan e; the pixel takes the colour of the
nearest segment whose height span holds z, else the floor (e < 0), the ceiling or the sky.
So walls are bands whose height follows distance, and vertical boundaries appear where
surfaces, corners and door frames meet.

Shading: a face's colour is scaled by ``ambient + diffuse·(1 + cos(ν − λ))/2`` with ν the
world-frame direction of the face's normal (towards the camera) and λ the world's light
azimuth, so two faces of a corner differ in brightness and the image of a place does not
depend on the robot's heading.  ``gain`` and ``tint`` model an illumination change
(overall brightness and colour cast); ``noise_sigma`` adds Gaussian pixel noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingerprint_slam.sensors import PanoramicImage
from fingerprint_slam.sim.geometry import Geometry
from fingerprint_slam.sim.raycast import nearest_layers

__all__ = [
    "CEILING",
    "FLOOR",
    "SKY",
    "CameraConfig",
    "camera_azimuths",
    "camera_elevations",
    "render_columns",
    "render_panorama",
]

#: surface ids of pixels that show no segment
FLOOR, CEILING, SKY = -1, -2, -3


@dataclass(frozen=True)
class CameraConfig:
    """Camera constants: image size (pixels), elevation span (degrees, bottom and top),
    mounting height (metres), lighting (ambient, diffuse, gain, RGB tint), pixel noise σ
    (in [0, 1] units), horizontal supersampling, and how many depth layers a ray keeps
    (3 is enough when furniture is lower than the camera)."""

    width: int = 720
    height: int = 60
    elevation_deg: tuple[float, float] = (-50.0, 50.0)
    camera_height: float = 1.1
    ambient: float = 0.55
    diffuse: float = 0.45
    gain: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    noise_sigma: float = 0.02
    supersample: int = 2
    layers: int = 3

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 4:
            raise ValueError(f"CameraConfig image {self.width}×{self.height} is too small")
        low, high = self.elevation_deg
        if not -90 < low < high < 90:
            raise ValueError(
                "CameraConfig.elevation_deg must satisfy -90 < low < high < 90, "
                f"got {self.elevation_deg}"
            )
        if self.supersample < 1 or self.layers < 1:
            raise ValueError("CameraConfig.supersample and layers must be >= 1")
        if self.noise_sigma < 0 or self.gain <= 0:
            raise ValueError("CameraConfig needs noise_sigma >= 0 and gain > 0")


def camera_azimuths(width: int) -> np.ndarray:
    """(W,) robot-frame azimuths of the column centres, radians, increasing from -π."""
    return -math.pi + (np.arange(width) + 0.5) * (2.0 * math.pi / width)


def camera_elevations(config: CameraConfig) -> np.ndarray:
    """(H,) elevations of the row centres, radians, row 0 at the top."""
    low, high = np.radians(config.elevation_deg)
    return high - (np.arange(config.height) + 0.5) * ((high - low) / config.height)


def render_columns(
    geometry: Geometry, pose: np.ndarray, azimuths: np.ndarray, config: CameraConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free colours (H, M, 3), surface ids (H, M) (segment index, or FLOOR, CEILING,
    SKY) and distances (H, M) in metres (inf for floor/ceiling/sky) of M single-ray
    columns at robot-frame ``azimuths`` (radians) from ``pose`` (x, y metres, θ radians);
    gain and tint applied."""
    pose = np.asarray(pose, dtype=float)
    azimuths = np.asarray(azimuths, dtype=float)
    elevations = camera_elevations(config)
    dist, index = nearest_layers(
        pose[:2], azimuths + pose[2], geometry.start, geometry.end, config.layers
    )
    h, m = elevations.size, azimuths.size
    up = (elevations > 0)[:, None]
    if geometry.ceiling_rgb is not None:
        ids = np.where(up, CEILING, FLOOR) * np.ones((1, m), dtype=np.int64)
    else:
        ids = np.where(up, SKY, FLOOR) * np.ones((1, m), dtype=np.int64)
    depth = np.full((h, m), np.inf)
    tan_e = np.tan(elevations)[:, None]
    for layer in range(config.layers - 1, -1, -1):  # painter's order: far to near
        d, k = dist[:, layer], index[:, layer]
        hit = k >= 0
        if not hit.any():
            continue
        kk = np.maximum(k, 0)
        z = config.camera_height + d[None, :] * tan_e
        inside = hit[None, :] & (z >= geometry.zlo[kk][None, :]) & (z <= geometry.zhi[kk][None, :])
        ids = np.where(inside, kk[None, :], ids)
        depth = np.where(inside, d[None, :], depth)
    colours = _shade(geometry, pose, ids, config)
    return colours, ids, depth


def _shade(
    geometry: Geometry, pose: np.ndarray, ids: np.ndarray, config: CameraConfig
) -> np.ndarray:
    n = len(geometry)
    table = np.empty((n + 3, 3))
    if n:
        e = geometry.end - geometry.start
        normal = np.stack([-e[:, 1], e[:, 0]], axis=1)
        facing = np.einsum("ij,ij->i", normal, pose[None, :2] - geometry.start) >= 0
        normal = np.where(facing[:, None], normal, -normal)
        nu = np.arctan2(normal[:, 1], normal[:, 0])
        light = config.ambient + config.diffuse * 0.5 * (1.0 + np.cos(nu - geometry.light_azimuth))
        table[:n] = geometry.rgb * light[:, None]
    flat = config.ambient + 0.5 * config.diffuse
    # FLOOR, CEILING, SKY (-1, -2, -3) take the rows n, n + 1, n + 2 of the table
    table[n - 1 - FLOOR] = np.asarray(geometry.floor_rgb) * flat
    table[n - 1 - CEILING] = np.asarray(geometry.ceiling_rgb or geometry.sky_rgb)
    table[n - 1 - SKY] = np.asarray(geometry.sky_rgb)
    rows = np.where(ids >= 0, ids, n - 1 - ids)
    out = table[rows] * (config.gain * np.asarray(config.tint))
    return np.clip(out, 0.0, 1.0)


def render_panorama(
    geometry: Geometry,
    pose: np.ndarray,
    config: CameraConfig = CameraConfig(),
    rng: np.random.Generator | None = None,
    timestamp: float | None = None,
) -> PanoramicImage:
    """The panoramic image seen from ``pose`` (x, y metres, θ radians): ``supersample``
    rays per column averaged, plus N(0, noise_sigma²) pixel noise when ``rng`` is given."""
    w, s = config.width, config.supersample
    sub = -math.pi + (np.arange(w * s) + 0.5) * (2.0 * math.pi / (w * s))
    colours, _, _ = render_columns(geometry, pose, sub, config)
    pixels = colours.reshape(config.height, w, s, 3).mean(axis=2)
    if rng is not None and config.noise_sigma > 0:
        pixels = pixels + config.noise_sigma * rng.standard_normal(pixels.shape)
    return PanoramicImage(
        pixels=np.clip(pixels, 0.0, 1.0),
        azimuths=camera_azimuths(w),
        elevations=camera_elevations(config),
        timestamp=timestamp,
    )
