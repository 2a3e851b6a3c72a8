"""Door states: all open while mapping, a stated share changed on later paths."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError
from fingerprint_slam.mission.config import PlaceConfig
from fingerprint_slam.place.model import Reading
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.doors import (
    changed_doors,
    doors_on_path,
    doors_opened,
    with_door_states,
)
from fingerprint_slam.sim.exploration import exploration_route, room_loop
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.planning import Planner, free_space_grid, plan_path
from fingerprint_slam.sim.world_file import load_world


@pytest.fixture(scope="module")
def opened():
    return doors_opened(load_world("office"))


def test_mapping_opens_every_door_with_a_leaf_and_keeps_empty_doorways(opened):
    built = {d.id: d.state for d in load_world("office").doors}
    now = {d.id: d.state for d in opened.doors}
    assert built["office-1"] == "closed" and now["office-1"] == "open"
    assert built["office-6"] == now["office-6"] == "none"
    assert {s for k, s in now.items() if built[k] != "none"} == {"open"}


def test_a_changed_door_changes_the_scan_and_the_fingerprint_at_that_door(opened):
    model = PlaceConfig().build()
    pose = np.array([4.5, 12.0, np.pi / 2])  # in corridor-a-west, 1 m before office-1's door

    def seen(world, seed):
        geometry = compile_world(world)
        rng = np.random.default_rng(seed)
        scan = simulate_scan(geometry, pose, rng=rng)
        image = render_panorama(geometry, pose, rng=rng)
        return scan, model.describe(model.start(), Reading(scan, image, pose))[1]

    scan_open, fp_open = seen(opened, 1)
    _, fp_again = seen(opened, 2)
    for state in ("closed", "partly-open-left"):
        scan, fp = seen(with_door_states(opened, {"office-1": state}), 3)
        ahead = np.abs(np.angle(np.exp(1j * (scan.angles - 0.0)))) < 0.2  # towards the door
        # through the open door the beams reach the room's far wall, 8 m off; a leaf
        # stops them within 2 m
        assert np.median(scan_open.ranges[ahead]) > 5.0
        assert np.median(scan.ranges[ahead]) < 2.0
        assert (model.dissimilarity(fp, [fp_open])
                > model.dissimilarity(fp_again, [fp_open]) + 0.3)


def test_the_share_of_changed_doors_is_the_setting_and_spares_the_path(opened):
    leaves = [d.id for d in opened.doors if d.state != "none"]
    rng = np.random.default_rng(0)
    for share in (0.0, 0.2, 0.5, 1.0):
        for _ in range(20):
            changes = changed_doors(opened, rng, share)
            assert len(changes) == round(share * len(leaves))
            assert all(state != "open" and state != "none" for state in changes.values())
    # a path through office-2's door: office-2 never changes, the share is kept
    space = free_space_grid(opened, compile_world(opened))
    path = Planner(space).path((5.0, 12.0), (10.0, 17.0))
    passed = doors_on_path(opened, path)
    assert "office-2" in passed and "office-10" not in passed
    for _ in range(50):
        changes = changed_doors(opened, rng, 0.2, passed)
        assert len(changes) == 2 and not set(changes) & passed
    with pytest.raises(DomainError, match="share"):
        changed_doors(opened, rng, 1.5)
    with pytest.raises(DomainError, match="no door"):
        with_door_states(opened, {"office-99": "open"})


def test_rooms_are_mapped_round_a_loop_through_their_free_floor(opened):
    space = free_space_grid(opened, compile_world(opened))
    planner = Planner(space)
    rooms = sorted(r.id for r in opened.regions if r.kind == "room")
    for room in rooms:
        ring = room_loop(space, room)
        assert len(ring) >= 3, room
        cells = np.array([space.cell(p) for p in ring])
        assert np.all(space.clearance[cells[:, 0], cells[:, 1]] >= 1.2 - 1e-9)

    def farthest(loops):
        _, waypoints = exploration_route(space, "corridor-a-west", loops=loops)
        tree = cKDTree(plan_path(planner, waypoints))
        out = []
        for room in rooms:
            k = space.labels.index(room)
            rows, cols = np.nonzero(space.free & (space.label == k) & (space.clearance >= 1.0))
            out.append(tree.query(space.xy(rows, cols))[0].max())
        return np.array(out)

    # every open floor of every room within 2 m of the drive, against up to 7 m when the
    # robot drives to the centre and back only
    with_loops, centres = farthest(set(rooms)), farthest(frozenset())
    assert with_loops.max() < 2.0 and centres.max() > 2.5
