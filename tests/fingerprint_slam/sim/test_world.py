"""World file format: parsing, validation errors naming the element, built-in worlds."""

from __future__ import annotations

import copy
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import BayesProgError
from fingerprint_slam.sim.generate import builtin_world, random_world
from fingerprint_slam.sim.world import BUILTIN_WORLDS, WallEdgeIndex, WorldFormatError, wall_edge_of
from fingerprint_slam.sim.world_file import load_world, parse_world, save_world, world_to_dict


def _room() -> dict:
    return {
        "name": "room",
        "walls": [
            {"id": "outer", "polygon": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]},
            {"id": "partition", "polyline": [[3, 0], [3, 2.5]], "rgb": [0.5, 0.5, 0.5]},
        ],
        "doors": [{"id": "front", "from": [1, 0], "to": [2, 0], "state": "closed"}],
        "surfaces": [
            {"id": "poster", "from": [4, 4], "to": [5, 4], "side": "right", "rgb": [0.8, 0.2, 0.2]}
        ],
        "furniture": [
            {"id": "desk", "center": [4.5, 2], "size": [1.2, 0.6], "rgb": [0.5, 0.4, 0.3]}
        ],
        "regions": [
            {"id": "lab", "kind": "room", "polygon": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]}
        ],
    }


def test_parse_valid_world_keeps_every_element():
    world = parse_world(_room())
    assert [w.id for w in world.walls] == ["outer", "partition"]
    assert world.walls[0].closed and not world.walls[1].closed
    assert world.doors[0].width == pytest.approx(1.0)
    assert world.surfaces[0].side == "right"
    assert world.furniture[0].size == (1.2, 0.6)
    assert world.region("lab").kind == "room"


def test_round_trip_through_json_is_identity(tmp_path):
    world = parse_world(_room())
    path = tmp_path / "room.json"
    save_world(world, path)
    assert load_world(path) == world
    assert parse_world(json.loads(json.dumps(world_to_dict(world)))) == world


@pytest.mark.parametrize(
    ("mutate", "where", "problem"),
    [
        (lambda r: r["walls"][0]["polygon"].pop(), 'walls["outer"]', "unclosed polygon"),
        (lambda r: r["regions"][0]["polygon"].pop(), 'regions["lab"]', "unclosed polygon"),
        (
            lambda r: r["doors"][0].update({"from": [1, 1], "to": [2, 1]}),
            'doors["front"]',
            "door not on a wall",
        ),
        (
            lambda r: r["doors"][0].update({"colour": [1, 0, 0]}),
            'doors["front"]',
            'unknown key "colour"',
        ),
        (lambda r: r.update({"gravity": 9.8}), "world", 'unknown key "gravity"'),
        (
            lambda r: r["walls"][1].update({"hieght": 2}),
            'walls["partition"]',
            'unknown key "hieght"',
        ),
        (
            lambda r: r["doors"][0].update({"state": "ajar"}),
            'doors["front"]',
            '"state" must be one of',
        ),
        (
            lambda r: r["surfaces"][0].update({"from": [4, 3], "to": [5, 3]}),
            'surfaces["poster"]',
            "surface not on a wall",
        ),
        (lambda r: r["furniture"][0].update({"size": [0, 1]}), 'furniture["desk"]', "must be > 0"),
        (
            lambda r: r["walls"].append({"id": "outer", "polyline": [[0, 1], [1, 1]]}),
            'walls["outer"]',
            "duplicate id",
        ),
        (
            lambda r: r["walls"][1].update({"rgb": [1.2, 0, 0]}),
            'walls["partition"]',
            "must lie in [0, 1]",
        ),
        (
            lambda r: r["walls"][1].update({"polyline": [[3, 0], [3, 0]]}),
            'walls["partition"]',
            "zero-length edge",
        ),
        (
            lambda r: r["doors"].append({"id": "twin", "from": [1.5, 0], "to": [2.5, 0]}),
            'doors["twin"]',
            'overlaps door "front"',
        ),
        (
            lambda r: r["regions"][0].update({"kind": "garden"}),
            'regions["lab"]',
            '"kind" must be one of',
        ),
        (
            lambda r: r["walls"][1].pop("polyline"),
            'walls["partition"]',
            'exactly one of "polyline" or "polygon"',
        ),
        (lambda r: r.pop("name"), "world", 'missing key "name"'),
    ],
)
def test_invalid_world_names_the_element_and_the_problem(mutate, where, problem):
    raw = copy.deepcopy(_room())
    mutate(raw)
    with pytest.raises(WorldFormatError) as err:
        parse_world(raw)
    message = str(err.value)
    assert message.startswith(where + ":"), message
    assert problem in message, message


def test_elements_without_id_are_named_by_index():
    raw = _room()
    raw["walls"].append({"polyline": [[0, 1], [1, 1]]})
    with pytest.raises(WorldFormatError, match=r"^walls\[2\]: missing key \"id\""):
        parse_world(raw)


def test_load_reports_invalid_json_with_its_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "name": "x",\n  "walls": [,]\n}\n')
    with pytest.raises(WorldFormatError, match=r"broken.json: invalid JSON at line 3"):
        load_world(path)


def test_load_prefixes_the_file_to_format_errors(tmp_path):
    raw = _room()
    raw["doors"][0]["state"] = "ajar"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(raw))
    with pytest.raises(WorldFormatError, match=r'bad.json: doors\["front"\]'):
        load_world(path)


def test_failed_save_keeps_the_previous_file(tmp_path):
    path = tmp_path / "room.json"
    save_world(parse_world(_room()), path)
    before = path.read_text()
    with pytest.raises(AttributeError):
        save_world("not a world", path)  # type: ignore[arg-type]
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["room.json"]


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_shipped_world_files_equal_what_the_generator_builds(name):
    assert load_world(name) == builtin_world(name)


def test_office_world_matches_the_thesis_environment():
    world = load_world("office")
    offices = [r for r in world.regions if r.kind == "room"]
    assert len(offices) == 10
    xs = [p[0] for w in world.walls for p in w.points]
    ys = [p[1] for w in world.walls for p in w.points]
    assert 40 <= max(xs) - min(xs) <= 50 and 20 <= max(ys) - min(ys) <= 25
    assert {d.state for d in world.doors} == {
        "closed",
        "open",
        "partly-open-left",
        "partly-open-right",
        "none",
    }
    hall_door = next(d for d in world.doors if d.id == "hall-door")
    assert hall_door.start[0] == hall_door.end[0] == 38  # across the corridor, at the hallway
    kinds = {r.kind for r in world.regions}
    assert {"corridor", "crossing", "hallway", "room"} <= kinds


def test_symmetric_world_is_symmetric_under_a_half_turn_except_its_beacons():
    world = load_world("symmetric")

    def turned(p):
        return (round(40 - p[0], 6), round(24 - p[1], 6))

    walls = {frozenset(map(tuple, e)) for w in world.walls for e in w.edges()}
    assert {frozenset(map(turned, e)) for e in walls} == walls
    doors = {frozenset((d.start, d.end)) for d in world.doors}
    assert {frozenset((turned(d.start), turned(d.end))) for d in world.doors} == doors
    assert len({d.rgb for d in world.doors}) == 1
    beacons = {frozenset((s.start, s.end)) for s in world.surfaces}
    assert not beacons & {frozenset((turned(s.start), turned(s.end))) for s in world.surfaces}


def test_campus_is_outdoors():
    world = load_world("campus")
    assert world.ceiling_rgb is None
    assert {r.kind for r in world.regions} == {"outdoor"}


def test_random_world_is_deterministic_and_valid():
    a, b = random_world(7), random_world(7)
    assert a == b
    assert random_world(8) != a
    assert parse_world(world_to_dict(a)) == a
    assert sum(r.kind == "room" for r in a.regions) >= 4


# --- hardening (issue 15): strict JSON, overflow, bounds, the edge index ------------------


def _load_error(tmp_path, data: bytes, name: str = "w.json") -> str:
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(WorldFormatError) as err:
        load_world(path)
    assert isinstance(err.value, BayesProgError) and str(path) in str(err.value)
    return str(err.value)


def test_non_utf8_bytes_are_a_world_format_error_with_the_line(tmp_path):
    data = json.dumps(_room(), indent=1).replace('"room"', '"r\\u00e9"', 1).encode()
    data = data.replace(b"r\\u00e9", b"r\xe9", 1)
    message = _load_error(tmp_path, data)
    assert "not UTF-8 text at line 2, column" in message


def test_deep_nesting_and_5000_digit_integers_are_refused(tmp_path):
    assert "nested deeper than 100 levels" in _load_error(tmp_path, b"[" * 100_000)
    text = json.dumps(_room()).replace('"polygon": [[0, 0]', '"polygon": [[' + "9" * 5000, 1)
    assert "integer of 5000 digits" in _load_error(tmp_path, text.encode(), "d.json")


def test_10_to_the_400_is_refused_not_an_overflow_error():
    raw = _room()
    raw["furniture"][0]["center"] = [10**400, 2]
    with pytest.raises(WorldFormatError, match=r'"center" must be a finite number, got '
                                               r"<integer of about 401 digits>"):
        parse_world(raw)
    raw["furniture"][0]["center"] = [1e308, 2]
    with pytest.raises(WorldFormatError, match=r'"center" = 1e\+308 lies beyond ±100000'):
        parse_world(raw)


def test_element_counts_are_bounded(monkeypatch):
    from fingerprint_slam.sim import world_file as world_module

    monkeypatch.setattr(world_module, "MAX_ELEMENTS", 1)
    with pytest.raises(WorldFormatError, match=r'"walls" has 2 elements, above the limit of 1'):
        parse_world(_room())
    monkeypatch.setattr(world_module, "MAX_ELEMENTS", 10)
    monkeypatch.setattr(world_module, "MAX_WALL_EDGES", 4)
    with pytest.raises(WorldFormatError, match=r"the walls have 5 edges, above the limit of 4"):
        parse_world(_room())
    monkeypatch.setattr(world_module, "MAX_POINTS", 4)
    with pytest.raises(WorldFormatError, match=r'"polygon" has 5 points, above the limit of 4'):
        parse_world(_room())


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(st.floats(-0.05, 1.05), st.floats(-0.02, 0.02)), min_size=2,
             max_size=2),
    st.sampled_from(BUILTIN_WORLDS),
    st.integers(0, 1000),
)
def test_the_edge_index_finds_what_wall_edge_of_finds(ends, name, pick):
    world = load_world(name)
    edges = [(a, b) for wall in world.walls for a, b in wall.edges()]
    a, b = edges[pick % len(edges)]
    # two points near the chosen edge: along it by t, off it by d metres
    length = math.dist(a, b)
    ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
    start, end = (
        (a[0] + t * (b[0] - a[0]) - d * uy, a[1] + t * (b[1] - a[1]) + d * ux) for t, d in ends
    )
    assert WallEdgeIndex(world.walls).find(start, end) == wall_edge_of(world.walls, start, end)
