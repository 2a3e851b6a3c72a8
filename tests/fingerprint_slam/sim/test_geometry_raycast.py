"""Compiled geometry, ray casting and the simulated laser against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from bayesprog.errors import DomainError
from fingerprint_slam.sim.clutter import add_clutter
from fingerprint_slam.sim.geometry import DOOR_LEAF, LINTEL, WALL, compile_world, region_at
from fingerprint_slam.sim.lidar import LaserConfig, laser_bearings, simulate_scan
from fingerprint_slam.sim.raycast import (
    hit_distances,
    nearest_hits,
    nearest_layers,
    nearest_layers_brute,
)
from fingerprint_slam.sim.sampling import random_poses
from fingerprint_slam.sim.world_file import load_world, parse_world

from .conftest import box_room


def _door_world(state: str, swing: str = "left") -> dict:
    raw = box_room(furniture=[])
    raw["doors"] = [{"id": "d", "from": [1, 0], "to": [2, 0], "state": state, "swing": swing}]
    return raw


def _leaf(state: str, swing: str = "left") -> np.ndarray:
    g = compile_world(parse_world(_door_world(state, swing)))
    leaves = np.flatnonzero(g.kind == DOOR_LEAF)
    assert leaves.size == (0 if state == "none" else 1)
    return np.concatenate([g.start[leaves], g.end[leaves]], axis=1)


def test_door_cuts_its_wall_and_adds_a_lintel():
    g = compile_world(parse_world(_door_world("none")))
    bottom = [
        (tuple(a), tuple(b))
        for a, b, k in zip(g.start, g.end, g.kind, strict=True)
        if k == WALL and a[1] == b[1] == 0
    ]
    assert sorted(bottom) == [((0.0, 0.0), (1.0, 0.0)), ((2.0, 0.0), (6.0, 0.0))]
    lintel = np.flatnonzero(g.kind == LINTEL)
    assert lintel.size == 1 and g.zlo[lintel[0]] == 2.0 and g.zhi[lintel[0]] == 2.5


@pytest.mark.parametrize(
    ("state", "swing", "hinge", "tip"),
    [
        ("closed", "left", (1, 0), (2, 0)),
        ("open", "left", (1, 0), (1, 1)),
        # a viewer below the door (y < 0) faces +y: its left is -x, the hinge at x = 1
        ("partly-open-left", "left", (1, 0), (1 + math.sqrt(0.5), math.sqrt(0.5))),
        ("partly-open-right", "left", (2, 0), (2 - math.sqrt(0.5), math.sqrt(0.5))),
        # swinging to the other side, the viewer stands above and faces -y: its left is +x
        ("partly-open-left", "right", (2, 0), (2 - math.sqrt(0.5), -math.sqrt(0.5))),
    ],
)
def test_door_leaf_positions(state, swing, hinge, tip):
    np.testing.assert_allclose(_leaf(state, swing)[0], [*hinge, *tip], atol=1e-12)


def test_empty_doorway_lets_the_laser_through():
    g = compile_world(parse_world(_door_world("none")))
    dist, _ = nearest_hits(
        np.array([1.5, 2.0]), np.array([-math.pi / 2]), g.start[g.zlo == 0], g.end[g.zlo == 0]
    )
    assert math.isinf(dist[0])
    g = compile_world(parse_world(_door_world("closed")))
    dist, _ = nearest_hits(
        np.array([1.5, 2.0]), np.array([-math.pi / 2]), g.start[g.zlo == 0], g.end[g.zlo == 0]
    )
    assert dist[0] == pytest.approx(2.0)


def _brute_force(origin, bearing, a, b):
    d = np.array([math.cos(bearing), math.sin(bearing)])
    m = np.column_stack([d, a - b])
    if abs(np.linalg.det(m)) < 1e-12:
        return math.inf
    t, s = np.linalg.solve(m, a - origin)
    return t if t > 1e-9 and 0 <= s <= 1 else math.inf


coords = st.floats(-10, 10, allow_nan=False)
segment = st.tuples(coords, coords, coords, coords)
bearing = st.floats(-math.pi, math.pi)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(segment, min_size=1, max_size=6),
    st.lists(bearing, min_size=1, max_size=8),
    coords,
    coords,
)
def test_hit_distances_match_a_per_ray_solve(segments, bearings, ox, oy):
    seg = np.array(segments, dtype=float)
    a, b = seg[:, :2], seg[:, 2:]
    origin = np.array([ox, oy])
    t = hit_distances(origin, np.array(bearings), a, b)
    for i, phi in enumerate(bearings):
        for k in range(len(seg)):
            expected = _brute_force(origin, phi, a[k], b[k])
            if math.isinf(expected):
                assert (
                    math.isinf(t[i, k])
                    or abs(np.cross(b[k] - a[k], [math.cos(phi), math.sin(phi)])) < 1e-6
                )
            else:
                assert t[i, k] == pytest.approx(expected, rel=1e-7, abs=1e-7)


def test_nearest_layers_are_sorted_nearest_hits():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-5, 5, (20, 2)), rng.uniform(-5, 5, (20, 2))
    bearings = rng.uniform(-math.pi, math.pi, 50)
    t = hit_distances(np.zeros(2), bearings, a, b)
    dist, index = nearest_layers(np.zeros(2), bearings, a, b, 3)
    np.testing.assert_allclose(dist, np.sort(t, axis=1)[:, :3])
    near, first = nearest_hits(np.zeros(2), bearings, a, b)
    np.testing.assert_allclose(near, dist[:, 0])
    assert np.array_equal(np.where(np.isfinite(near), first, -1), index[:, 0])


@settings(max_examples=80, deadline=None)
@given(
    st.lists(segment, min_size=0, max_size=12),
    st.lists(bearing, min_size=1, max_size=10),
    coords,
    coords,
    st.integers(1, 5),
)
def test_kernel_equals_the_full_matrix_sort_bit_for_bit(segments, bearings, ox, oy, layers):
    seg = np.array(segments, dtype=float).reshape(-1, 4)
    # a polyline's shared corners make exact ties: both must send them to the lower index
    if len(seg) > 1:
        seg[1:, :2] = seg[:-1, 2:]
    a, b = seg[:, :2], seg[:, 2:]
    origin, phi = np.array([ox, oy]), np.array(bearings)
    dist, index = nearest_layers(origin, phi, a, b, layers)
    ref_dist, ref_index = nearest_layers_brute(origin, phi, a, b, layers)
    assert dist.shape == ref_dist.shape == (len(bearings), layers)
    assert np.array_equal(dist, ref_dist)
    assert np.array_equal(index, ref_index)


def test_layers_must_be_a_positive_integer():
    with pytest.raises(DomainError, match="layers = 0"):
        nearest_layers(np.zeros(2), np.zeros(3), np.zeros((1, 2)), np.ones((1, 2)), 0)


def test_kernel_on_a_cluttered_world_equals_the_reference():
    world = add_clutter(load_world("office"), 0.12, 0.08, np.random.default_rng(2))
    g = compile_world(world)
    rng = np.random.default_rng(5)
    bearings = rng.uniform(-math.pi, math.pi, 400)
    for origin in rng.uniform([0, 0], [20, 10], (5, 2)):
        dist, index = nearest_layers(origin, bearings, g.start, g.end, 3)
        ref_dist, ref_index = nearest_layers_brute(origin, bearings, g.start, g.end, 3)
        assert np.array_equal(dist, ref_dist) and np.array_equal(index, ref_index)


def test_scan_of_a_square_room_from_its_centre():
    raw = box_room(furniture=[])
    raw["walls"][0]["polygon"] = [[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]
    g = compile_world(parse_world(raw))
    scan = simulate_scan(g, np.array([2.0, 2.0, 0.3]))
    world_angle = scan.angles + 0.3
    expected = 2.0 / np.maximum(np.abs(np.cos(world_angle)), np.abs(np.sin(world_angle)))
    np.testing.assert_allclose(scan.ranges, expected, rtol=1e-9)
    assert scan.angles.size == 720 and np.all(scan.valid)


def test_laser_sees_only_what_crosses_its_plane_and_within_range(box_world):
    _, g = box_world
    scan = simulate_scan(g, np.array([2.0, 2.0, 0.0]))
    ahead = np.argmin(np.abs(scan.angles))
    assert scan.ranges[ahead] == pytest.approx(2.0)  # the 1 m tall box at x = 4
    high = LaserConfig(height=1.5)  # above the box: the far wall at x = 6
    assert simulate_scan(g, np.array([2.0, 2.0, 0.0]), high).ranges[ahead] == pytest.approx(4.0)
    short = LaserConfig(max_range=1.9)
    scan = simulate_scan(g, np.array([2.0, 2.0, 0.0]), short)
    assert not scan.valid.any() and np.all(scan.ranges == 1.9)


def test_blind_zones_remove_their_beams():
    config = LaserConfig(blind_zones_deg=((-95.0, -85.0), (85.0, 95.0)))
    deg = np.degrees(laser_bearings(config))
    assert deg.size == 720 - 2 * 20
    # zones are half-open [low, high)
    assert not np.any(((deg >= -95) & (deg < -85)) | ((deg >= 85) & (deg < 95)))
    assert -85.0 in deg and 95.0 in deg


def test_laser_noise_has_the_configured_sigma(box_world):
    _, g = box_world
    pose = np.array([2.0, 2.0, 0.0])
    true = simulate_scan(g, pose).ranges
    noisy = simulate_scan(g, pose, rng=np.random.default_rng(0)).ranges
    err = noisy - true
    # 720 draws: the sample std lies within ±10 % of σ with overwhelming probability
    assert abs(err.std() / 0.005 - 1) < 0.1 and abs(err.mean()) < 0.001


def test_region_lookup_agrees_with_matplotlib_paths():
    world = load_world("office")
    rng = np.random.default_rng(5)
    pts = rng.uniform([0, 0], [50, 25], (2000, 2))
    labels = region_at(world, pts)
    expected: list[str | None] = [None] * len(pts)
    for region in world.regions:
        inside = MplPath(np.array(region.polygon)).contains_points(pts)
        for i in np.flatnonzero(inside):
            expected[i] = expected[i] or region.id
    assert labels == expected


def test_random_poses_lie_in_free_space_of_the_requested_kinds():
    world = load_world("office")
    g = compile_world(world)
    poses = random_poses(
        world, g, np.random.default_rng(2), 50, min_clearance=0.4, kinds=("corridor",)
    )
    labels = region_at(world, poses[:, :2])
    kinds = {r.id: r.kind for r in world.regions}
    assert all(kinds[label] == "corridor" for label in labels)
    a, b = g.start, g.end
    for x, y, _ in poses:
        e = b - a
        t = np.clip(np.einsum("ij,ij->i", [x, y] - a, e) / np.einsum("ij,ij->i", e, e), 0, 1)
        assert np.hypot(*(a + t[:, None] * e - [x, y]).T).min() >= 0.4
