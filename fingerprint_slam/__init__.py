"""Topological SLAM with fingerprints of places (A. Tapus, EPFL 2005), written with bayesprog."""

from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint

__all__ = [
    "CostModel",
    "Feature",
    "Fingerprint",
]
