"""The odometry the real-log runs read: dead reckoning from the truth with the slip noise
of eq. 2.2, whose spread after a drive is the covariance eq. 2.4 propagates."""

from __future__ import annotations

import math

import numpy as np

from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.drive import odometry_readings


def test_dead_reckoning_spreads_as_eq_2_4_predicts():
    odometry = Odometry(wheelbase=0.5, k_right=2e-4, k_left=2e-4)
    t = np.linspace(0.0, 1.5 * math.pi, 121)  # an arc of radius 4 m, 0.16 m per step
    truth = np.column_stack([4 * np.sin(t), 4 * (1 - np.cos(t)), t])
    rng = np.random.default_rng(0)
    ends = np.array([odometry_readings(truth, odometry, rng)[-1] for _ in range(3000)])
    # the covariance of eq. 2.4 along the same wheel displacements
    step = np.hypot(*np.diff(truth[:, :2], axis=0).T)
    turn = np.diff(truth[:, 2])
    pose, cov = truth[0].copy(), np.zeros((3, 3))
    for rho, dth in zip(step, turn, strict=True):
        right, left = rho + 0.25 * dth, rho - 0.25 * dth
        cov = odometry.covariance(pose, cov, right, left)
        pose = odometry.step(pose, right, left)
    # the mean is the noise-free pose up to the second-order shortening of a wavering path
    np.testing.assert_allclose(ends.mean(axis=0), pose, atol=0.1)
    empirical = np.cov(ends.T)
    np.testing.assert_allclose(np.diag(empirical), np.diag(cov), rtol=0.12)
    assert np.corrcoef(ends[:, 0], ends[:, 2])[0, 1] * cov[0, 2] > 0  # the same coupling


def test_without_noise_the_true_poses_come_back_even_where_eq_2_3_cannot_drive():
    """Logged laser poses move sideways and lie far apart across turns; without noise the
    odometry is the truth itself, not eq. 2.3's arc through the two ends."""
    rng = np.random.default_rng(3)
    truth = np.cumsum(rng.uniform(-0.6, 0.6, (80, 3)), axis=0)  # steps with sideways parts
    truth[:, 2] = (truth[:, 2] + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(odometry_readings(truth, Odometry(), None), truth, atol=1e-9)


def test_along_arcs_the_noise_is_eq_2_3_with_the_slipping_wheels():
    """On a differential drive's own path, the odometry is eq. 2.3 integrated with the
    noisy wheel displacements, draw for draw."""
    odometry = Odometry(wheelbase=0.5, k_right=2e-4, k_left=3e-4)
    rng = np.random.default_rng(8)
    right, left = rng.uniform(0.0, 0.3, 200), rng.uniform(0.0, 0.3, 200)
    truth = odometry.integrate(np.array([1.0, -2.0, 0.4]), right, left)
    noisy = odometry.integrate(truth[0], *odometry.measure(np.random.default_rng(9), right,
                                                           left))
    np.testing.assert_allclose(odometry_readings(truth, odometry, np.random.default_rng(9)),
                               noisy, atol=1e-9)
