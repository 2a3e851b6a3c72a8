"""Topological SLAM with fingerprints of places (A. Tapus, EPFL 2005), written with bayesprog."""

from bayesprog import _cache  # noqa: F401 - compiled kernels cached outside the package
from fingerprint_slam.cost import CostModel
from fingerprint_slam.features.extract import extract_features, place_fingerprint
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.io.mapfile import MapFileError, load_map, save_map
from fingerprint_slam.mission.config import MissionConfig, SlamConfig, load_config
from fingerprint_slam.mission.run import run_mission
from fingerprint_slam.place.fingerprint_model import FingerprintModel
from fingerprint_slam.place.model import PlaceModel, Reading, describe_all, resolve_place_model
from fingerprint_slam.sensors import LaserScan, Odometry, PanoramicImage
from fingerprint_slam.slam.localizer import Localizer, LocalizerConfig, ResetConfig
from fingerprint_slam.slam.loops import LoopConfig, map_with_loops
from fingerprint_slam.slam.mapping import MappingConfig, build_map
from fingerprint_slam.slam.motion import MotionConfig
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap
from fingerprint_slam.slam.update import UpdateConfig, update_map

__all__ = [
    "CostModel",
    "Feature",
    "Fingerprint",
    "FingerprintModel",
    "LaserScan",
    "Localizer",
    "LocalizerConfig",
    "LoopConfig",
    "MapEdge",
    "MapFileError",
    "MapNode",
    "MappingConfig",
    "MissionConfig",
    "MotionConfig",
    "Odometry",
    "PanoramicImage",
    "PlaceModel",
    "Reading",
    "ResetConfig",
    "SlamConfig",
    "TopologicalMap",
    "UpdateConfig",
    "build_map",
    "describe_all",
    "extract_features",
    "load_config",
    "load_map",
    "map_with_loops",
    "place_fingerprint",
    "resolve_place_model",
    "run_mission",
    "save_map",
    "update_map",
]
