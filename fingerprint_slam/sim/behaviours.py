"""Behaviours of chapter 5 that move the simulated robot.

A behaviour is a frozen dataclass of parameters with two methods: ``initial_state()`` and
``__call__(percept, state) -> (Command, state)``; state is an immutable value the runner
threads through the steps, so a behaviour holds no state itself.

* :class:`MidlineFollowing` (§5.3): finds two walls on either side (laser lines longer
  than 1 m, collinear pieces connected), the robot's offset ``e`` from the mid-line and its
  angle ``θ`` to the walls, and steers with the control law of eq. 5.1,
  ω = (−k_θ v θ − k_e e)/v, critically damped for k_θ² = 4 k_e (the thesis's "k_θ = 4 k_e"
  is the same condition written for its normalised gains).
* :class:`WallFollowing` (§5.2): keeps ``distance`` metres from the wall on one side, the
  state X = [e, θ] estimated by the Kalman filter of eq. 5.6–5.17 (prediction from the
  wheel displacements, correction from the extracted line's (r, α) and its covariance).
* :class:`CentreOfFreeSpace` (§5.4): drives to the centre of gravity of the scan points
  weighted by their distance (eq. 5.18) until it is within ``tolerance`` of it.
* :class:`WaypointFollowing`: heads for each waypoint (world frame, metres) in turn,
  steering on the ground-truth pose as a teleoperator would; it slows down and turns
  away when the laser sees an obstacle close ahead.

Units: metres, seconds, radians; ω positive counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingerprint_slam.features.laser import LineConfig, LineSegment, extract_lines
from fingerprint_slam.fingerprint import wrap_angle
from fingerprint_slam.sensors import LaserScan

__all__ = [
    "CentreOfFreeSpace",
    "Command",
    "MidlineFollowing",
    "Percept",
    "WallFollowing",
    "WallState",
    "WaypointFollowing",
    "detect_walls",
    "free_space_centre",
    "kalman_predict",
    "kalman_update",
]


@dataclass(frozen=True)
class Command:
    """A motion command: forward speed v (m/s), turn rate ω (rad/s); ``done`` when the
    behaviour has reached its goal."""

    v: float
    omega: float
    done: bool = False


@dataclass(frozen=True, eq=False)
class Percept:
    """What a behaviour sees at one step: the scan, the wheel displacements (right, left,
    metres) measured since the previous step, the step length (s), the wheelbase (m) and
    the ground-truth pose (x, y, θ) for behaviours that steer on it."""

    scan: LaserScan
    wheels: tuple[float, float]
    dt: float
    wheelbase: float
    pose: np.ndarray


_LINES = LineConfig()


@dataclass(frozen=True)
class Wall:
    """A wall seen in the robot frame: distance r (m), normal angle α (rad), total length of
    its collinear pieces (m) and the (r, α) covariance of the longest piece."""

    r: float
    alpha: float
    length: float
    covariance: np.ndarray


def detect_walls(
    scan: LaserScan, min_length: float = 1.0, config: LineConfig = _LINES
) -> list[Wall]:
    """Walls of a scan (§5.2.1): lines connected when collinear (normals within 5°,
    distances within 0.15 m), kept when their total length exceeds ``min_length``."""
    groups: list[list[LineSegment]] = []
    for line in sorted(extract_lines(scan, config), key=lambda s: -s.length):
        for group in groups:
            ref = group[0]
            if (
                abs(wrap_angle(line.alpha - ref.alpha)) < math.radians(5)
                and abs(line.r - ref.r) < 0.15
            ):
                group.append(line)
                break
        else:
            groups.append([line])
    walls = []
    for group in groups:
        total = sum(s.length for s in group)
        if total >= min_length:
            ref = group[0]
            walls.append(Wall(ref.r, ref.alpha, total, ref.covariance))
    return sorted(walls, key=lambda w: -w.length)


def _side_wall(walls: list[Wall], side: int) -> Wall | None:
    """The longest wall whose normal points within 45° of the robot's left (side=+1) or
    right (side=−1)."""
    for wall in walls:
        if abs(wrap_angle(wall.alpha - side * math.pi / 2)) < math.pi / 4:
            return wall
    return None


def _steer(theta: float, e: float, v: float, k_e: float, k_theta: float, max_omega: float) -> float:
    """Eq. 5.1: ω = (−k_θ v θ − k_e e) / v, clipped to ±max_omega."""
    omega = (-k_theta * v * theta - k_e * e) / max(v, 1e-3)
    return float(np.clip(omega, -max_omega, max_omega))


@dataclass(frozen=True)
class MidlineFollowing:
    """Mid-line following (§5.3) at ``speed`` m/s; gains k_e (1/s²·m/s) and k_θ (1/s)
    with k_θ² = 4 k_e by default (critical damping)."""

    speed: float = 0.4
    k_e: float = 0.5
    k_theta: float = math.sqrt(4 * 0.5)
    max_omega: float = 1.0

    def initial_state(self) -> None:
        return None

    def __call__(self, percept: Percept, state: None) -> tuple[Command, None]:
        walls = detect_walls(percept.scan)
        left, right = _side_wall(walls, +1), _side_wall(walls, -1)
        if left is None and right is None:
            return Command(self.speed, 0.0), state
        thetas, weights = [], []
        for wall, side in ((left, +1), (right, -1)):
            if wall is not None:
                # a wall along the robot has its normal at ±90°; the remainder is −θ
                thetas.append(wrap_angle(side * math.pi / 2 - wall.alpha))
                weights.append(wall.length)
        theta = float(np.average(thetas, weights=weights))
        # offset to the left of the mid-line (r is the perpendicular distance to a wall)
        e = 0.0 if left is None or right is None else 0.5 * (right.r - left.r)
        return Command(
            self.speed, _steer(theta, e, self.speed, self.k_e, self.k_theta, self.max_omega)
        ), state


@dataclass(frozen=True)
class WallState:
    """Kalman filter state of wall following: X = [e, θ] (metres, radians) and its
    covariance P, or None before the first wall."""

    x: np.ndarray | None
    p: np.ndarray | None


@dataclass(frozen=True)
class WallFollowing:
    """Wall following (§5.2) on the ``side`` ("left" or "right") at ``distance`` metres;
    k_R, k_L of the odometry noise (metres) for the prediction step."""

    side: str = "right"
    distance: float = 0.8
    speed: float = 0.4
    k_e: float = 0.5
    k_theta: float = math.sqrt(4 * 0.5)
    k_right: float = 2e-5
    k_left: float = 2e-5
    max_omega: float = 1.0

    def __post_init__(self) -> None:
        if self.side not in ("left", "right"):
            raise ValueError(f'WallFollowing.side must be "left" or "right", got {self.side!r}')

    def initial_state(self) -> WallState:
        return WallState(None, None)

    def __call__(self, percept: Percept, state: WallState) -> tuple[Command, WallState]:
        mirror = self.side == "left"  # a left wall is a right wall in the mirrored world
        d_right, d_left = percept.wheels
        if mirror:
            d_right, d_left = d_left, d_right
        x, p = state.x, state.p
        if x is not None:
            x, p = kalman_predict(
                x, p, d_right, d_left, percept.wheelbase, self.k_right, self.k_left
            )
        wall = _side_wall(detect_walls(percept.scan), +1 if mirror else -1)
        if wall is not None:
            theta_obs = (
                wrap_angle(wall.alpha - math.pi / 2)
                if mirror
                else wrap_angle(-math.pi / 2 - wall.alpha)
            )
            z = np.array([wall.r - self.distance, theta_obs])
            c = wall.covariance
            # z = (r, ∓α) + const: the sign of α flips the correlation in the mirrored case
            sign = 1.0 if mirror else -1.0
            r_cov = np.array([[c[0, 0], sign * c[0, 1]], [sign * c[0, 1], c[1, 1]]])
            r_cov = r_cov + np.diag([1e-4, 1e-4])  # floor: a line is never exact
            if x is None:
                x, p = z, r_cov
            else:
                x, p = kalman_update(x, p, z, r_cov)
        if x is None:
            return Command(self.speed, 0.0), WallState(None, None)
        omega = _steer(float(x[1]), float(x[0]), self.speed, self.k_e, self.k_theta, self.max_omega)
        return Command(self.speed, -omega if mirror else omega), WallState(x, p)


def kalman_predict(
    x: np.ndarray,
    p: np.ndarray,
    d_right: float,
    d_left: float,
    wheelbase: float,
    k_r: float,
    k_l: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Prediction of X = [e, θ] for a wall on the right (eq. 5.6–5.11):
    e' = e + δρ sin(θ + δθ/2), θ' = θ + δθ; P' = ∇f_x P ∇f_xᵀ + ∇f_u U ∇f_uᵀ."""
    d_rho = 0.5 * (d_right + d_left)
    d_theta = (d_right - d_left) / wheelbase
    a = float(x[1]) + 0.5 * d_theta
    fx = np.array([[1.0, d_rho * math.cos(a)], [0.0, 1.0]])
    b = d_rho * math.cos(a) / (2.0 * wheelbase)
    fu = np.array([[0.5 * math.sin(a) + b, 0.5 * math.sin(a) - b], [1 / wheelbase, -1 / wheelbase]])
    u = np.diag([k_r * abs(d_right), k_l * abs(d_left)])
    x_new = np.array([x[0] + d_rho * math.sin(a), wrap_angle(x[1] + d_theta)])
    return x_new, fx @ p @ fx.T + fu @ u @ fu.T


def kalman_update(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Correction (eq. 5.14–5.17) with h(X) = X (∇h = I): G = P (P + R)⁻¹,
    X' = X + G (z − X) (angle innovation wrapped), P' = P − G P."""
    gain = p @ np.linalg.inv(p + r)
    innovation = z - x
    innovation[1] = wrap_angle(innovation[1])
    return x + gain @ innovation, p - gain @ p


def free_space_centre(scan: LaserScan) -> np.ndarray:
    """Centre of gravity of the free space (eq. 5.18), robot frame (metres): scan points
    weighted by their distance (beams with no return count at max range)."""
    r = np.where(scan.valid, scan.ranges, scan.max_range)
    r = np.where(np.isfinite(r), r, scan.max_range)
    x, y = r * np.cos(scan.angles), r * np.sin(scan.angles)
    return np.array([r @ x, r @ y]) / r.sum()


@dataclass(frozen=True)
class CentreOfFreeSpace:
    """Go to the centre of free space (§5.4); done within ``tolerance`` metres of it."""

    speed: float = 0.3
    tolerance: float = 0.15
    k_turn: float = 1.5
    max_omega: float = 1.0

    def initial_state(self) -> None:
        return None

    def __call__(self, percept: Percept, state: None) -> tuple[Command, None]:
        gx, gy = free_space_centre(percept.scan)
        distance = math.hypot(gx, gy)
        if distance <= self.tolerance:
            return Command(0.0, 0.0, done=True), state
        bearing = math.atan2(gy, gx)
        v = self.speed * max(0.0, math.cos(bearing)) * min(1.0, distance / 0.5)
        omega = float(np.clip(self.k_turn * bearing, -self.max_omega, self.max_omega))
        return Command(v, omega), state


@dataclass(frozen=True)
class WaypointFollowing:
    """Follow ``waypoints`` ((x, y) metres, world frame) in order; a waypoint is reached
    within ``tolerance`` metres; the state is the index of the next waypoint."""

    waypoints: tuple[tuple[float, float], ...]
    speed: float = 0.5
    tolerance: float = 0.3
    k_turn: float = 2.0
    max_omega: float = 1.2
    clearance: float = 0.45

    def initial_state(self) -> int:
        return 0

    def __call__(self, percept: Percept, state: int) -> tuple[Command, int]:
        pose = percept.pose
        while state < len(self.waypoints):
            gx, gy = self.waypoints[state]
            if math.hypot(gx - pose[0], gy - pose[1]) > self.tolerance:
                break
            state += 1
        if state >= len(self.waypoints):
            return Command(0.0, 0.0, done=True), state
        gx, gy = self.waypoints[state]
        error = wrap_angle(math.atan2(gy - pose[1], gx - pose[0]) - pose[2])
        v = self.speed * max(0.0, math.cos(error))
        omega = self.k_turn * error
        scan = percept.scan
        ahead = (
            scan.valid & (np.abs(scan.angles) < math.radians(35)) & (scan.ranges < self.clearance)
        )
        if ahead.any():  # something close in front: stop advancing, turn to the open side
            left = np.count_nonzero(ahead & (scan.angles > 0))
            right = np.count_nonzero(ahead & (scan.angles <= 0))
            v = 0.0
            omega = -self.max_omega if left > right else self.max_omega
        return Command(v, float(np.clip(omega, -self.max_omega, self.max_omega))), state
