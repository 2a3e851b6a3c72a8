"""Driving a simulated robot along planned poses: noisy odometry and the readings' descriptors.

:func:`odometry_readings` turns true poses into dead-reckoned ones with the slip noise of
eq. 2.2; :func:`drive` senses at every pose (the simulator), describes each reading with a
place model (:mod:`fingerprint_slam.place.model`) and records the whole as a :class:`Drive`,
with kidnappings between segments.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.fingerprint import wrap_angle
from fingerprint_slam.place.model import PlaceModel, Reading
from fingerprint_slam.sensors import Odometry, wheels_between, wrap_angles
from fingerprint_slam.sim.geometry import region_at
from fingerprint_slam.sim.world import World

__all__ = ["Drive", "drive", "odometry_readings"]


def odometry_readings(
    true_poses: np.ndarray, odometry: Odometry, rng: np.random.Generator | None
) -> np.ndarray:
    """(T, 3) dead-reckoned poses (metres, radians) from the wheel displacements between
    consecutive true poses, each disturbed by the slip noise of eq. 2.2 (none without
    ``rng``); the first pose is the true one.

    Each step is the true relative motion plus what the noisy wheels change in eq. 2.3:
    u' = u + f(δρ_R', δρ_L') − f(δρ_R, δρ_L), u the true step in the previous pose's
    frame, f eq. 2.3's step from the wheel displacements of :func:`~fingerprint_slam.
    sensors.wheels_between` and δρ' those displacements with slip.  Along an arc (a
    differential drive's step) u = f(δρ_R, δρ_L) and this is eq. 2.3 with the noisy
    wheels; a step eq. 2.3 cannot drive (a logged laser pose that moved sideways, or
    poses far apart across a turn) keeps its true relative motion, so without noise the
    true poses come back exactly instead of an error that no noise model predicts."""
    true_poses = np.asarray(true_poses, dtype=float)
    wheelbase = odometry.wheelbase
    right, left = wheels_between(true_poses, wheelbase)
    true_step = _local_steps(true_poses)
    step = true_step if rng is None else (
        true_step + _arc_steps(*odometry.measure(rng, right, left), wheelbase)
        - _arc_steps(right, left, wheelbase))
    theta = true_poses[0, 2] + np.concatenate([[0.0], np.cumsum(step[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    out = np.empty_like(true_poses)
    out[:, 0] = true_poses[0, 0] + np.concatenate(
        [[0.0], np.cumsum(c * step[:, 0] - s * step[:, 1])])
    out[:, 1] = true_poses[0, 1] + np.concatenate(
        [[0.0], np.cumsum(s * step[:, 0] + c * step[:, 1])])
    out[:, 2] = wrap_angles(theta)
    return out


def _local_steps(poses: np.ndarray) -> np.ndarray:
    """(T−1, 3) each pose in the previous one's frame (dx, dy, wrapped dθ)."""
    d = np.diff(poses[:, :2], axis=0)
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                            wrap_angles(np.diff(poses[:, 2]))])


def _arc_steps(right: np.ndarray, left: np.ndarray, wheelbase: float) -> np.ndarray:
    """(T−1, 3) eq. 2.3's step in the previous pose's frame for the wheel displacements."""
    d_rho, d_theta = 0.5 * (right + left), (right - left) / wheelbase
    return np.column_stack([d_rho * np.cos(0.5 * d_theta), d_rho * np.sin(0.5 * d_theta),
                            d_theta])


@dataclass(frozen=True, eq=False)
class Drive:
    """A recorded drive: per step the true pose (T, 3) and the odometric pose (T, 3)
    (metres, radians), the region label under the robot and the place model's descriptor
    of the reading there; ``kidnapped`` lists the steps at which the robot was carried
    elsewhere without its odometry noticing; ``extract_ms`` (T,) the time the description
    took at each step (milliseconds)."""

    true_poses: np.ndarray
    odometry: np.ndarray
    labels: tuple[str | None, ...]
    descriptors: tuple[Any, ...]
    kidnapped: tuple[int, ...] = ()
    extract_ms: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.descriptors)

    @property
    def steps(self) -> np.ndarray:
        """(T,) odometric distance of each step (0 for the first), metres."""
        return np.concatenate([[0.0], np.hypot(*np.diff(self.odometry[:, :2], axis=0).T)])

    @property
    def travelled(self) -> np.ndarray:
        """(T,) odometric distance travelled since the first step, metres."""
        return np.cumsum(self.steps)

    def part(self, start: int, stop: int) -> Drive:
        """Steps ``start..stop-1`` as a drive of their own."""
        kid = tuple(k - start for k in self.kidnapped if start < k < stop)
        ms = None if self.extract_ms is None else self.extract_ms[start:stop]
        return Drive(self.true_poses[start:stop], self.odometry[start:stop],
                     self.labels[start:stop], self.descriptors[start:stop], kid, ms)


def drive(
    world: World,
    segments: Sequence[np.ndarray],
    sense: Callable[[np.ndarray, np.random.Generator], tuple],
    model: PlaceModel,
    odometry: Odometry,
    rng: np.random.Generator,
    progress=None,
) -> Drive:
    """Drive along the true poses of ``segments`` (each (T_k, 3)), one after the other.

    At every pose ``sense(pose, rng)`` returns the (laser scan, panorama or None) of the
    simulator and ``model`` describes the reading taken at the dead-reckoned pose (timed;
    the describer's state carried along the drive).  Odometry is noisy (eq. 2.2); between
    two segments the robot is kidnapped: carried to the next segment's start while its
    encoders report one ordinary step straight ahead.
    """
    if not segments:
        raise DomainError("drive needs at least one segment of poses")
    poses, odo, kidnapped = [], [], []
    last = None
    for seg in segments:
        seg = np.asarray(seg, dtype=float)
        if last is None:
            part = odometry_readings(seg, odometry, rng)
        else:
            kidnapped.append(sum(len(p) for p in poses))
            step = float(np.median(np.hypot(*np.diff(seg[:, :2], axis=0).T))) if len(seg) > 1 \
                else 0.15
            # the encoders saw one step straight ahead from the last dead-reckoned pose
            start = last + np.array([step * math.cos(last[2]), step * math.sin(last[2]), 0.0])
            part = odometry_readings(seg, odometry, rng)
            part = _moved(part, start)
        poses.append(seg)
        odo.append(part)
        last = part[-1]
    poses_all, odo_all = np.concatenate(poses), np.concatenate(odo)
    labels = tuple(region_at(world, poses_all[:, :2]))
    out, ms = [], []
    state = model.start()
    for pose, odo_pose in zip(poses_all, odo_all, strict=True):
        scan, image = sense(pose, rng)
        t0 = time.perf_counter()
        state, descriptor = model.describe(state, Reading(scan, image, odo_pose))
        out.append(descriptor)
        ms.append(1e3 * (time.perf_counter() - t0))
        if progress is not None:
            progress.update(1)
    return Drive(poses_all, odo_all, labels, tuple(out), tuple(kidnapped), np.array(ms))


def _moved(odometry_poses: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Dead-reckoned poses re-anchored so that the first one is ``start`` (rigid motion)."""
    first = odometry_poses[0]
    turn = wrap_angle(float(start[2] - first[2]))
    c, s = math.cos(turn), math.sin(turn)
    rel = odometry_poses[:, :2] - first[:2]
    xy = start[:2] + np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]])
    theta = wrap_angles(odometry_poses[:, 2] + turn)
    return np.column_stack([xy, theta])
