"""From raw sensor data to the features of a fingerprint (thesis §3.4.3, Fig. 3.17).

Step 1 of fingerprint generation: laser corners become ``c`` features, vertical edges
``v`` and colour patches their hue letters, each with its bearing in the robot frame and
its uncertainty (eq. 3.6–3.7).  Steps 2–3 (the ``f`` for a corner and an edge at the same
bearing, the ``n`` for empty arcs wider than 20°) are
:meth:`fingerprint_slam.fingerprint.Fingerprint.from_features`.

Either sensor may be missing: a real CARMEN log gives a laser over the front half circle
only, so its fingerprints hold corners and, for the blind back half, ``n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fingerprint_slam.features.laser import LineConfig, extract_corners, extract_lines
from fingerprint_slam.features.vision import (
    ColourConfig,
    EdgeConfig,
    colour_patches,
    vertical_edges,
)
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.sensors import LaserScan, PanoramicImage

__all__ = ["FeatureConfig", "extract_features", "place_fingerprint"]


@dataclass(frozen=True)
class FeatureConfig:
    """Parameters of all extractors, the camera's yaw relative to the laser (radians,
    added to image azimuths), and of fingerprint generation: the empty-space gap and
    the corner/edge fusion tolerance (degrees)."""

    lines: LineConfig = field(default_factory=LineConfig)
    edges: EdgeConfig = field(default_factory=EdgeConfig)
    colours: ColourConfig = field(default_factory=ColourConfig)
    camera_yaw: float = 0.0
    gap_deg: float = 20.0
    f_tolerance_deg: float = 3.0


_DEFAULT = FeatureConfig()


def extract_features(
    scan: LaserScan | None, image: PanoramicImage | None, config: FeatureConfig = _DEFAULT
) -> list[Feature]:
    """The ``c``, ``v`` and hue-letter features of a scan and a panorama (either may be
    None), sorted by bearing (radians, robot frame, [-π, π))."""
    features: list[Feature] = []
    if scan is not None:
        corners = extract_corners(scan, extract_lines(scan, config.lines), config.lines)
        features += [Feature("c", c.bearing, c.uncertainty, "laser") for c in corners]
    if image is not None:
        yaw = config.camera_yaw
        for edge in vertical_edges(image, config.edges):
            features.append(
                Feature("v", wrap_angle(edge.azimuth + yaw), edge.uncertainty, "camera")
            )
        for patch in colour_patches(image, config.colours):
            features.append(
                Feature(patch.letter, wrap_angle(patch.azimuth + yaw), patch.uncertainty, "camera")
            )
    return sorted(features, key=lambda f: f.angle)


def place_fingerprint(
    scan: LaserScan | None, image: PanoramicImage | None, config: FeatureConfig = _DEFAULT
) -> Fingerprint:
    """The fingerprint of a place from its scan and panorama (thesis §3.4.3): the
    extracted features, ``f`` where a corner and an edge agree within the tolerance, and
    ``n`` filling every empty arc wider than the gap.  With no feature at all the
    fingerprint is all ``n``."""
    features = extract_features(scan, image, config)
    if not features:
        # Fingerprint.from_features needs one feature to anchor the empty arcs
        count = math.ceil(360.0 / config.gap_deg)
        return Fingerprint(
            tuple(Feature("n", -math.pi + 2 * math.pi * k / count, 0.99) for k in range(count))
        )
    return Fingerprint.from_features(
        features,
        gap=math.radians(config.gap_deg),
        f_tolerance=math.radians(config.f_tolerance_deg),
    )
