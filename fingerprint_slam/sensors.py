"""Raw sensor records and the odometry model of the thesis (chapter 2).

Three records, one per sensor of the BIBA robot, each usable with simulated or real data:

* :class:`LaserScan` -- bearings (radians, robot frame, counter-clockwise, 0 = ahead) and
  ranges (metres) of one 2-D scan; a range that is not finite, ``<= min_range`` or
  ``>= max_range`` means "no return".
* :class:`PanoramicImage` -- an unwarped 360° image, H×W×3 RGB floats in [0, 1]; column j
  looks along ``azimuths[j]`` (radians, robot frame, increasing with j), row i along
  ``elevations[i]`` (radians above the horizon, decreasing with i: row 0 is the top).
* :class:`Odometry` -- the differential-drive model: wheel displacements, the pose update of
  eq. 2.3 and the Chong–Kleeman covariance of eq. 2.2/2.4.

The odometry maths is in pure, vectorised functions (:func:`odometry_step`,
:func:`odometry_jacobians`, :func:`propagate_covariance`, :func:`integrate_odometry`,
:func:`wheel_displacements`, :func:`sample_wheel_slip`,
:func:`relative_position_covariance`); :class:`Odometry` only holds the robot's constants and
forwards to them.

A record built from bad values (wrong shapes, NaN bearings, range limits that are not
positive and finite, a non-finite pose or timestamp) raises
:class:`~bayesprog.errors.DomainError` naming the record and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bayesprog.errors import DomainError, finite_real

__all__ = [
    "DeadReckoningSums",
    "LaserScan",
    "Odometry",
    "PanoramicImage",
    "dead_reckoning_sums",
    "heading_variance",
    "integrate_odometry",
    "odometry_jacobians",
    "odometry_step",
    "propagate_covariance",
    "relative_position_covariance",
    "sample_wheel_slip",
    "wheel_displacements",
    "wheels_between",
    "wrap_angles",
]


def _frozen_array(value, name: str, ndim: int, dtype=np.float64) -> np.ndarray:
    try:
        array = np.array(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError) as err:
        raise DomainError(f"{name} must be an array of numbers ({err})") from None
    if array.ndim != ndim:
        raise DomainError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One 2-D laser scan.

    angles: (n,) beam bearings in radians in the robot frame, strictly increasing;
    ranges: (n,) measured distances in metres (no return: not finite, ``<= min_range`` or
    ``>= max_range``); max_range, min_range: metres, finite, ``max_range > min_range >= 0``;
    pose: the sensor's (x, y, θ) in the world (metres, metres, radians, finite) when known
    (ground truth or a logged pose); timestamp: seconds, finite, or None.
    Bad values raise :class:`~bayesprog.errors.DomainError`.
    """

    angles: np.ndarray
    ranges: np.ndarray
    max_range: float = 8.0
    min_range: float = 0.0
    pose: np.ndarray | None = None
    timestamp: float | None = None

    def __post_init__(self) -> None:
        angles = _frozen_array(self.angles, "LaserScan.angles", 1)
        ranges = _frozen_array(self.ranges, "LaserScan.ranges", 1)
        if angles.shape != ranges.shape:
            raise DomainError(
                f"LaserScan.angles has {angles.size} beams but LaserScan.ranges has {ranges.size}"
            )
        if not np.all(np.isfinite(angles)):
            raise DomainError("LaserScan.angles contains a non-finite bearing")
        if angles.size > 1 and not np.all(np.diff(angles) > 0):
            raise DomainError("LaserScan.angles must be strictly increasing")
        max_range = finite_real(self.max_range, "LaserScan.max_range")
        min_range = finite_real(self.min_range, "LaserScan.min_range")
        if not max_range > min_range >= 0:
            raise DomainError(
                f"LaserScan range limits must satisfy max_range > min_range >= 0, "
                f"got min_range={self.min_range}, max_range={self.max_range}"
            )
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "max_range", max_range)
        object.__setattr__(self, "min_range", min_range)
        if self.pose is not None:
            pose = _frozen_array(self.pose, "LaserScan.pose", 1)
            if pose.shape != (3,):
                raise DomainError(f"LaserScan.pose must be (x, y, theta), got shape {pose.shape}")
            if not np.all(np.isfinite(pose)):
                raise DomainError(f"LaserScan.pose {pose.tolist()} is not finite")
            object.__setattr__(self, "pose", pose)
        if self.timestamp is not None:
            timestamp = finite_real(self.timestamp, "LaserScan.timestamp")
            object.__setattr__(self, "timestamp", timestamp)

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: the beams that returned a range."""
        with np.errstate(invalid="ignore"):
            return (
                np.isfinite(self.ranges)
                & (self.ranges > self.min_range)
                & (self.ranges < self.max_range)
            )

    def points(self) -> np.ndarray:
        """(m, 2) robot-frame x, y (metres) of the beams that returned, in beam order."""
        keep = self.valid
        r, a = self.ranges[keep], self.angles[keep]
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

    def __len__(self) -> int:
        return int(self.angles.size)


@dataclass(frozen=True, eq=False)
class PanoramicImage:
    """An unwarped panoramic image.

    pixels: (H, W, 3) RGB in [0, 1]; azimuths: (W,) radians, robot frame, column j looks
    along azimuths[j] (strictly increasing, spanning at most 2π); elevations: (H,) radians
    above the horizon (row 0 is the top), or None when unknown.
    """

    pixels: np.ndarray
    azimuths: np.ndarray
    elevations: np.ndarray | None = None
    timestamp: float | None = None

    def __post_init__(self) -> None:
        pixels = _frozen_array(self.pixels, "PanoramicImage.pixels", 3, dtype=np.float32)
        if pixels.shape[2] != 3:
            raise DomainError(f"PanoramicImage.pixels must be H×W×3, got shape {pixels.shape}")
        if not np.all(np.isfinite(pixels)):
            raise DomainError("PanoramicImage.pixels contains NaN or inf")
        azimuths = _frozen_array(self.azimuths, "PanoramicImage.azimuths", 1)
        if azimuths.size != pixels.shape[1]:
            raise DomainError(
                f"PanoramicImage has {pixels.shape[1]} columns but {azimuths.size} azimuths"
            )
        if azimuths.size > 1 and not np.all(np.diff(azimuths) > 0):
            raise DomainError("PanoramicImage.azimuths must be strictly increasing")
        object.__setattr__(self, "pixels", pixels)
        object.__setattr__(self, "azimuths", azimuths)
        if self.elevations is not None:
            elevations = _frozen_array(self.elevations, "PanoramicImage.elevations", 1)
            if elevations.size != pixels.shape[0]:
                raise DomainError(
                    f"PanoramicImage has {pixels.shape[0]} rows but {elevations.size} elevations"
                )
            object.__setattr__(self, "elevations", elevations)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return self.pixels.shape[0], self.pixels.shape[1]


# --------------------------------------------------------------------------- odometry


def wheel_displacements(
    v: np.ndarray | float, omega: np.ndarray | float, dt: float, wheelbase: float
) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel displacements (metres) of a differential drive that moves at
    linear speed ``v`` (m/s) and turn rate ``omega`` (rad/s) for ``dt`` seconds
    (the inverse of eq. 2.3: δρ = (δρ_R + δρ_L)/2, δθ = (δρ_R − δρ_L)/d)."""
    d_rho = np.asarray(v, dtype=float) * dt
    d_theta = np.asarray(omega, dtype=float) * dt
    return d_rho + 0.5 * wheelbase * d_theta, d_rho - 0.5 * wheelbase * d_theta


def wheels_between(poses: np.ndarray, wheelbase: float) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel displacements (T−1,), metres, that move a differential drive
    from each of the (T, 3) poses to the next (the inverse of eq. 2.3 per step): δθ the
    wrapped heading change, δρ the distance signed by whether the move was forward along
    the mid heading θ + δθ/2."""
    poses = np.asarray(poses, dtype=float)
    d = np.diff(poses[:, :2], axis=0)
    d_theta = wrap_angles(np.diff(poses[:, 2]))
    mid = poses[:-1, 2] + 0.5 * d_theta
    d_rho = np.hypot(d[:, 0], d[:, 1]) * np.sign(
        np.cos(mid) * d[:, 0] + np.sin(mid) * d[:, 1] + 1e-12)
    return d_rho + 0.5 * wheelbase * d_theta, d_rho - 0.5 * wheelbase * d_theta


def heading_variance(poses: np.ndarray, wheelbase: float, k_right: float, k_left: float
                     ) -> np.ndarray:
    """(T,) the variance (rad²) of the dead-reckoned heading's error at each of the (T, 3)
    odometric poses since the first, under eq. 2.2: V_t = Σ_{s<t} (k_R |δρ_R| + k_L |δρ_L|)
    / d², the wheel displacements of :func:`wheels_between` (the heading's row of eq. 2.4,
    which the position does not feed).  The heading error between poses i and j has
    variance |V_j − V_i| (independent wheel errors)."""
    right, left = wheels_between(poses, wheelbase)
    step = (k_right * np.abs(right) + k_left * np.abs(left)) / wheelbase ** 2
    return np.concatenate([[0.0], np.cumsum(step)])


class DeadReckoningSums(NamedTuple):
    """Running sums over the steps of (T, 3) odometric poses from which the covariance of
    eq. 2.4 between any two of them is read in O(1) (:func:`relative_position_covariance`).

    With C_s the step noise ∇f_u U ∇f_uᵀ of step s (eq. 2.4, world frame) and a_s = J p_s
    = (−y_s, x_s): ``pp`` Σ C_s^{xy,xy} (T, 2, 2), ``pt`` Σ C_s^{xy,θ} (T, 2), ``pt_a``
    Σ C_s^{xy,θ} a_sᵀ (T, 2, 2), ``tt`` Σ C_s^{θθ} (T,), ``tt_a`` Σ C_s^{θθ} a_s (T, 2),
    ``tt_aa`` Σ C_s^{θθ} a_s a_sᵀ (T, 2, 2), each summed over the steps up to pose t
    (0 at the first); ``poses`` the poses."""

    poses: np.ndarray
    pp: np.ndarray
    pt: np.ndarray
    pt_a: np.ndarray
    tt: np.ndarray
    tt_a: np.ndarray
    tt_aa: np.ndarray


def dead_reckoning_sums(poses: np.ndarray, wheelbase: float, k_right: float, k_left: float
                        ) -> DeadReckoningSums:
    """The :class:`DeadReckoningSums` of the (T, 3) odometric poses under eq. 2.2, the
    wheel displacements of :func:`wheels_between`."""
    poses = np.asarray(poses, dtype=float)
    right, left = wheels_between(poses, wheelbase)
    step = np.zeros((len(right), 3, 3))
    for k, (pose, r, lft) in enumerate(zip(poses[:-1], right, left, strict=True)):
        step[k] = propagate_covariance(pose, np.zeros((3, 3)), r, lft, wheelbase, k_right,
                                       k_left)
    rot = np.column_stack([-poses[1:, 1], poses[1:, 0]])  # a_s at the pose the step reaches

    def running(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])

    pt, tt = step[:, :2, 2], step[:, 2, 2]
    return DeadReckoningSums(poses, running(step[:, :2, :2]), running(pt),
                             running(pt[:, :, None] * rot[:, None, :]), running(tt),
                             running(tt[:, None] * rot),
                             running(tt[:, None, None] * rot[:, :, None] * rot[:, None, :]))


def relative_position_covariance(sums: DeadReckoningSums, i: int, j: int) -> np.ndarray:
    """(2, 2) the covariance (m²) of pose j's dead-reckoned position in pose i's frame
    (i < j), eq. 2.4 started from certainty at pose i: Σ_s C_s^{xy} + C_s^{xy,θ} r_sᵀ +
    r_s C_s^{θ,xy} + C_s^{θθ} r_s r_sᵀ over the steps s between them, r_s = J (p_j − p_s)
    the lever of step s's heading error on pose j, rotated into pose i's frame."""
    def d(x: np.ndarray) -> np.ndarray:
        return x[j] - x[i]

    p = sums.poses[j]
    aj = np.array([-p[1], p[0]])
    pt, pt_a, tt_a = d(sums.pt), d(sums.pt_a), d(sums.tt_a)
    world = (d(sums.pp) + np.outer(pt, aj) - pt_a + np.outer(aj, pt) - pt_a.T
             + d(sums.tt) * np.outer(aj, aj) - np.outer(aj, tt_a) - np.outer(tt_a, aj)
             + d(sums.tt_aa))
    c, s = math.cos(sums.poses[i, 2]), math.sin(sums.poses[i, 2])
    rot = np.array([[c, -s], [s, c]])
    return rot.T @ world @ rot


def odometry_step(
    pose: np.ndarray, d_right: np.ndarray | float, d_left: np.ndarray | float, wheelbase: float
) -> np.ndarray:
    """The pose after the wheels moved by ``d_right``, ``d_left`` metres (thesis eq. 2.3).

    pose: (..., 3) x, y in metres and θ in radians; returns (..., 3) with θ wrapped to
    [-π, π).  x' = x + δρ cos(θ + δθ/2), y' = y + δρ sin(θ + δθ/2), θ' = θ + δθ.
    """
    pose = np.asarray(pose, dtype=float)
    d_right = np.asarray(d_right, dtype=float)
    d_left = np.asarray(d_left, dtype=float)
    d_rho = 0.5 * (d_right + d_left)
    d_theta = (d_right - d_left) / wheelbase
    heading = pose[..., 2] + 0.5 * d_theta
    out = np.empty(np.broadcast_shapes(pose.shape, (*d_rho.shape, 3)))
    out[..., 0] = pose[..., 0] + d_rho * np.cos(heading)
    out[..., 1] = pose[..., 1] + d_rho * np.sin(heading)
    out[..., 2] = wrap_angles(pose[..., 2] + d_theta)
    return out


def odometry_jacobians(
    pose: np.ndarray, d_right: float, d_left: float, wheelbase: float
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ∇f_x (3×3) and ∇f_u (3×2) of eq. 2.3 with respect to the pose and to the
    wheel displacements u = [δρ_R, δρ_L] (used by eq. 2.4)."""
    d_rho = 0.5 * (d_right + d_left)
    d_theta = (d_right - d_left) / wheelbase
    a = float(pose[2]) + 0.5 * d_theta
    c, s = math.cos(a), math.sin(a)
    fx = np.array([[1.0, 0.0, -d_rho * s], [0.0, 1.0, d_rho * c], [0.0, 0.0, 1.0]])
    b = d_rho / (2.0 * wheelbase)
    fu = np.array(
        [
            [0.5 * c - b * s, 0.5 * c + b * s],
            [0.5 * s + b * c, 0.5 * s - b * c],
            [1.0 / wheelbase, -1.0 / wheelbase],
        ]
    )
    return fx, fu


def propagate_covariance(
    pose: np.ndarray,
    covariance: np.ndarray,
    d_right: float,
    d_left: float,
    wheelbase: float,
    k_right: float,
    k_left: float,
) -> np.ndarray:
    """Pose covariance after one odometry step (thesis eq. 2.4):
    P' = ∇f_x P ∇f_xᵀ + ∇f_u U ∇f_uᵀ with U = diag(k_R |δρ_R|, k_L |δρ_L|) (eq. 2.2),
    in m², m·rad and rad²."""
    fx, fu = odometry_jacobians(pose, d_right, d_left, wheelbase)
    u = np.diag([k_right * abs(d_right), k_left * abs(d_left)])
    return fx @ np.asarray(covariance, dtype=float) @ fx.T + fu @ u @ fu.T


def integrate_odometry(
    pose0: np.ndarray, d_right: np.ndarray, d_left: np.ndarray, wheelbase: float
) -> np.ndarray:
    """Dead-reckoned poses (T+1, 3) from a start pose and T wheel displacement pairs
    (metres), by eq. 2.3 applied step after step (vectorised with cumulative sums)."""
    d_right = np.asarray(d_right, dtype=float)
    d_left = np.asarray(d_left, dtype=float)
    d_rho = 0.5 * (d_right + d_left)
    d_theta = (d_right - d_left) / wheelbase
    theta = float(pose0[2]) + np.concatenate([[0.0], np.cumsum(d_theta)])
    heading = theta[:-1] + 0.5 * d_theta
    out = np.empty((d_rho.size + 1, 3))
    out[:, 0] = float(pose0[0]) + np.concatenate([[0.0], np.cumsum(d_rho * np.cos(heading))])
    out[:, 1] = float(pose0[1]) + np.concatenate([[0.0], np.cumsum(d_rho * np.sin(heading))])
    out[:, 2] = wrap_angles(theta)
    return out


def sample_wheel_slip(
    rng: np.random.Generator,
    d_right: np.ndarray | float,
    d_left: np.ndarray | float,
    k_right: float,
    k_left: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Wheel displacements as measured by the encoders: the true ones plus independent
    Gaussian errors of variance k_R |δρ_R| and k_L |δρ_L| (eq. 2.2, k in metres)."""
    d_right = np.asarray(d_right, dtype=float)
    d_left = np.asarray(d_left, dtype=float)
    noisy_r = d_right + rng.standard_normal(d_right.shape) * np.sqrt(k_right * np.abs(d_right))
    noisy_l = d_left + rng.standard_normal(d_left.shape) * np.sqrt(k_left * np.abs(d_left))
    return noisy_r, noisy_l


def wrap_angles(angle) -> np.ndarray:
    """Angles in radians (any shape), wrapped to [−π, π)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Odometry:
    """A differential-drive robot's odometry constants (thesis §2.2).

    wheelbase: distance d between the wheels in metres; k_right, k_left: the
    non-systematic error constants k_R, k_L of eq. 2.2 in metres (variance of a wheel's
    displacement error = k |δρ|).
    """

    wheelbase: float = 0.5
    k_right: float = 2e-5
    k_left: float = 2e-5

    def __post_init__(self) -> None:
        for name in ("wheelbase", "k_right", "k_left"):
            object.__setattr__(self, name, finite_real(getattr(self, name), f"Odometry.{name}"))
        if not self.wheelbase > 0:
            raise DomainError(f"Odometry.wheelbase must be > 0 metres, got {self.wheelbase}")
        if self.k_right < 0 or self.k_left < 0:
            raise DomainError(
                f"Odometry.k_right and k_left must be >= 0, got {self.k_right}, {self.k_left}"
            )

    def step(self, pose: np.ndarray, d_right, d_left) -> np.ndarray:
        """:func:`odometry_step` with this robot's wheelbase."""
        return odometry_step(pose, d_right, d_left, self.wheelbase)

    def covariance(self, pose: np.ndarray, covariance: np.ndarray, d_right, d_left) -> np.ndarray:
        """:func:`propagate_covariance` with this robot's constants."""
        return propagate_covariance(
            pose, covariance, d_right, d_left, self.wheelbase, self.k_right, self.k_left
        )

    def wheels(self, v, omega, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """:func:`wheel_displacements` with this robot's wheelbase."""
        return wheel_displacements(v, omega, dt, self.wheelbase)

    def measure(self, rng: np.random.Generator, d_right, d_left) -> tuple[np.ndarray, np.ndarray]:
        """:func:`sample_wheel_slip` with this robot's constants."""
        return sample_wheel_slip(rng, d_right, d_left, self.k_right, self.k_left)

    def heading_variance(self, poses: np.ndarray) -> np.ndarray:
        """:func:`heading_variance` of the (T, 3) odometric poses with this robot's
        constants."""
        return heading_variance(poses, self.wheelbase, self.k_right, self.k_left)

    def dead_reckoning(self, poses: np.ndarray) -> DeadReckoningSums:
        """:func:`dead_reckoning_sums` of the (T, 3) odometric poses with this robot's
        constants."""
        return dead_reckoning_sums(poses, self.wheelbase, self.k_right, self.k_left)

    def integrate(self, pose0: np.ndarray, d_right, d_left) -> np.ndarray:
        """:func:`integrate_odometry` with this robot's wheelbase."""
        return integrate_odometry(pose0, d_right, d_left, self.wheelbase)
