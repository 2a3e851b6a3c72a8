"""Topological SLAM with fingerprints of places (A. Tapus, EPFL 2005), written with bayesprog."""

from fingerprint_slam.cost import CostModel
from fingerprint_slam.features.extract import extract_features, place_fingerprint
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.sensors import LaserScan, Odometry, PanoramicImage

__all__ = [
    "CostModel",
    "Feature",
    "Fingerprint",
    "LaserScan",
    "Odometry",
    "PanoramicImage",
    "extract_features",
    "place_fingerprint",
]
