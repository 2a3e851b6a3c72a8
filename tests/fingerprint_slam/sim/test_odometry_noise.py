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
