"""Driving glue of the simulator: mid-line planning, depth-first exploration, odometry."""

from __future__ import annotations

import itertools
import math

import numpy as np

from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.drive import odometry_readings
from fingerprint_slam.sim.exploration import (
    exploration_route,
    exploration_targets,
    passage_points,
    region_targets,
    touching_regions,
)
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.planning import Planner, free_space_grid, plan_path, resample_path
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world_file import load_world


def test_planned_paths_keep_clear_of_walls_and_step_every_delta_d():
    world = load_world("office")
    geometry = compile_world(world)
    space = free_space_grid(world, geometry)
    path = Planner(space).path((5.0, 12.0), (10.0, 16.0))  # corridor, then office-2
    poses = resample_path(path, 0.15)
    assert np.all(clearance(geometry, poses[:, :2], height=0.05) > 0.3)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    np.testing.assert_allclose(steps, 0.15, atol=0.02)


def test_exploration_drives_every_passage_out_and_back_depth_first():
    world = load_world("office")
    space = free_space_grid(world, compile_world(world))
    order = [name for name, _ in exploration_targets(space, "corridor-a-west")]
    assert order[0] == order[-1] == "corridor-a-west"
    moves = list(itertools.pairwise(order))
    adj = touching_regions(space)
    assert all(b in adj[a] for a, b in moves)  # one passage at a time
    passages = {frozenset(p) for p in moves}
    assert passages == {frozenset((a, b)) for a in adj for b in adj[a]}
    assert all(moves.count((a, b)) == 1 and moves.count((b, a)) == 1
               for a, b in map(tuple, passages))
    # the offices whose door is open are entered
    assert {"office-2", "office-6", "office-8"} <= set(order)


def test_exploration_crosses_a_wide_hall_again_from_passage_to_passage():
    world = load_world("office")
    space = free_space_grid(world, compile_world(world))
    names, waypoints = exploration_route(space, "corridor-a-west")
    centres, passages = region_targets(space), passage_points(space)
    assert names[0] == names[-1] == "corridor-a-west"
    hall = [k for k, name in enumerate(names) if name == "hall-east"]
    assert len(hall) == 3
    # the first arrival goes to the hall's centre, the later crossings through its passages
    assert waypoints[hall[0]] == centres["hall-east"]
    assert centres["hall-east"] not in waypoints[hall[0] + 1:]
    assert set(passages.values()) & set(waypoints[hall[0] + 1:])
    # a corridor (clearance 1 m) is always driven through its centre
    for name in ("corridor-a-west", "corridor-a-east", "corridor-d"):
        assert waypoints.count(centres[name]) == names.count(name)
    # the direct way across the hall, from corridor-d to corridor-c-east, is mapped
    planner = Planner(space)
    drive = plan_path(planner, waypoints)
    direct = planner.path(centres["corridor-d"], centres["corridor-c-east"])
    in_hall = direct[direct[:, 0] > 38.0]
    gaps = [np.hypot(*(drive - p).T).min() for p in in_hall]
    assert len(in_hall) > 50 and max(gaps) < 1.0
    # quick sizes: the first 4 regions through their centres, then home
    names, waypoints = exploration_route(space, "corridor-a-west", 4)
    assert names == ["corridor-a-west", "office-2", "corridor-a-west", "office-8",
                     "corridor-a-west", "crossing-centre", "corridor-a-west"]
    assert waypoints == [centres[name] for name in names]


def test_odometry_without_noise_reproduces_the_true_poses():
    t = np.linspace(0, 3, 40)
    poses = np.column_stack([np.cos(t), np.sin(t), t + math.pi / 2])
    odo = odometry_readings(poses, Odometry(), None)
    np.testing.assert_allclose(odo[:, :2], poses[:, :2], atol=2e-3)
