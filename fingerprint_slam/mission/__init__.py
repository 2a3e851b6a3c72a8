"""Missions: the simulated SLAM mission end to end, real-log runs, their configuration,
evaluation and report."""

from fingerprint_slam.mission.compare import CONDITIONS, compare_localizers, perturb
from fingerprint_slam.mission.config import (
    PRESETS,
    CalibrationConfig,
    ConfigError,
    EvaluationConfig,
    MissionConfig,
    PlaceConfig,
    SlamConfig,
    config_from_dict,
    config_to_dict,
    config_to_toml,
    load_config,
)
from fingerprint_slam.mission.evaluation import (
    convergence,
    path_scores,
    revisit_episodes,
    score_loops,
    truth_nodes,
    truth_sets,
)
from fingerprint_slam.mission.logs import LOG_SLAM, localize_log, log_drive, map_log, map_model
from fingerprint_slam.mission.report import PAPER_TABLE_1, report_markdown
from fingerprint_slam.mission.run import (
    MissionSetup,
    calibrate,
    explore,
    localize_drive,
    mission_setup,
    run_mission,
    start_region,
)

__all__ = [
    "CONDITIONS",
    "LOG_SLAM",
    "PAPER_TABLE_1",
    "PRESETS",
    "CalibrationConfig",
    "ConfigError",
    "EvaluationConfig",
    "MissionConfig",
    "MissionSetup",
    "PlaceConfig",
    "SlamConfig",
    "calibrate",
    "compare_localizers",
    "config_from_dict",
    "config_to_dict",
    "config_to_toml",
    "convergence",
    "explore",
    "load_config",
    "localize_drive",
    "localize_log",
    "log_drive",
    "map_log",
    "map_model",
    "mission_setup",
    "path_scores",
    "perturb",
    "report_markdown",
    "revisit_episodes",
    "run_mission",
    "score_loops",
    "start_region",
    "truth_nodes",
    "truth_sets",
]
