"""The local scenes of the structure and door experiments: geometry that means what it says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.experiments.scenes import (
    OPEN_ARMS,
    door_observation,
    door_scene,
    sector_maxima,
    structure_observation,
)
from fingerprint_slam.sim.world_file import parse_world
from fingerprint_slam.vocabulary import DOORS, STRUCTURES

# sector index of each arm when the first sector is centred on the heading (counter-clockwise)
ARM_SECTOR = {"ahead": 0, "left": 2, "behind": 4, "right": 6}


def test_every_structure_has_its_scene() -> None:
    assert set(OPEN_ARMS) == set(STRUCTURES)


@pytest.mark.parametrize("kind", STRUCTURES)
def test_open_arms_read_far_and_closed_ones_near(kind: str) -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = structure_observation(kind, rng)
        for arm, sector in ARM_SECTOR.items():
            if arm in OPEN_ARMS[kind]:
                assert obs[sector] > 3.0, (kind, arm, obs)
            else:
                assert obs[sector] < 2.0, (kind, arm, obs)


@pytest.mark.parametrize("kind", DOORS)
def test_door_scenes_are_valid_worlds(kind: str) -> None:
    world, pose, zone = door_scene(kind, np.random.default_rng(1))
    parse_world(world)
    assert abs(abs(zone) - math.pi / 2) < 1e-12
    assert pose.shape == (3,)


def test_an_open_doorway_reads_beyond_the_corridor_wall() -> None:
    rng = np.random.default_rng(2)
    wall = np.mean([door_observation("none", rng).max() for _ in range(10)])
    open_ = np.mean([door_observation("open", rng).max() for _ in range(10)])
    assert wall < 2.0 < open_


def test_sector_maxima_by_hand() -> None:
    bearings = np.radians([-10.0, 10.0, 80.0, 100.0, 179.0])
    ranges = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    starts = np.radians([-45.0, 45.0, 135.0])
    np.testing.assert_allclose(sector_maxima(bearings, ranges, starts, math.pi / 2), [2, 4, 5])
