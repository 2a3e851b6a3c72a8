"""Feature extraction of thesis chapter 3: laser lines and corners, camera vertical edges
and colour patches, their uncertainty, and the glue that makes fingerprints of them."""

from fingerprint_slam.features.extract import FeatureConfig, extract_features, place_fingerprint
from fingerprint_slam.features.laser import (
    Corner,
    LineConfig,
    LineSegment,
    extract_corners,
    extract_lines,
    fit_line,
    split_and_merge,
)
from fingerprint_slam.features.vision import (
    HUE_LETTERS,
    ColourConfig,
    ColourPatch,
    EdgeConfig,
    VerticalEdge,
    colour_patches,
    hue_letter,
    rgb_to_hsi,
    vertical_edges,
)

__all__ = [
    "HUE_LETTERS",
    "ColourConfig",
    "ColourPatch",
    "Corner",
    "EdgeConfig",
    "FeatureConfig",
    "LineConfig",
    "LineSegment",
    "VerticalEdge",
    "colour_patches",
    "extract_corners",
    "extract_features",
    "extract_lines",
    "fit_line",
    "hue_letter",
    "place_fingerprint",
    "rgb_to_hsi",
    "split_and_merge",
    "vertical_edges",
]
