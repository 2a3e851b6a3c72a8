"""Small hand-made worlds whose geometry the tests can compute by hand."""

from __future__ import annotations

import pytest

from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.world_file import parse_world


def box_room(**extra) -> dict:
    """A 6 × 4 m room (corners (0,0)..(6,4)) with a 1 × 1 m box centred at (4.5, 2)."""
    raw = {
        "name": "box-room",
        "walls": [{"id": "outer", "polygon": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]}],
        "furniture": [
            {
                "id": "box",
                "center": [4.5, 2.0],
                "size": [1.0, 1.0],
                "rgb": [0.3, 0.3, 0.8],
                "height": 1.0,
            }
        ],
        "regions": [
            {"id": "room", "kind": "room", "polygon": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]}
        ],
    }
    raw.update(extra)
    return raw


def corridor(length: float = 30.0, width: float = 2.0) -> dict:
    """A straight corridor along x, from x = 0 to ``length``, y = 0 to ``width``."""
    poly = [[0, 0], [length, 0], [length, width], [0, width], [0, 0]]
    return {
        "name": "corridor",
        "walls": [{"id": "walls", "polygon": poly}],
        "regions": [{"id": "corridor", "kind": "corridor", "polygon": poly}],
    }


@pytest.fixture
def box_world():
    world = parse_world(box_room())
    return world, compile_world(world)


@pytest.fixture
def corridor_world():
    world = parse_world(corridor())
    return world, compile_world(world)
