"""From sensor data to fingerprints: the glue, rotation invariance, real laser-only logs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.features.extract import extract_features, place_fingerprint
from fingerprint_slam.fingerprint import HUE_LETTERS
from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.sampling import random_poses
from fingerprint_slam.sim.world_file import load_world
from tests.conftest import shared_path


@pytest.fixture(scope="module")
def office():
    world = load_world("office")
    return world, compile_world(world)


def _levenshtein(a: str, b: str) -> int:
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def _cyclic_distance(a: str, b: str) -> int:
    """Edit distance between circular strings: the best over all starting points of a."""
    return min(_levenshtein(a[k:] + a[:k], b) for k in range(len(a)))


def test_features_carry_sensor_bearing_and_uncertainty(office):
    _, g = office
    pose = np.array([17.0, 12.0, 0.3])
    rng = np.random.default_rng(0)
    features = extract_features(simulate_scan(g, pose, rng=rng), render_panorama(g, pose, rng=rng))
    symbols = {f.symbol for f in features}
    assert {"c", "v"} <= symbols and symbols & set(HUE_LETTERS)
    for f in features:
        assert f.sensor == ("laser" if f.symbol == "c" else "camera")
        assert -math.pi <= f.angle < math.pi and 0.6 <= f.uncertainty <= 0.99
    assert [f.angle for f in features] == sorted(f.angle for f in features)
    fp = place_fingerprint(simulate_scan(g, pose, rng=rng), render_panorama(g, pose, rng=rng))
    assert "f" in str(fp)  # corners seen by both sensors
    gaps = np.diff(np.concatenate([fp.angles, [fp.angles[0] + 2 * math.pi]]))
    assert gaps.max() <= math.radians(20) + 1e-9  # the n features leave no empty arc over 20°


@pytest.mark.parametrize("noise", [False, True])
def test_rotating_the_robot_rotates_its_fingerprint(office, noise):
    """20 random positions, each seen at its heading and at three more (+0.7, +2.1, −1.3
    rad): the fingerprints are the same circular string up to a small edit distance
    (noise-free: every distance <= 15 % of the length; with sensor noise: <= 25 %, and
    8 % on average), and the laser corners keep their bearings relative to the turn."""
    world, g = office
    rng = np.random.default_rng(1)
    poses = random_poses(world, g, rng, 20)
    ratios = []
    for pose in poses:
        prints, corners = [], []
        for turn in (0.0, 0.7, 2.1, -1.3):
            p = pose + np.array([0.0, 0.0, turn])
            sensor_rng = rng if noise else None
            scan = simulate_scan(g, p, rng=sensor_rng)
            prints.append(str(place_fingerprint(scan, render_panorama(g, p, rng=sensor_rng))))
            corners.append(
                np.array([f.angle + turn for f in extract_features(scan, None) if f.symbol == "c"])
            )
        for k, fp in enumerate(prints[1:], start=1):
            ratios.append(_cyclic_distance(fp, prints[0]) / len(prints[0]))
            gaps = np.abs(
                (corners[k][:, None] - corners[0][None, :] + math.pi) % (2 * math.pi) - math.pi
            )
            matched = (gaps.min(axis=1) < math.radians(1.0)).mean() if gaps.size else 1.0
            assert matched >= 0.8
    ratios = np.array(ratios)
    if noise:
        assert ratios.max() <= 0.25 and ratios.mean() <= 0.08, ratios
    else:
        assert ratios.max() <= 0.15, ratios


def test_a_real_half_circle_scan_gives_a_laser_only_fingerprint():
    scans = read_carmen_scans(shared_path("carmen/freiburg-079-corrected.log.gz"))
    scan = next(s for k, s in enumerate(scans) if k == 250)
    fp = place_fingerprint(scan, None)
    assert set(str(fp)) <= {"c", "n"} and "c" in str(fp)
    corners = fp.angles[np.array([f.symbol == "c" for f in fp.features])]
    assert np.all(np.abs(corners) <= math.pi / 2 + 1e-9)  # the front half only
    # the blind back half is empty space: n features every 20° at most
    behind = np.abs(fp.angles) > math.pi / 2 + math.radians(20)
    assert behind.sum() >= 6
    assert {fp.features[i].symbol for i in np.flatnonzero(behind)} == {"n"}


def test_no_feature_at_all_gives_an_all_empty_fingerprint():
    from fingerprint_slam.sensors import LaserScan

    empty = LaserScan(np.linspace(-3, 3, 100), np.full(100, 8.0), max_range=8.0)
    assert set(str(place_fingerprint(empty, None))) == {"n"}
