"""Topological SLAM with any place model: the map, mapping, motion, the localizer (the
engine's compilation of the POMDP program) and its belief-gated matching, map update, loop
closing (its reference score calibrated on the exploration), relaxation of node positions
over the measured edges, route consistency."""

from fingerprint_slam.slam.gating import GatedMatch, GatingConfig, NodeIndex
from fingerprint_slam.slam.localizer import (
    UNMAPPED,
    Localizer,
    LocalizerConfig,
    ResetConfig,
    RunResult,
    StepResult,
    encoded_scores,
    localization_program,
)
from fingerprint_slam.slam.loop_calibration import calibrate_reference
from fingerprint_slam.slam.loops import LoopConfig, LoopEvent, SlamResult, map_with_loops
from fingerprint_slam.slam.mapping import (
    DEFAULT_THETA,
    DEFAULT_THETA_LASER,
    MappingConfig,
    build_map,
    calibrate_theta,
    join_places,
    sample_indices,
    segment_nodes,
)
from fingerprint_slam.slam.motion import MotionConfig, NodeMotion, node_motion
from fingerprint_slam.slam.relax import relax_map, relaxed_positions, resistance_distances
from fingerprint_slam.slam.route import RouteConfig, ael, route_localize
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap, relative_pose
from fingerprint_slam.slam.update import UpdateConfig, update_map

__all__ = [
    "DEFAULT_THETA",
    "DEFAULT_THETA_LASER",
    "UNMAPPED",
    "GatedMatch",
    "GatingConfig",
    "Localizer",
    "LocalizerConfig",
    "LoopConfig",
    "LoopEvent",
    "MapEdge",
    "MapNode",
    "MappingConfig",
    "MotionConfig",
    "NodeIndex",
    "NodeMotion",
    "ResetConfig",
    "RouteConfig",
    "RunResult",
    "SlamResult",
    "StepResult",
    "TopologicalMap",
    "UpdateConfig",
    "ael",
    "build_map",
    "calibrate_reference",
    "calibrate_theta",
    "encoded_scores",
    "join_places",
    "localization_program",
    "map_with_loops",
    "node_motion",
    "relative_pose",
    "relax_map",
    "relaxed_positions",
    "resistance_distances",
    "route_localize",
    "sample_indices",
    "segment_nodes",
    "update_map",
]
