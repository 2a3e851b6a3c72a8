"""A whole simulated mission: explore, build the map, localize on new paths, report.

:func:`run_mission` explores a world, maps it with loop closing, localizes globally on new
paths with kidnappings while updating the map, compares the POMDP with the stability mode
and the route-consistency localizer, and writes the report (Table 1 of paper 001 side by
side), the configuration it ran with, the map file and the pictures.  The steps are public
(:func:`mission_setup`, :func:`explore`, :func:`calibrate`, :func:`localize_drive`) so that a
notebook can replay a mission piece by piece.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from bayesprog.errors import DomainError
from fingerprint_slam.mission.compare import compare_localizers
from fingerprint_slam.mission.config import MissionConfig
from fingerprint_slam.mission.evaluation import (
    path_scores,
    revisit_episodes,
    score_loops,
    strict_error_causes,
    truth_nodes,
    truth_sets,
)
from fingerprint_slam.mission.report import write_mission
from fingerprint_slam.place.model import PlaceModel, calibrate_sharpness
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.clutter import add_clutter
from fingerprint_slam.sim.doors import changed_doors, doors_on_path, doors_opened, with_door_states
from fingerprint_slam.sim.drive import Drive, drive
from fingerprint_slam.sim.exploration import exploration_route, region_targets
from fingerprint_slam.sim.geometry import Geometry, compile_world
from fingerprint_slam.sim.planning import (
    FreeSpace,
    Planner,
    free_space_grid,
    plan_path,
    resample_path,
)
from fingerprint_slam.sim.realism import DriveSensors, RealismConfig, realism_odometry
from fingerprint_slam.sim.world import World
from fingerprint_slam.sim.world_file import load_world
from fingerprint_slam.slam.localizer import Localizer
from fingerprint_slam.slam.loop_calibration import calibrate_reference
from fingerprint_slam.slam.loops import LoopConfig, SlamResult, map_with_loops
from fingerprint_slam.slam.mapping import MappingConfig, build_map, calibrate_theta
from fingerprint_slam.slam.topomap import TopologicalMap
from fingerprint_slam.slam.update import update_map

__all__ = [
    "MissionSetup",
    "calibrate",
    "endpoint",
    "explore",
    "localize_drive",
    "mission_setup",
    "path_world",
    "run_mission",
    "start_region",
]


class MissionSetup(NamedTuple):
    """A mission's world as mapped (its doors as ``config.exploration.doors`` says, its
    clutter added) and what is derived from it: the compiled geometry, the free floor, the
    planner, each region's centre of free space (metres), the simulated sensors of the
    static world (``sense(pose, rng) -> (scan, panorama or None)``: no people, no lighting
    change), the odometry noise model (with the wheel slip of the realism settings), the
    place model (before calibration), the realism settings and ``drive_sense(stream=None,
    geometry=None)``, which draws a drive's people and lighting and returns that drive's
    ``sense`` in ``geometry`` (None: the setup's; a path's world with changed doors) from
    ``stream`` (None: the setup's own realism stream, seeded from the mission's seed apart
    from the mission's own draws, so that switching an effect on leaves the paths and the
    sensor noise as they were)."""

    world: World
    geometry: Geometry
    space: FreeSpace
    planner: Planner
    targets: dict[str, tuple[float, float]]
    sense: Callable
    odometry: Odometry
    model: PlaceModel
    realism: RealismConfig | None = None
    drive_sense: Callable | None = None


#: the streams of the seed that place the clutter, draw the people and lighting of each
#: drive and the wheel slips (apart from the mission's own draws)
CLUTTER_STREAM, DRIVE_STREAM, SLIP_STREAM = 17, 18, 19


def mission_setup(config: MissionConfig) -> MissionSetup:
    """The setup of ``config``'s world (loaded, its doors opened when the exploration maps
    with open doors, its clutter placed from the seed, compiled, rasterised), sensors,
    odometry and place model."""
    realism = config.realism
    world = load_world(config.world)
    if config.exploration.doors == "open":
        world = doors_opened(world)
    if realism.has_clutter:
        # after the doors are set: the clutter keeps the floor connected as it is mapped
        world = add_clutter(world, realism.clutter_room_density,
                            realism.clutter_corridor_density,
                            np.random.default_rng([config.seed, CLUTTER_STREAM]),
                            realism.clutter_door_clearance_m, realism.clutter_passage_m)
    geometry = compile_world(world)
    space = free_space_grid(world, geometry)
    static = replace(realism, people_density=0.0, hue_sigma_deg=0.0, saturation_sigma=0.0,
                     brightness_sigma=0.0)
    sense = DriveSensors(geometry, space, static, config.camera, np.random.default_rng(0))
    own = np.random.default_rng([config.seed, DRIVE_STREAM])

    def drive_sense(stream: np.random.Generator | None = None,
                    geometry_of_drive: Geometry | None = None) -> Callable:
        return DriveSensors(geometry if geometry_of_drive is None else geometry_of_drive,
                            space, realism, config.camera, own if stream is None else stream)

    odometry = realism_odometry(realism, stream=np.random.default_rng([config.seed,
                                                                        SLIP_STREAM]))
    return MissionSetup(world, geometry, space, Planner(space), region_targets(space), sense,
                        odometry, config.slam.place.build(), realism, drive_sense)


def _sense(setup: MissionSetup, geometry: Geometry | None = None) -> Callable:
    """A new drive's sensors (its people and lighting drawn from the setup's stream), in
    ``geometry`` (None: the setup's)."""
    if setup.drive_sense is not None:
        return setup.drive_sense(None, geometry)
    if geometry is None:
        return setup.sense
    raise DomainError("a setup without drive_sense senses in its own world only")


def start_region(world: World, targets: dict) -> str:
    """Where the exploration starts: the first corridor (else hallway, crossing, outdoor
    region, room) with free floor."""
    for kind in ("corridor", "hallway", "crossing", "outdoor", "room"):
        for region in world.regions:
            if region.kind == kind and region.id in targets:
                return region.id
    raise DomainError(f"world {world.name!r}: no region with free floor to start in")


def _progress(enabled: bool, total: int, desc: str):
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)


def explore(setup: MissionSetup, config: MissionConfig, rng: np.random.Generator,
            progress: bool = False) -> Drive:
    """The exploration drive (§6.3.1.1): depth first through the regions, every Δd metres,
    round a loop through each room when ``config.exploration.room_loops``."""
    regions = config.sizes()[3]
    rooms = {r.id for r in setup.world.regions if r.kind == "room"}
    ex = config.exploration
    _, waypoints = exploration_route(setup.space, start_region(setup.world, setup.targets),
                                     regions or None,
                                     loops=rooms if ex.room_loops else frozenset(),
                                     loop_clearance=ex.room_loop_clearance_m)
    poses = resample_path(plan_path(setup.planner, waypoints), config.slam.mapping.delta_d)
    with _progress(progress, len(poses), "exploring") as bar:
        return drive(setup.world, [poses], _sense(setup), setup.model, setup.odometry,
                     rng, bar)


def calibrate(explored: Drive, model: PlaceModel, config: MissionConfig
              ) -> tuple[float, float, float | None]:
    """θ on the first ``calibration.length_m`` metres (its real places from the region
    labels), β and loop closing's reference score on the exploration's own off-line map
    (in-sample: no test path is used), each unless the configuration fixes it (the
    reference then ``slam.loops.reference_score``, None: the place model's).

    β is fitted on the scores against the nodes' summaries alone: against the exemplars
    too, every reading would find itself among its node's views and β would run to its
    bound, while the test paths pass beside the mapping readings.  The reference is
    :func:`~fingerprint_slam.slam.loop_calibration.calibrate_reference` on the same
    scores."""
    mapping, calibration = config.slam.mapping, config.calibration
    theta = mapping.theta
    if calibration.theta:
        k = max(3, int(np.searchsorted(explored.travelled, calibration.length_m)))
        labels = [lab for lab in explored.labels[:k] if lab is not None]
        changes = sum(1 for a, b in itertools.pairwise(labels) if a != b)
        theta = calibrate_theta(explored.descriptors[:k], changes, model, mapping)
    beta, reference = model.sharpness, config.slam.loops.reference_score
    if calibration.sharpness or calibration.reference:
        offline, assignment = build_map(explored.descriptors, explored.odometry, model,
                                        replace(mapping, theta=theta))
        views = model.views(offline, 0)
        scores = np.stack([model.scores(views, d) for d in explored.descriptors])
        if calibration.sharpness:
            truth = np.array([offline.index(int(i)) for i in assignment])
            beta = calibrate_sharpness(scores, truth)
        if calibration.reference:
            reference = calibrate_reference(
                explored.descriptors, explored.odometry, explored.travelled, model, scores,
                assignment, offline.ids, calibration.reference_window_m,
                calibration.reference_apart_m)
    return float(theta), float(beta), None if reference is None else float(reference)


def localize_drive(topomap: TopologicalMap, driven: Drive, model: PlaceModel,
                   config: MissionConfig, member_xy: np.ndarray, member_node: np.ndarray
                   ) -> tuple[TopologicalMap, dict]:
    """Localization of one drive from a uniform belief, updating the map when confident;
    returns the map after it and the per-step records (most probable node, entropy, the
    node the scores alone pick, beliefs, the place model's scores, step times in ms,
    truth)."""
    slam = config.slam
    localizer = Localizer(topomap, model, slam.localizer)
    belief = localizer.uniform()
    steps = driven.steps
    rows = {"best": [], "entropy": [], "beliefs": [], "scores": [], "ms": []}
    updates = 0
    for t, descriptor in enumerate(driven.descriptors):
        t0 = time.perf_counter()
        res = localizer.step(belief, float(steps[t]) if t else None, descriptor, index=t)
        rows["ms"].append(1e3 * (time.perf_counter() - t0))
        belief = res.state
        rows["best"].append(res.best)
        rows["entropy"].append(res.entropy)
        rows["scores"].append(res.scores)
        rows["beliefs"].append(res.belief)
        updated, node = update_map(topomap, res.belief, descriptor, model, slam.update,
                                   res.scores)
        if node is not None:
            topomap, updates = updated, updates + 1
            localizer = localizer.with_map(topomap)
    out = {k: np.asarray(v) for k, v in rows.items()}
    out["ga_best"] = out["scores"].argmax(axis=1)
    xy = driven.true_poses[:, :2]
    out["places"] = truth_sets(topomap, member_xy, member_node, xy,
                               config.evaluation.truth_tolerance_m)
    out["truth"] = truth_nodes(topomap, member_xy, member_node, xy)
    out["updates"] = updates
    return topomap, out


def endpoint(space: FreeSpace, name: str, rng: np.random.Generator,
             clearance: float = 1.0) -> np.ndarray:
    """A point (x, y metres) drawn uniformly among the free cells of region ``name`` at
    least ``clearance`` metres from every floor segment (of a region narrower than that,
    among those within 10 % of its largest clearance), moved by up to half a cell."""
    k = space.labels.index(name)
    inside = space.free & (space.label == k)
    clear = np.where(inside, space.clearance, 0.0)
    rows, cols = np.nonzero(inside & (clear >= min(clearance, 0.9 * clear.max())))
    j = int(rng.integers(rows.size))
    jitter = rng.uniform(-0.5, 0.5, 2) * space.resolution
    return space.xy(rows[j : j + 1], cols[j : j + 1])[0] + jitter


def _path_between(setup: MissionSetup, rng, names: list[str], min_length: float, step: float,
                  start: str | None = None, clearance: float = 1.0):
    """A new path (true poses every ``step`` m) between two points of two regions
    (:func:`endpoint`), at least ``min_length`` metres."""
    for _ in range(200):
        a = start or str(rng.choice(names))
        b = str(rng.choice(names))
        if a == b:
            continue
        ends = [endpoint(setup.space, n, rng, clearance) for n in (a, b)]
        try:
            pts = setup.planner.path(ends[0], ends[1])
        except DomainError:
            continue
        poses = resample_path(pts, step)
        if len(poses) * step >= min_length:
            return poses
    raise DomainError(f"no path of {min_length} m found between the mapped regions")


def _test_paths(setup: MissionSetup, config: MissionConfig, rng, visited: list[str]) -> list:
    """The segments of each localization path; a kidnapped path is two segments, the
    second starting at least 8 m away."""
    n_paths, min_length, n_kidnap, _ = config.sizes()
    step = config.slam.mapping.delta_d
    clear = config.evaluation.endpoint_clearance_m
    drives = []
    for i in range(n_paths):
        first = _path_between(setup, rng, visited, min_length, step, clearance=clear)
        segments = [first]
        if i < n_kidnap:
            k = int(len(first) * rng.uniform(0.4, 0.6))
            here = first[k, :2]
            far = [n for n in visited if math.dist(setup.targets[n], here) > 8.0] or visited
            rest = _path_between(setup, rng, visited, 0.5 * min_length, step,
                                 start=str(rng.choice(far)), clearance=clear)
            segments = [first[:k], rest]
        drives.append(segments)
    return drives


def path_world(setup: MissionSetup, config: MissionConfig, segments, rng
               ) -> tuple[World, Callable, dict[str, str]]:
    """The world one localization path is driven in: ``config.doors.change_share`` of the
    doors in another state than while mapping, drawn among those the path's ``segments``
    do not pass; returns it, its sensors and the changed doors (id → state)."""
    doors = config.doors
    passed = doors_on_path(setup.world, np.concatenate([s[:, :2] for s in segments]))
    changes = changed_doors(setup.world, rng, doors.change_share, passed, doors.states)
    if not changes:
        return setup.world, _sense(setup), changes
    world = with_door_states(setup.world, changes)
    return world, _sense(setup, compile_world(world)), changes


def _validation_drive(setup: MissionSetup, config: MissionConfig, model: PlaceModel,
                      visited: list[str]) -> list[Drive]:
    """The validation path of route consistency (paper 003's validation dataset): one new
    path between mapped places, apart from the test paths, from the seed's third stream."""
    length = config.evaluation.route_validation_m
    if length is None:
        length = 2.0 * config.sizes()[1]
    if length == 0:
        return []
    rng = np.random.default_rng(config.seed + 2)
    # region to region until long enough: one pair of regions may lie closer than that
    here, legs, total = str(rng.choice(visited)), [], 0.0
    for _ in range(200):
        if total >= length:
            break
        there = str(rng.choice(visited))
        if there == here:
            continue
        try:
            pts = setup.planner.path(np.asarray(setup.targets[here]),
                                     np.asarray(setup.targets[there]))
        except DomainError:
            continue
        legs.append(pts if not legs else pts[1:])
        total += float(np.hypot(*np.diff(pts[:, :2], axis=0).T).sum())
        here = there
    if not legs:
        return []
    poses = resample_path(np.concatenate(legs), config.slam.mapping.delta_d)
    return [drive(setup.world, [poses], _sense(setup), model, setup.odometry, rng)]


def _map_exploration(setup: MissionSetup, config: MissionConfig, explored: Drive,
                     model: PlaceModel, mapping: MappingConfig, loop: LoopConfig,
                     progress: bool) -> SlamResult:
    slam = config.slam
    with _progress(progress, len(explored), "mapping") as bar:
        return map_with_loops(explored.descriptors, explored.odometry, model, mapping,
                              slam.localizer, loop, slam.update,
                              true_poses=explored.true_poses, labels=explored.labels,
                              name=setup.world.name, progress=bar)


def run_mission(config: MissionConfig, out: str | Path, *, progress: bool = True) -> dict:
    """The whole simulated mission; writes ``out``/report.md, report.json, config.toml,
    map.json and the pictures, and returns the report's JSON object.

    1. explore the world depth first (§6.3.1.1) and build the map with loop closing
       (:func:`~fingerprint_slam.slam.loops.map_with_loops`), θ calibrated on the first
       5 m and β on the exploration's own map;
    2. drive new paths between the mapped places, some with a kidnapping, and localize
       globally on each from a uniform belief, the map updated when confident;
    3. compare POMDP, stability mode and route consistency on the same drives under noise
       and occlusion, route consistency's hyperparameters fitted on a validation path
       driven after the test paths (its own random stream: the test paths do not change).

    The world carries the clutter of ``config.realism``; every drive (the exploration and
    each path) has people and lighting of its own and the odometry slips (:func:`mission_setup`).
    """
    rng = np.random.default_rng(config.seed)
    setup = mission_setup(config)
    timings: dict[str, float] = {}

    clock = time.perf_counter()
    explored = explore(setup, config, rng, progress)
    timings["explore_s"] = time.perf_counter() - clock
    theta, beta, reference = calibrate(explored, setup.model, config)
    model = setup.model.with_sharpness(beta)
    mapping = replace(config.slam.mapping, theta=theta)
    loop = replace(config.slam.loops, reference_score=reference)
    clock = time.perf_counter()
    slam = _map_exploration(setup, config, explored, model, mapping, loop, progress)
    timings["mapping_s"] = time.perf_counter() - clock
    topomap = slam.topomap.with_meta(world=setup.world.name, seed=config.seed, theta=theta,
                                     sharpness=beta, place_model=config.slam.place.model,
                                     place_options=dict(config.slam.place.options))
    loops = score_loops(slam, explored, revisit_episodes(explored.true_poses[:, :2],
                                                         explored.travelled))
    member_xy, member_node = explored.true_poses[:, :2], slam.assignment

    visited = sorted({lab for lab in explored.labels if lab in setup.targets})
    paths = _test_paths(setup, config, rng, visited)
    records, scores = [], []
    clock = time.perf_counter()
    with _progress(progress, sum(len(s) for segs in paths for s in segs), "localizing") as bar:
        for segments in paths:
            world, sense, changes = path_world(setup, config, segments, rng)
            d = drive(world, segments, sense, model, setup.odometry, rng, bar)
            topomap, rec = localize_drive(topomap, d, model, config, member_xy, member_node)
            rec["drive"] = d
            rec["doors_changed"] = changes
            records.append(rec)
            score = path_scores(rec, d.kidnapped, config.slam.localizer.confident,
                                config.evaluation.recovery_steps)
            rec["counted"] = score.pop("counted_mask")
            score["strict_errors"] = strict_error_causes(rec, topomap, member_xy, member_node,
                                                         rec["counted"], explored.travelled)
            score["doors_changed"] = changes
            scores.append(score)
    timings["localization_s"] = time.perf_counter() - clock

    parts = []
    for rec in records:
        d = rec["drive"]
        cuts = [0, *d.kidnapped, len(d)]
        parts += [d.part(a, b) for a, b in itertools.pairwise(cuts) if b - a > 10]
    validation = _validation_drive(setup, config, model, visited)
    clock = time.perf_counter()
    comparison = compare_localizers(topomap, parts, model, config.slam.localizer, mapping,
                                    member_xy, member_node,
                                    np.random.default_rng(config.seed + 1), progress,
                                    route=config.slam.route, validation=validation,
                                    fit=config.slam.route_fit, workers=config.workers())
    timings["comparison_s"] = time.perf_counter() - clock

    return write_mission(Path(out), config, setup, explored, slam, topomap, loops, records,
                         scores, comparison, theta, beta, timings, member_xy, member_node,
                         reference=reference)
