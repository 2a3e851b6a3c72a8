"""Sensor records and the differential-drive odometry model (thesis eq. 2.1–2.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DomainError
from fingerprint_slam.sensors import (
    LaserScan,
    Odometry,
    PanoramicImage,
    heading_variance,
    integrate_odometry,
    odometry_jacobians,
    odometry_step,
    propagate_covariance,
    relative_position_covariance,
    sample_wheel_slip,
    wheel_displacements,
    wheels_between,
)
from fingerprint_slam.sim.drive import odometry_readings


def test_laser_scan_validity_and_points():
    scan = LaserScan(angles=[-0.5, 0.0, 0.5, 1.0], ranges=[1.0, np.inf, 8.0, 2.0], max_range=8.0)
    assert scan.valid.tolist() == [True, False, False, True]
    np.testing.assert_allclose(
        scan.points(), [[math.cos(-0.5), math.sin(-0.5)], [2 * math.cos(1.0), 2 * math.sin(1.0)]]
    )
    with pytest.raises(ValueError, match="strictly increasing"):
        LaserScan(angles=[0.0, 0.0], ranges=[1.0, 1.0])
    with pytest.raises(ValueError, match=r"has 2 beams but LaserScan\.ranges has 3"):
        LaserScan(angles=[0.0, 0.1], ranges=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="pose must be"):
        LaserScan(angles=[0.0, 0.1], ranges=[1.0, 1.0], pose=[1.0, 2.0])
    with pytest.raises(ValueError):
        scan.ranges[0] = 3.0  # records are read-only


def test_panoramic_image_validation():
    pixels = np.zeros((4, 8, 3))
    image = PanoramicImage(pixels, np.linspace(-3, 3, 8))
    assert image.shape == (4, 8)
    with pytest.raises(ValueError, match="NaN or inf"):
        PanoramicImage(np.full((4, 8, 3), np.nan), np.linspace(-3, 3, 8))
    with pytest.raises(ValueError, match="8 columns but 7 azimuths"):
        PanoramicImage(pixels, np.linspace(-3, 3, 7))


def test_odometry_step_straight_and_turning():
    pose = np.array([1.0, 2.0, 0.5])
    np.testing.assert_allclose(
        odometry_step(pose, 0.3, 0.3, 0.5), [1 + 0.3 * math.cos(0.5), 2 + 0.3 * math.sin(0.5), 0.5]
    )
    # turning on the spot: δρ = 0, δθ = (δρ_R − δρ_L)/d
    np.testing.assert_allclose(odometry_step(pose, 0.1, -0.1, 0.5), [1.0, 2.0, 0.9])
    # an arc: eq. 2.3 moves by δρ along the mean heading θ + δθ/2
    out = odometry_step(pose, 0.35, 0.25, 0.5)
    d_rho, d_theta = 0.3, 0.2
    np.testing.assert_allclose(
        out, [1 + d_rho * math.cos(0.6), 2 + d_rho * math.sin(0.6), 0.5 + d_theta]
    )


def test_wheel_displacements_invert_eq_2_3():
    d_right, d_left = wheel_displacements(0.4, 0.3, 0.5, 0.6)
    assert 0.5 * (d_right + d_left) == pytest.approx(0.2)
    assert (d_right - d_left) / 0.6 == pytest.approx(0.15)


@settings(max_examples=40, deadline=None)
@given(st.floats(-3, 3), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.2, 1.0))
def test_jacobians_match_finite_differences(theta, d_right, d_left, wheelbase):
    pose = np.array([0.3, -0.2, theta])
    fx, fu = odometry_jacobians(pose, d_right, d_left, wheelbase)
    h = 1e-6
    for j in range(3):
        dp = np.zeros(3)
        dp[j] = h
        num = (
            odometry_step(pose + dp, d_right, d_left, wheelbase)
            - odometry_step(pose - dp, d_right, d_left, wheelbase)
        ) / (2 * h)
        num[2] = math.remainder(num[2] * 2 * h, 2 * math.pi) / (2 * h)
        np.testing.assert_allclose(fx[:, j], num, atol=1e-6)
    for j, (dr, dl) in enumerate(((h, 0.0), (0.0, h))):
        plus = odometry_step(pose, d_right + dr, d_left + dl, wheelbase)
        minus = odometry_step(pose, d_right - dr, d_left - dl, wheelbase)
        num = (plus - minus) / (2 * h)
        num[2] = math.remainder((plus - minus)[2], 2 * math.pi) / (2 * h)
        np.testing.assert_allclose(fu[:, j], num, atol=1e-6)


def test_integrate_equals_step_by_step():
    rng = np.random.default_rng(0)
    d_right, d_left = rng.uniform(0, 0.2, 50), rng.uniform(0, 0.2, 50)
    poses = integrate_odometry(np.array([1.0, 1.0, 3.0]), d_right, d_left, 0.5)
    pose = np.array([1.0, 1.0, 3.0])
    for k in range(50):
        pose = odometry_step(pose, d_right[k], d_left[k], 0.5)
        np.testing.assert_allclose(poses[k + 1], pose, atol=1e-12)


def test_covariance_propagation_matches_monte_carlo():
    """Eq. 2.4 with U of eq. 2.2 against 20 000 noisy runs of a 20-step curve."""
    drive = Odometry(wheelbase=0.5, k_right=4e-4, k_left=2e-4)
    d_right, d_left = np.full(20, 0.11), np.full(20, 0.09)
    pose, cov = np.zeros(3), np.zeros((3, 3))
    for k in range(20):
        cov = drive.covariance(pose, cov, d_right[k], d_left[k])
        pose = drive.step(pose, d_right[k], d_left[k])
    rng = np.random.default_rng(1)
    runs = 20000
    poses = np.zeros((runs, 3))
    for k in range(20):
        noisy_r, noisy_l = sample_wheel_slip(
            rng, np.full(runs, d_right[k]), np.full(runs, d_left[k]), 4e-4, 2e-4
        )
        poses = odometry_step(poses, noisy_r, noisy_l, 0.5)
    np.testing.assert_allclose(poses.mean(axis=0), pose, atol=3e-3)
    empirical = np.cov(poses.T)
    # the linearised covariance is close to the sampled one (both within sampling error)
    np.testing.assert_allclose(np.diag(empirical), np.diag(cov), rtol=0.06)
    corr = lambda c: c[0, 2] / math.sqrt(c[0, 0] * c[2, 2])  # noqa: E731
    assert abs(corr(empirical) - corr(cov)) < 0.03


def _curvy_path(rng, steps: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Wheel displacements of a drive forward with turns, including turns on the spot."""
    d_rho = rng.uniform(0.0, 0.2, steps)
    d_rho[::10] = 0.0
    d_theta = rng.uniform(-0.3, 0.3, steps)
    return d_rho + 0.25 * d_theta, d_rho - 0.25 * d_theta


def test_wheels_between_inverts_the_integration():
    d_right, d_left = _curvy_path(np.random.default_rng(3))
    poses = integrate_odometry(np.array([2.0, -1.0, 3.0]), d_right, d_left, 0.5)
    right, left = wheels_between(poses, 0.5)
    np.testing.assert_allclose(right, d_right, atol=1e-9)
    np.testing.assert_allclose(left, d_left, atol=1e-9)


def test_heading_variance_is_the_heading_row_of_eq_2_4():
    """The cumulative heading variance against eq. 2.4's propagated θθ entry, step by
    step, on a curvy path with turns on the spot."""
    drive = Odometry(wheelbase=0.5, k_right=4e-4, k_left=1e-4)
    d_right, d_left = _curvy_path(np.random.default_rng(4))
    poses = drive.integrate(np.zeros(3), d_right, d_left)
    pose, cov, expected = np.zeros(3), np.zeros((3, 3)), [0.0]
    for r, left in zip(d_right, d_left, strict=True):
        cov = drive.covariance(pose, cov, r, left)
        pose = drive.step(pose, r, left)
        expected.append(cov[2, 2])
    np.testing.assert_allclose(drive.heading_variance(poses), expected, rtol=1e-9, atol=1e-15)
    assert heading_variance(poses, 0.5, 0.0, 0.0).max() == 0.0


def test_relative_position_covariance_is_eq_2_4_started_at_the_first_pose():
    """Between any two poses of a curvy path, the running sums give the position block of
    eq. 2.4 propagated step by step from certainty at pose i, in pose i's frame."""
    drive = Odometry(wheelbase=0.5, k_right=4e-4, k_left=1e-4)
    poses = drive.integrate(np.array([1.0, 2.0, 0.7]), *_curvy_path(np.random.default_rng(4)))
    right, left = wheels_between(poses, drive.wheelbase)
    sums = drive.dead_reckoning(poses)
    for i, j in ((0, 1), (0, 120), (17, 18), (17, 95), (60, 61), (60, 120)):
        cov = np.zeros((3, 3))
        for s in range(i, j):
            cov = drive.covariance(poses[s], cov, right[s], left[s])
        c, s_ = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        rot = np.array([[c, -s_], [s_, c]])
        np.testing.assert_allclose(relative_position_covariance(sums, i, j),
                                   rot.T @ cov[:2, :2] @ rot, rtol=1e-9, atol=1e-15)


def test_relative_position_covariance_matches_the_spread_of_noisy_odometry():
    """Over 3 000 noisy runs along a true path, the spread of pose j's position in pose i's
    frame is the predicted covariance (a second-order shortening aside)."""
    drive = Odometry(wheelbase=0.5, k_right=2e-4, k_left=3e-4)
    truth = drive.integrate(np.zeros(3), *_curvy_path(np.random.default_rng(5)))
    rng = np.random.default_rng(7)
    i, j = 20, 110
    rel = []
    for _ in range(3000):
        odo = odometry_readings(truth, drive, rng)
        c, s = math.cos(odo[i, 2]), math.sin(odo[i, 2])
        d = odo[j, :2] - odo[i, :2]
        rel.append([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    predicted = relative_position_covariance(drive.dead_reckoning(truth), i, j)
    np.testing.assert_allclose(np.cov(np.array(rel).T), predicted, rtol=0.12,
                               atol=0.12 * np.sqrt(np.outer(*[np.diag(predicted)] * 2)).max())


def test_heading_variance_matches_the_heading_error_of_noisy_odometry():
    """The heading error of odometry made from a true path with eq. 2.2's noise, over 2 000
    noisy runs, against the variance predicted from the true path: between two poses the
    error's variance is |V_j − V_i|."""
    drive = Odometry(wheelbase=0.5, k_right=2e-4, k_left=3e-4)
    truth = drive.integrate(np.zeros(3), *_curvy_path(np.random.default_rng(5)))
    rng = np.random.default_rng(6)
    errors = np.array([odometry_readings(truth, drive, rng)[:, 2] - truth[:, 2]
                       for _ in range(2000)])
    errors = (errors + np.pi) % (2 * np.pi) - np.pi
    v = drive.heading_variance(truth)
    i, j = 30, 110
    # the sample variance of 2 000 draws is within 10 % of the truth (> 3 standard errors)
    assert errors[:, j].var() == pytest.approx(v[j], rel=0.1)
    assert (errors[:, j] - errors[:, i]).var() == pytest.approx(v[j] - v[i], rel=0.1)


def test_wheel_slip_variance_is_proportional_to_distance():
    rng = np.random.default_rng(2)
    noisy, _ = sample_wheel_slip(rng, np.full(100000, 0.5), np.zeros(100000), 1e-3, 1e-3)
    assert noisy.var() == pytest.approx(1e-3 * 0.5, rel=0.02)
    with pytest.raises(ValueError, match="k_right and k_left must be >= 0"):
        Odometry(k_right=-1.0)
    direct = propagate_covariance(np.zeros(3), np.zeros((3, 3)), 0.5, 0.5, 0.5, 1e-3, 1e-3)
    assert direct[0, 0] == pytest.approx(0.25 * 2 * 1e-3 * 0.5)  # ½² (σ_R² + σ_L²) along x


# --- typed errors (issue 15): DomainError, a ValueError, naming the field -------------------


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"max_range": -1.0}, "max_range > min_range >= 0"),
        ({"max_range": float("nan")}, "LaserScan.max_range nan is not finite"),
        ({"max_range": float("inf")}, "LaserScan.max_range inf is not finite"),
        ({"max_range": 0.0}, "max_range > min_range >= 0"),
        ({"max_range": "8"}, "LaserScan.max_range must be a finite number, got '8'"),
        ({"min_range": 10**400}, "LaserScan.min_range must be a finite number, got <integer"),
        ({"pose": [0.0, float("nan"), 0.0]}, "LaserScan.pose [0.0, nan, 0.0] is not finite"),
        ({"timestamp": float("inf")}, "LaserScan.timestamp inf is not finite"),
        ({"ranges": ["a", "b"]}, "LaserScan.ranges must be an array of numbers"),
        ({"angles": [10**400, 0.0]}, "LaserScan.angles must be an array of numbers"),
    ],
)
def test_laser_scan_bad_values_are_domain_errors(kwargs, fragment):
    fields = {"angles": [0.0, 0.1], "ranges": [1.0, 2.0]} | kwargs
    with pytest.raises(DomainError) as err:
        LaserScan(**fields)
    assert fragment in str(err.value), str(err.value)


def test_image_and_odometry_errors_are_domain_errors():
    with pytest.raises(DomainError, match="NaN or inf"):
        PanoramicImage(np.full((4, 8, 3), np.nan), np.linspace(-3, 3, 8))
    with pytest.raises(DomainError, match=r"Odometry\.wheelbase must be > 0"):
        Odometry(wheelbase=0.0)
    with pytest.raises(DomainError, match=r"Odometry\.k_left nan is not finite"):
        Odometry(k_left=float("nan"))
    with pytest.raises(DomainError, match=r"Odometry\.wheelbase must be a finite number"):
        Odometry(wheelbase="wide")
