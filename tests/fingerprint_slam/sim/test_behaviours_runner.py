"""Behaviours of chapter 5, the trajectory runner and routes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.sensors import LaserScan, integrate_odometry
from fingerprint_slam.sim.behaviours import (
    CentreOfFreeSpace,
    MidlineFollowing,
    Percept,
    WallFollowing,
    WaypointFollowing,
    free_space_centre,
    kalman_predict,
    kalman_update,
)
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.routes import plan_route, region_graph
from fingerprint_slam.sim.runner import run_trajectory
from fingerprint_slam.sim.world_file import load_world, parse_world

from .conftest import box_room


def test_midline_following_converges_to_the_middle(corridor_world):
    world, g = corridor_world
    run = run_trajectory(
        world,
        MidlineFollowing(speed=0.5),
        np.array([2.0, 0.6, 0.25]),
        100,
        image_every=0,
        geometry=g,
    )
    late = run.poses[60:]
    assert np.all(np.abs(late[:, 1] - 1.0) < 0.05)
    assert np.all(np.abs(late[:, 2]) < math.radians(3))
    assert not any(s.bumped for s in run.steps)


@pytest.mark.parametrize(("side", "wall_y"), [("right", 0.0), ("left", 3.0)])
def test_wall_following_keeps_its_distance(side, wall_y):
    hall = parse_world(
        {
            "name": "wide",
            "walls": [{"id": "w", "polygon": [[0, 0], [40, 0], [40, 3], [0, 3], [0, 0]]}],
        }
    )
    run = run_trajectory(
        hall, WallFollowing(side=side, distance=0.8), np.array([2.0, 1.5, 0.1]), 120, image_every=0
    )
    late = run.poses[70:]
    assert np.all(np.abs(np.abs(late[:, 1] - wall_y) - 0.8) < 0.05)
    # the filter's estimate of e = d − d0 follows the truth
    behaviour = WallFollowing(side=side, distance=0.8)
    state = behaviour.initial_state()
    for step in run.steps[:80]:
        _, state = behaviour(Percept(step.scan, step.wheels, 0.25, 0.5, step.pose), state)
    true_e = abs(run.steps[79].pose[1] - wall_y) - 0.8
    assert state.x[0] == pytest.approx(true_e, abs=0.02)


def test_kalman_prediction_jacobian_by_finite_differences():
    x, p = np.array([0.1, 0.2]), np.diag([0.01, 0.001])
    moved, _ = kalman_predict(x, p, 0.12, 0.08, 0.5, 0.0, 0.0)
    d_rho, d_theta = 0.1, 0.08
    np.testing.assert_allclose(moved, [0.1 + d_rho * math.sin(0.2 + d_theta / 2), 0.2 + d_theta])
    h = 1e-6
    _, p_new = kalman_predict(x, p, 0.12, 0.08, 0.5, 0.0, 0.0)

    def moved_by(dv):
        return kalman_predict(x + dv, p, 0.12, 0.08, 0.5, 0.0, 0.0)[0]

    steps = (np.array([h, 0.0]), np.array([0.0, h]))
    fx = np.column_stack([(moved_by(dv) - moved_by(-dv)) / (2 * h) for dv in steps])
    np.testing.assert_allclose(p_new, fx @ p @ fx.T, atol=1e-10)


def test_kalman_update_is_the_product_of_gaussians():
    x, p = np.array([0.2, 0.0]), np.diag([0.04, 0.01])
    z, r = np.array([0.0, 0.1]), np.diag([0.04, 0.03])
    x_new, p_new = kalman_update(x, p, z, r)
    # independent axes: precision-weighted means and summed precisions
    np.testing.assert_allclose(x_new, [0.1, 0.1 * 0.01 / 0.04])
    np.testing.assert_allclose(np.diag(p_new), [0.02, 1 / (1 / 0.01 + 1 / 0.03)])


def test_free_space_centre_is_the_distance_weighted_mean():
    angles = np.array([-math.pi / 2, 0.0, math.pi / 2, math.pi - 1e-9])
    scan = LaserScan(angles, np.array([1.0, 3.0, 1.0, 1.0]), max_range=8.0)
    # points (0,-1), (3,0), (0,1), (-1,0) with weights 1, 3, 1, 1
    np.testing.assert_allclose(free_space_centre(scan), [(9 - 1) / 6, 0.0], atol=1e-9)


def test_centre_of_free_space_is_reached_and_repeatable():
    raw = box_room(furniture=[])
    raw["walls"][0]["polygon"] = [[0, 0], [5, 0], [5, 5], [0, 5], [0, 0]]
    world = parse_world(raw)
    ends = []
    for start in ((1.0, 1.2, 0.0), (3.8, 1.0, 2.0), (1.5, 4.0, -1.0)):
        run = run_trajectory(world, CentreOfFreeSpace(), np.array(start), 200, image_every=0)
        assert run.steps[-1].command.done
        ends.append(run.poses[-1, :2])
    # a square room's centre of free space is its centre; the thesis found 15 cm repeatability
    for end in ends:
        assert math.dist(end, (2.5, 2.5)) < 0.15


def test_waypoint_following_visits_the_waypoints(box_world):
    world, g = box_world
    waypoints = ((1.0, 1.0), (3.0, 3.3), (1.0, 3.0))
    run = run_trajectory(
        world,
        WaypointFollowing(waypoints),
        np.array([1.0, 2.0, 0.0]),
        300,
        image_every=0,
        geometry=g,
    )
    assert run.steps[-1].command.done
    for w in waypoints:
        assert np.hypot(*(run.poses[:, :2] - w).T).min() <= 0.3


def test_runner_is_deterministic_and_streams_are_independent(box_world):
    world, g = box_world
    behaviour = WaypointFollowing(((3.0, 3.0), (1.0, 1.0)))
    a = run_trajectory(
        world, behaviour, np.array([1.0, 2.0, 0.0]), 40, seed=4, image_every=1, geometry=g
    )
    b = run_trajectory(
        world, behaviour, np.array([1.0, 2.0, 0.0]), 40, seed=4, image_every=0, geometry=g
    )
    c = run_trajectory(
        world, behaviour, np.array([1.0, 2.0, 0.0]), 40, seed=5, image_every=0, geometry=g
    )
    assert all(s.image is not None for s in a.steps) and all(s.image is None for s in b.steps)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.wheels, b.wheels)
    for sa, sb in zip(a.steps, b.steps, strict=True):
        np.testing.assert_array_equal(sa.scan.ranges, sb.scan.ranges)
    assert not np.array_equal(a.wheels, c.wheels)
    # odometry poses are the dead reckoning of the measured wheels
    np.testing.assert_allclose(
        a.odometry_poses,
        integrate_odometry(a.poses[0], a.wheels[1:, 0], a.wheels[1:, 1], 0.5),
        atol=1e-12,
    )
    assert set(a.labels) == {"room"}


def test_runner_records_truth_and_stops_at_walls(box_world):
    world, g = box_world
    straight = WaypointFollowing(((10.0, 1.0),), clearance=0.0)  # drives into the east wall
    run = run_trajectory(
        world, straight, np.array([1.0, 1.0, 0.0]), 60, truth=True, image_every=0, geometry=g
    )
    assert any(s.bumped for s in run.steps)
    assert run.poses[:, 0].max() < 6.0 - 0.3 + 1e-9
    assert all(s.truth is not None and len(s.truth.corners) > 0 for s in run.steps)
    with pytest.raises(ValueError, match=r"closer than 0\.3 m"):
        run_trajectory(world, straight, np.array([0.1, 0.1, 0.0]), 5)


def test_routes_go_through_open_doors_only():
    world = load_world("office")
    g = compile_world(world)
    graph = region_graph(world, g)
    assert graph.has_edge("corridor-a-east", "hall-east")  # the open door between the hallways
    assert not graph.has_edge("corridor-a-west", "office-1")  # office-1's door is closed
    assert graph.has_edge("crossing-centre", "corridor-b-north")  # an open passage
    route = plan_route(world, g, (10.0, 16.0), (45.0, 15.0))
    assert route[-1] == (45.0, 15.0)
    assert any(math.dist(p, (10.0, 13.0)) < 1e-6 for p in route)  # office-2's door
    assert any(math.dist(p, (38.0, 12.0)) < 1e-6 for p in route)  # the hallway door
    run = run_trajectory(
        world,
        WaypointFollowing(tuple(route)),
        np.array([10.0, 16.0, 0.0]),
        500,
        image_every=0,
        geometry=g,
    )
    assert run.steps[-1].command.done and not any(s.bumped for s in run.steps)
    with pytest.raises(ValueError, match="no route from region 'office-1'"):
        plan_route(world, g, (4.0, 16.0), (45.0, 15.0))
