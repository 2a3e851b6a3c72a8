"""A simulated robot in 2-D floor plans: worlds, laser, panoramic camera, odometry,
behaviours, a trajectory runner, the ground truth of what could be perceived, and the
realism settings (clutter, people, lighting, wheel slip)."""

from fingerprint_slam.sim.behaviours import (
    CentreOfFreeSpace,
    Command,
    MidlineFollowing,
    Percept,
    WallFollowing,
    WaypointFollowing,
)
from fingerprint_slam.sim.camera import CameraConfig, render_panorama
from fingerprint_slam.sim.generate import builtin_world, random_world
from fingerprint_slam.sim.geometry import Geometry, compile_world, region_at
from fingerprint_slam.sim.lidar import LaserConfig, simulate_scan
from fingerprint_slam.sim.realism import REALISM_PRESETS, RealismConfig
from fingerprint_slam.sim.routes import plan_route, region_graph
from fingerprint_slam.sim.runner import Robot, Step, Trajectory, run_trajectory
from fingerprint_slam.sim.sampling import random_poses
from fingerprint_slam.sim.truth import visible_boundaries, visible_corners, visible_patches
from fingerprint_slam.sim.world import BUILTIN_WORLDS, World, WorldFormatError
from fingerprint_slam.sim.world_file import load_world, parse_world, save_world

__all__ = [
    "BUILTIN_WORLDS",
    "REALISM_PRESETS",
    "CameraConfig",
    "CentreOfFreeSpace",
    "Command",
    "Geometry",
    "LaserConfig",
    "MidlineFollowing",
    "Percept",
    "RealismConfig",
    "Robot",
    "Step",
    "Trajectory",
    "WallFollowing",
    "WaypointFollowing",
    "World",
    "WorldFormatError",
    "builtin_world",
    "compile_world",
    "load_world",
    "parse_world",
    "plan_route",
    "random_poses",
    "random_world",
    "region_at",
    "region_graph",
    "render_panorama",
    "run_trajectory",
    "save_world",
    "simulate_scan",
    "visible_boundaries",
    "visible_corners",
    "visible_patches",
]
