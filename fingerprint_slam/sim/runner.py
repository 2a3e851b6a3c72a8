"""The trajectory runner: drive a simulated robot with a behaviour and record every step.

At step k the robot, at true pose x_k, takes a laser scan (and a panorama every
``image_every`` steps), the behaviour turns the percept into a command (v, ω), the
wheels move by the commanded displacements for ``dt`` seconds unless that would bring the
robot closer than its radius to an obstacle (then it stays: ``bumped``), and the encoders
report those displacements with the Chong–Kleeman noise of eq. 2.2.  Step k records the
sensing at x_k, the odometry measured from k−1 to k (zero at k = 0), the dead-reckoned
pose, the command, the region label of x_k and, on request, the true visible features.

Everything is deterministic given the seed: laser noise, pixel noise and wheel slip draw
from separate streams, so recording images or not leaves the scans and odometry unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fingerprint_slam.sensors import LaserScan, Odometry, PanoramicImage
from fingerprint_slam.sim.behaviours import Command, Percept
from fingerprint_slam.sim.camera import CameraConfig, render_panorama
from fingerprint_slam.sim.geometry import Geometry, compile_world, region_at
from fingerprint_slam.sim.lidar import LaserConfig, simulate_scan
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.truth import (
    TrueBoundary,
    TrueCorner,
    TruePatch,
    visible_boundaries,
    visible_corners,
    visible_patches,
)
from fingerprint_slam.sim.world import World

__all__ = ["Robot", "Step", "Trajectory", "TrueFeatures", "run_trajectory", "true_features"]


@dataclass(frozen=True)
class Robot:
    """The simulated robot: odometry constants, laser and camera, body radius (m) and
    speed limits (m/s, rad/s)."""

    odometry: Odometry = field(default_factory=Odometry)
    laser: LaserConfig = field(default_factory=LaserConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    radius: float = 0.3
    max_speed: float = 0.8
    max_omega: float = 1.5


@dataclass(frozen=True)
class TrueFeatures:
    """What could be perceived from a pose (see :mod:`fingerprint_slam.sim.truth`)."""

    corners: tuple[TrueCorner, ...]
    boundaries: tuple[TrueBoundary, ...]
    patches: tuple[TruePatch, ...]


@dataclass(frozen=True, eq=False)
class Step:
    """One recorded step (see the module doc); times in seconds, poses (x, y, θ) in metres
    and radians, wheels (right, left) in metres."""

    time: float
    pose: np.ndarray
    odometry_pose: np.ndarray
    wheels: tuple[float, float]
    scan: LaserScan
    image: PanoramicImage | None
    command: Command
    label: str | None
    bumped: bool
    truth: TrueFeatures | None


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The steps of a run, with the world name and seed it came from."""

    world: str
    seed: int
    steps: tuple[Step, ...]

    @property
    def poses(self) -> np.ndarray:
        """(T, 3) true poses."""
        return np.array([s.pose for s in self.steps])

    @property
    def odometry_poses(self) -> np.ndarray:
        """(T, 3) dead-reckoned poses."""
        return np.array([s.odometry_pose for s in self.steps])

    @property
    def wheels(self) -> np.ndarray:
        """(T, 2) measured wheel displacements (right, left), metres."""
        return np.array([s.wheels for s in self.steps])

    @property
    def labels(self) -> list[str | None]:
        """Region label of each step."""
        return [s.label for s in self.steps]

    def __len__(self) -> int:
        return len(self.steps)


def true_features(geometry: Geometry, pose: np.ndarray, robot: Robot) -> TrueFeatures:
    """The true visible corners, boundaries and colour patches from ``pose``."""
    return TrueFeatures(
        tuple(visible_corners(geometry, pose, robot.laser)),
        tuple(visible_boundaries(geometry, pose, robot.camera)),
        tuple(visible_patches(geometry, pose, robot.camera)),
    )


def run_trajectory(
    world: World,
    behaviour,
    start: np.ndarray,
    steps: int,
    *,
    dt: float = 0.25,
    seed: int = 0,
    robot: Robot | None = None,
    image_every: int = 1,
    truth: bool = False,
    stop_when_done: bool = True,
    geometry: Geometry | None = None,
) -> Trajectory:
    """Run ``behaviour`` (see :mod:`fingerprint_slam.sim.behaviours`) from ``start``
    (x, y metres, θ radians) for at most ``steps`` steps of ``dt`` seconds.

    image_every: record a panorama every that many steps (0: never); truth: record the
    true visible features at each step; stop_when_done: end when the behaviour says so.
    """
    robot = robot or Robot()
    geometry = geometry or compile_world(world)
    laser_rng, camera_rng, wheel_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    pose = np.asarray(start, dtype=float).copy()
    if clearance(geometry, pose[None, :2], height=0.05)[0] < robot.radius:
        raise ValueError(f"start pose {tuple(pose)} is closer than {robot.radius} m to an obstacle")
    odo_pose = pose.copy()
    state = behaviour.initial_state()
    wheels = (0.0, 0.0)
    bumped = False
    out = []
    for k in range(steps):
        t = k * dt
        scan = simulate_scan(geometry, pose, robot.laser, laser_rng, timestamp=t)
        image = None
        if image_every and k % image_every == 0:
            image = render_panorama(geometry, pose, robot.camera, camera_rng, timestamp=t)
        percept = Percept(scan, wheels, dt, robot.odometry.wheelbase, pose.copy())
        command, state = behaviour(percept, state)
        out.append(
            Step(
                time=t,
                pose=pose.copy(),
                odometry_pose=odo_pose.copy(),
                wheels=wheels,
                scan=scan,
                image=image,
                command=command,
                label=region_at(world, pose[:2])[0],
                bumped=bumped,
                truth=true_features(geometry, pose, robot) if truth else None,
            )
        )
        if command.done and stop_when_done:
            break
        v = float(np.clip(command.v, -robot.max_speed, robot.max_speed))
        omega = float(np.clip(command.omega, -robot.max_omega, robot.max_omega))
        d_right, d_left = robot.odometry.wheels(v, omega, dt)
        moved = robot.odometry.step(pose, d_right, d_left)
        bumped = clearance(geometry, moved[None, :2], height=0.05)[0] < robot.radius
        if bumped:
            d_right = d_left = 0.0
        else:
            pose = moved
        measured = robot.odometry.measure(wheel_rng, d_right, d_left)
        wheels = (float(measured[0]), float(measured[1]))
        odo_pose = robot.odometry.step(odo_pose, *wheels)
    return Trajectory(world.name, seed, tuple(out))
