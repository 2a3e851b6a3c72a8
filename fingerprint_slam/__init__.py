"""Topological SLAM with fingerprints of places (A. Tapus, EPFL 2005), written with bayesprog."""

from fingerprint_slam.cost import CostModel
from fingerprint_slam.features.extract import extract_features, place_fingerprint
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.io.mapfile import MapFileError, load_map, save_map
from fingerprint_slam.localization import Localizer, map_with_loops
from fingerprint_slam.mapping import build_map
from fingerprint_slam.sensors import LaserScan, Odometry, PanoramicImage
from fingerprint_slam.topomap import MapEdge, MapNode, TopologicalMap

__all__ = [
    "CostModel",
    "Feature",
    "Fingerprint",
    "LaserScan",
    "Localizer",
    "MapEdge",
    "MapFileError",
    "MapNode",
    "Odometry",
    "PanoramicImage",
    "TopologicalMap",
    "build_map",
    "extract_features",
    "load_map",
    "map_with_loops",
    "place_fingerprint",
    "save_map",
]
