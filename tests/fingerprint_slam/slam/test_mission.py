"""The mission and the command line: driving glue, ground truth, reports, real logs."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from fingerprint_slam.cli import main
from fingerprint_slam.io.mapfile import load_map
from fingerprint_slam.mission import (
    Planner,
    exploration_route,
    exploration_targets,
    free_space_grid,
    odometry_readings,
    passage_points,
    perturb,
    plan_path,
    region_targets,
    resample_path,
    revisit_episodes,
    touching_regions,
)
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world import load_world, save_world
from tests.conftest import shared_path
from tests.fingerprint_slam.slam.factories import random_fingerprint

REPORT_KEYS = ("world", "seed", "nodes", "rooms_visited", "paths", "localization_success",
               "ga_only_success", "kidnappings", "kidnappings_recovered", "loop_closures",
               "loop_closures_detected", "false_merges", "mean_step_ms")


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


def test_revisits_are_returns_to_places_passed_long_before():
    x = np.concatenate([np.arange(0, 10, 0.15), np.arange(10, 0, -0.15)])
    xy = np.column_stack([x, np.zeros_like(x)])
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    episodes = revisit_episodes(xy, travelled, radius=0.5, gap=8.0)
    # on the way back, from x < 6 on (8 m after passing it): one episode
    assert len(episodes) == 1
    start, stop = episodes[0]
    assert x[start] == pytest.approx(5.9, abs=0.2) and stop == len(x)


def test_perturbations_hide_a_sector_and_add_spurious_features():
    fp = random_fingerprint(np.random.default_rng(0), 30, 30)
    rng = np.random.default_rng(1)
    occluded = perturb(fp, rng, noise=False, occlusion=0.5)
    assert 0 < len(occluded) < len(fp)
    noisy = perturb(fp, rng, noise=True, occlusion=0.0)
    assert len(noisy) == len(fp) + 3


@pytest.fixture(scope="module")
def quick_mission(tmp_path_factory):
    out = tmp_path_factory.mktemp("mission")
    world_file = out / "office.json"
    save_world(load_world("office"), world_file)  # --world takes a world-file path too
    code = main(["mission", "--world", str(world_file), "--seed", "0", "--quick",
                 "--out", str(out / "run"), "--no-progress"])
    return code, out / "run"


def test_quick_mission_writes_the_report_the_pictures_and_the_map(quick_mission):
    code, out = quick_mission
    assert code == 0
    for name in ("report.md", "report.json", "map.json", "map.png", "belief.png",
                 "entropy.png", "fingerprints.png"):
        assert (out / name).stat().st_size > 0
    report = json.loads((out / "report.json").read_text())
    assert all(key in report for key in REPORT_KEYS)
    assert report["world"] == "office" and report["paths"] == 2
    assert 0.0 <= report["localization_success"] <= 1.0
    assert 0.0 <= report["ga_only_success"] <= 1.0
    assert report["kidnappings"] == 1
    per_path = report["per_path"]
    assert report["localization_success"] == pytest.approx(
        sum(p["correct"] for p in per_path) / sum(p["counted"] for p in per_path))
    assert report["nodes"] == len(load_map(out / "map.json"))
    text = (out / "report.md").read_text()
    assert "| POMDP localization | 100% |" in text and "Kidnapping | 7/7" in text
    assert set(report["comparison"]) == {"original", "noise", "noise + 25% occlusion",
                                         "noise + 50% occlusion"}


def test_a_real_log_is_mapped_and_localized(tmp_path):
    log = shared_path("carmen/freiburg-079-corrected.log.gz")
    map_file = tmp_path / "fr079.json"
    assert main(["map", str(log), "--out", str(map_file), "--stop", "0.04",
                 "--no-progress"]) == 0
    topomap = load_map(map_file)
    assert len(topomap) >= 2 and topomap.meta["part"] == [0.0, 0.04]
    assert main(["localize", str(log), "--map", str(map_file), "--out", str(tmp_path / "loc"),
                 "--start", "0.0", "--stop", "0.04", "--no-progress"]) == 0
    report = json.loads((tmp_path / "loc" / "report.json").read_text())
    # the mapped stretch itself (other odometry noise), laser-only over the front half:
    # well above chance, though the start of the log looks alike for a while
    assert report["localization_success"] > 1.5 / len(topomap)
    assert report["readings"] > 20 and report["nodes"] == len(topomap)
