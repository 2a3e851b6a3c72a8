"""The JSON file format of simulator worlds: parsing with every rule checked, and writing.

File format (``"format": "fingerprint-slam-world/1"``), one JSON object::

    {
      "format": "fingerprint-slam-world/1",
      "name": "office",                     # required
      "description": "free text",
      "wall_height": 2.5,                   # metres, default of every wall
      "wall_rgb": [0.85, 0.85, 0.82],       # default wall colour
      "floor_rgb": [0.45, 0.42, 0.40],
      "ceiling_rgb": [0.95, 0.95, 0.95],    # null: no ceiling (outdoors), the sky is seen
      "sky_rgb": [0.70, 0.80, 0.95],
      "light_azimuth_deg": 30.0,            # direction the light comes from (world frame)
      "walls": [
        {"id": "outer", "polygon": [[0,0], [50,0], [50,25], [0,25], [0,0]]},
        {"id": "w1", "polyline": [[2,11], [19,11]], "rgb": [..], "height": 2.5}
      ],
      "doors": [
        {"id": "office-2", "from": [4,11], "to": [5,11], "state": "closed",
         "rgb": [..], "height": 2.0, "swing": "left", "hinge": "from", "opening_deg": 45}
      ],
      "surfaces": [
        {"id": "poster-1", "from": [8,11], "to": [9,11], "side": "left", "rgb": [..],
         "bottom": 0.6, "top": 1.8}
      ],
      "furniture": [
        {"id": "desk-1", "center": [3,15], "size": [1.6,0.8], "angle_deg": 0,
         "height": 0.75, "rgb": [..]}
      ],
      "regions": [
        {"id": "office-2", "kind": "room", "polygon": [[2,5], [10,5], [10,11], [2,11], [2,5]]}
      ]
    }

Rules (each broken rule raises :class:`WorldFormatError` naming the element, e.g.
``walls[3] ("w3")`` or ``doors["office-2"]``):

* every object accepts only the keys above (an unknown key is refused, with the known ones);
* a wall is a ``polyline`` (open, at least 2 points) or a ``polygon`` (closed: the last
  point repeats the first, at least 3 distinct corners); region polygons are closed too;
* a door (and a surface) lies on a wall: both of its end points on one straight edge of one
  wall, within 1 cm; doors on one edge do not overlap; a door is at least 0.3 m wide;
* door states: ``closed`` (the leaf fills the opening), ``open`` (the leaf stands at 90°
  on the ``swing`` side, hinged at ``hinge``), ``partly-open-left`` / ``partly-open-right``
  (the leaf stands at ``opening_deg``, default 45°, on the ``swing`` side; "left"/"right"
  is the hinge side for a viewer on the other side facing the door), ``none`` (an empty
  doorway).  ``swing`` is the side of the ``from`` → ``to`` line the door opens into:
  ``left`` (counter-clockwise normal) or ``right``;
* a surface is a flat coloured panel (poster, board) on the ``side`` face of its wall,
  from ``bottom`` to ``top`` metres above the floor;
* a furniture box is a rectangle of ``size`` (width along its own x, depth) rotated by
  ``angle_deg`` about ``center``, ``height`` metres tall;
* region kinds: room, corridor, hallway, crossing, outdoor; ids are unique within a kind of
  element;
* every number is finite and lies within ±:data:`MAX_COORDINATE`; each list holds at most
  :data:`MAX_ELEMENTS` elements, each polyline or polygon at most :data:`MAX_POINTS` points,
  and the walls at most :data:`MAX_WALL_EDGES` edges in all.

:func:`load_world` reads the file with the strict JSON loader of
:mod:`fingerprint_slam.io.strict_json` (UTF-8, no NaN or Infinity, no duplicate keys,
bounded nesting and integer length): every malformed file raises :class:`WorldFormatError`
naming the file and the line or element at fault.

The parsed world is a tree of frozen dataclasses (:class:`World`, :class:`Wall`,
:class:`Door`, :class:`Surface`, :class:`Furniture`, :class:`Region`) holding tuples, no
arrays; :func:`fingerprint_slam.sim.geometry.compile_world` turns it into arrays.

Length: one parser checks every rule of the format and names the element at fault; the
rules, the writer and the loader are read together.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

from bayesprog.errors import short_repr
from fingerprint_slam.io.strict_json import finite_number, load_json_file, loads_json
from fingerprint_slam.sim.world import (
    BUILTIN_WORLDS,
    DOOR_STATES,
    FORMAT,
    MAX_COORDINATE,
    MAX_ELEMENTS,
    MAX_POINTS,
    MAX_WALL_EDGES,
    MIN_DOOR_WIDTH,
    ON_WALL_TOLERANCE,
    REGION_KINDS,
    RGB,
    Door,
    Furniture,
    Point,
    Region,
    Surface,
    Wall,
    WallEdgeIndex,
    World,
    WorldFormatError,
)

__all__ = ["load_world", "parse_world", "save_world", "world_json", "world_to_dict"]


_TOP_KEYS = {
    "format",
    "name",
    "description",
    "wall_height",
    "wall_rgb",
    "floor_rgb",
    "ceiling_rgb",
    "sky_rgb",
    "light_azimuth_deg",
    "walls",
    "doors",
    "surfaces",
    "furniture",
    "regions",
}
_KEYS = {
    "walls": {"id", "polyline", "polygon", "rgb", "height"},
    "doors": {"id", "from", "to", "state", "rgb", "height", "swing", "hinge", "opening_deg"},
    "surfaces": {"id", "from", "to", "side", "rgb", "bottom", "top"},
    "furniture": {"id", "center", "size", "angle_deg", "height", "rgb"},
    "regions": {"id", "kind", "polygon"},
}


def _name(kind: str, index: int, raw: Any) -> str:
    if isinstance(raw, dict) and isinstance(raw.get("id"), str):
        return f'{kind}["{raw["id"]}"]'
    return f"{kind}[{index}]"


def _fail(where: str, problem: str) -> WorldFormatError:
    return WorldFormatError(f"{where}: {problem}", field=where)


def _check_keys(where: str, raw: Any, known: set[str], required: tuple[str, ...]) -> None:
    if not isinstance(raw, dict):
        raise _fail(where, f"must be a JSON object, got {type(raw).__name__}")
    for key in raw:
        if key not in known:
            shown = f'"{key}"' if isinstance(key, str) else short_repr(key)
            raise _fail(where, f'unknown key {shown} (known keys: {", ".join(sorted(known))})')
    for key in required:
        if key not in raw:
            raise _fail(where, f'missing key "{key}"')


def _number(where: str, key: str, value: Any, *, positive: bool = False) -> float:
    number = finite_number(value)
    if number is None:
        raise _fail(where, f'"{key}" must be a finite number, got {short_repr(value)}')
    if positive and number <= 0:
        raise _fail(where, f'"{key}" must be > 0, got {value!r}')
    if abs(number) > MAX_COORDINATE:
        raise _fail(
            where, f'"{key}" = {value!r} lies beyond ±{MAX_COORDINATE:g} (MAX_COORDINATE)'
        )
    return number


def _point(where: str, key: str, value: Any) -> Point:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise _fail(where, f'"{key}" must be a point [x, y] in metres, got {short_repr(value)}')
    return (_number(where, key, value[0]), _number(where, key, value[1]))


def _points(where: str, key: str, value: Any) -> tuple[Point, ...]:
    if not isinstance(value, list | tuple):
        raise _fail(where, f'"{key}" must be a list of points, got {short_repr(value)}')
    if len(value) > MAX_POINTS:
        raise _fail(where, f'"{key}" has {len(value)} points, above the limit of {MAX_POINTS} '
                    "(MAX_POINTS)")
    points = tuple(_point(where, f"{key}[{i}]", p) for i, p in enumerate(value))
    for i in range(len(points) - 1):
        if math.dist(points[i], points[i + 1]) < 1e-6:
            raise _fail(where, f'"{key}" has a zero-length edge between points {i} and {i + 1}')
    return points


def _polygon(where: str, key: str, value: Any) -> tuple[Point, ...]:
    points = _points(where, key, value)
    if len(points) < 2 or math.dist(points[0], points[-1]) > 1e-9:
        first = points[0] if points else None
        last = points[-1] if points else None
        raise _fail(
            where,
            f'unclosed polygon: "{key}" must end with its first point {first}, ends with {last}',
        )
    if len(set(points[:-1])) < 3:
        raise _fail(where, f'"{key}" needs at least 3 distinct corners')
    return points


def _rgb(where: str, key: str, value: Any) -> RGB:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise _fail(where, f'"{key}" must be [r, g, b] in [0, 1], got {short_repr(value)}')
    rgb = tuple(_number(where, key, c) for c in value)
    if any(c < 0 or c > 1 for c in rgb):
        raise _fail(where, f'"{key}" components must lie in [0, 1], got {short_repr(value)}')
    return rgb  # type: ignore[return-value]


def _choice(where: str, key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise _fail(where, f'"{key}" must be one of {", ".join(allowed)}, got {short_repr(value)}')
    return value


def _id(where: str, raw: dict, seen: set[str]) -> str:
    value = raw.get("id")
    if not isinstance(value, str) or not value:
        raise _fail(where, f'"id" must be a non-empty string, got {short_repr(value)}')
    if value in seen:
        raise _fail(where, f'duplicate id "{value}"')
    seen.add(value)
    return value


def _host_edge(where: str, edges: WallEdgeIndex, start: Point, end: Point, what: str):
    found = edges.find(start, end)
    if found is None:
        raise _fail(
            where,
            f"{what} not on a wall: no wall edge holds both {start} and {end} "
            f"(within {ON_WALL_TOLERANCE} m)",
        )
    return found


def parse_world(raw: Any) -> World:
    """A :class:`World` from the decoded JSON object ``raw``; raises WorldFormatError."""
    _check_keys("world", raw, _TOP_KEYS, ("name", "walls"))
    if "format" in raw and raw["format"] != FORMAT:
        raise _fail("world", f'"format" must be "{FORMAT}", got {short_repr(raw["format"])}')
    if not isinstance(raw["name"], str) or not raw["name"]:
        raise _fail("world", f'"name" must be a non-empty string, got {short_repr(raw["name"])}')
    for kind in _KEYS:
        if kind in raw and not isinstance(raw[kind], list):
            raise _fail("world", f'"{kind}" must be a list, got {type(raw[kind]).__name__}')
        if kind in raw and len(raw[kind]) > MAX_ELEMENTS:
            raise _fail("world", f'"{kind}" has {len(raw[kind])} elements, above the limit of '
                        f"{MAX_ELEMENTS} (MAX_ELEMENTS)")
    top: dict[str, Any] = {"name": raw["name"]}
    if "description" in raw:
        if not isinstance(raw["description"], str):
            raise _fail("world", '"description" must be a string')
        top["description"] = raw["description"]
    if "wall_height" in raw:
        top["wall_height"] = _number("world", "wall_height", raw["wall_height"], positive=True)
    for key in ("wall_rgb", "floor_rgb", "sky_rgb"):
        if key in raw:
            top[key] = _rgb("world", key, raw[key])
    if "ceiling_rgb" in raw:
        value = raw["ceiling_rgb"]
        top["ceiling_rgb"] = None if value is None else _rgb("world", "ceiling_rgb", value)
    if "light_azimuth_deg" in raw:
        top["light_azimuth_deg"] = _number("world", "light_azimuth_deg", raw["light_azimuth_deg"])
    wall_height = top.get("wall_height", 2.5)

    walls = []
    seen: set[str] = set()
    for i, item in enumerate(raw["walls"]):
        where = _name("walls", i, item)
        _check_keys(where, item, _KEYS["walls"], ("id",))
        wid = _id(where, item, seen)
        if ("polyline" in item) == ("polygon" in item):
            raise _fail(where, 'needs exactly one of "polyline" or "polygon"')
        if "polygon" in item:
            points, closed = _polygon(where, "polygon", item["polygon"]), True
        else:
            points, closed = _points(where, "polyline", item["polyline"]), False
            if len(points) < 2:
                raise _fail(where, '"polyline" needs at least 2 points')
        rgb = _rgb(where, "rgb", item["rgb"]) if "rgb" in item else None
        height = (
            _number(where, "height", item["height"], positive=True) if "height" in item else None
        )
        walls.append(Wall(wid, points, closed, rgb, height))
    walls_t = tuple(walls)
    edge_count = sum(len(w.points) - 1 for w in walls_t)
    if edge_count > MAX_WALL_EDGES:
        raise _fail("world", f"the walls have {edge_count} edges, above the limit of "
                    f"{MAX_WALL_EDGES} (MAX_WALL_EDGES)")
    edges = WallEdgeIndex(walls_t)

    doors: list[Door] = []
    used: dict[tuple[int, int], list[tuple[str, float, float]]] = {}
    seen = set()
    for i, item in enumerate(raw.get("doors", [])):
        where = _name("doors", i, item)
        _check_keys(where, item, _KEYS["doors"], ("id", "from", "to"))
        did = _id(where, item, seen)
        start, end = _point(where, "from", item["from"]), _point(where, "to", item["to"])
        if math.dist(start, end) < MIN_DOOR_WIDTH:
            raise _fail(
                where, f"door narrower than {MIN_DOOR_WIDTH} m: {math.dist(start, end):.3f} m"
            )
        wi, ei, t0, t1 = _host_edge(where, edges, start, end, "door")
        on_edge = used.setdefault((wi, ei), [])
        for other, ot0, ot1 in on_edge:
            if t0 < ot1 and ot0 < t1:
                raise _fail(where, f'overlaps door "{other}" on wall "{walls_t[wi].id}"')
        on_edge.append((did, t0, t1))
        kw: dict[str, Any] = {}
        if "state" in item:
            kw["state"] = _choice(where, "state", item["state"], DOOR_STATES)
        if "rgb" in item:
            kw["rgb"] = _rgb(where, "rgb", item["rgb"])
        if "height" in item:
            kw["height"] = _number(where, "height", item["height"], positive=True)
        if "swing" in item:
            kw["swing"] = _choice(where, "swing", item["swing"], ("left", "right"))
        if "hinge" in item:
            kw["hinge"] = _choice(where, "hinge", item["hinge"], ("from", "to"))
        if "opening_deg" in item:
            kw["opening_deg"] = _number(where, "opening_deg", item["opening_deg"])
            if not 0 < kw["opening_deg"] <= 180:
                raise _fail(where, f'"opening_deg" must lie in (0, 180], got {kw["opening_deg"]}')
        host_height = walls_t[wi].height or wall_height
        if kw.get("height", Door.height) > host_height:
            raise _fail(where, f"door is taller than its wall ({host_height} m)")
        doors.append(Door(did, start, end, **kw))

    surfaces = []
    seen = set()
    for i, item in enumerate(raw.get("surfaces", [])):
        where = _name("surfaces", i, item)
        _check_keys(where, item, _KEYS["surfaces"], ("id", "from", "to", "rgb"))
        sid = _id(where, item, seen)
        start, end = _point(where, "from", item["from"]), _point(where, "to", item["to"])
        if math.dist(start, end) < 0.05:
            raise _fail(where, "surface shorter than 0.05 m")
        wi = _host_edge(where, edges, start, end, "surface")[0]
        kw = {}
        if "side" in item:
            kw["side"] = _choice(where, "side", item["side"], ("left", "right"))
        for key in ("bottom", "top"):
            if key in item:
                kw[key] = _number(where, key, item[key])
        bottom, top_z = kw.get("bottom", Surface.bottom), kw.get("top", Surface.top)
        host_height = walls_t[wi].height or wall_height
        if not 0 <= bottom < top_z <= host_height:
            raise _fail(
                where,
                f"needs 0 <= bottom < top <= wall height {host_height}, got {bottom}, {top_z}",
            )
        surfaces.append(Surface(sid, start, end, _rgb(where, "rgb", item["rgb"]), **kw))

    furniture = []
    seen = set()
    for i, item in enumerate(raw.get("furniture", [])):
        where = _name("furniture", i, item)
        _check_keys(where, item, _KEYS["furniture"], ("id", "center", "size", "rgb"))
        fid = _id(where, item, seen)
        size = item["size"]
        if not isinstance(size, list | tuple) or len(size) != 2:
            raise _fail(where, f'"size" must be [width, depth] in metres, got {short_repr(size)}')
        size_t = (
            _number(where, "size", size[0], positive=True),
            _number(where, "size", size[1], positive=True),
        )
        kw = {}
        if "angle_deg" in item:
            kw["angle_deg"] = _number(where, "angle_deg", item["angle_deg"])
        if "height" in item:
            kw["height"] = _number(where, "height", item["height"], positive=True)
        furniture.append(
            Furniture(
                fid,
                _point(where, "center", item["center"]),
                size_t,
                _rgb(where, "rgb", item["rgb"]),
                **kw,
            )
        )

    regions = []
    seen = set()
    for i, item in enumerate(raw.get("regions", [])):
        where = _name("regions", i, item)
        _check_keys(where, item, _KEYS["regions"], ("id", "kind", "polygon"))
        rid = _id(where, item, seen)
        kind = _choice(where, "kind", item["kind"], REGION_KINDS)
        regions.append(Region(rid, kind, _polygon(where, "polygon", item["polygon"])))

    return World(
        walls=walls_t,
        doors=tuple(doors),
        surfaces=tuple(surfaces),
        furniture=tuple(furniture),
        regions=tuple(regions),
        **top,
    )


def _list(point_seq) -> list:
    return [list(p) for p in point_seq]


def world_to_dict(world: World) -> dict:
    """The JSON object of ``world`` (the inverse of :func:`parse_world`)."""
    walls = []
    for wall in world.walls:
        item: dict[str, Any] = {
            "id": wall.id,
            ("polygon" if wall.closed else "polyline"): _list(wall.points),
        }
        if wall.rgb is not None:
            item["rgb"] = list(wall.rgb)
        if wall.height is not None:
            item["height"] = wall.height
        walls.append(item)
    doors = [
        {
            "id": d.id,
            "from": list(d.start),
            "to": list(d.end),
            "state": d.state,
            "rgb": list(d.rgb),
            "height": d.height,
            "swing": d.swing,
            "hinge": d.hinge,
            "opening_deg": d.opening_deg,
        }
        for d in world.doors
    ]
    surfaces = [
        {
            "id": s.id,
            "from": list(s.start),
            "to": list(s.end),
            "side": s.side,
            "rgb": list(s.rgb),
            "bottom": s.bottom,
            "top": s.top,
        }
        for s in world.surfaces
    ]
    furniture = [
        {
            "id": f.id,
            "center": list(f.center),
            "size": list(f.size),
            "angle_deg": f.angle_deg,
            "height": f.height,
            "rgb": list(f.rgb),
        }
        for f in world.furniture
    ]
    regions = [{"id": r.id, "kind": r.kind, "polygon": _list(r.polygon)} for r in world.regions]
    return {
        "format": FORMAT,
        "name": world.name,
        "description": world.description,
        "wall_height": world.wall_height,
        "wall_rgb": list(world.wall_rgb),
        "floor_rgb": list(world.floor_rgb),
        "ceiling_rgb": None if world.ceiling_rgb is None else list(world.ceiling_rgb),
        "sky_rgb": list(world.sky_rgb),
        "light_azimuth_deg": world.light_azimuth_deg,
        "walls": walls,
        "doors": doors,
        "surfaces": surfaces,
        "furniture": furniture,
        "regions": regions,
    }


def load_world(source: str | Path) -> World:
    """A world from a JSON file path, or a built-in world by name (see BUILTIN_WORLDS).

    Args:
        source: a path, or the name of a built-in world.

    Returns:
        The parsed world.  A file that is not UTF-8 or not strict JSON (see
        :mod:`fingerprint_slam.io.strict_json`) or that breaks a rule of the format raises
        :class:`WorldFormatError` naming the file and the line or element; a missing file
        raises FileNotFoundError.
    """
    if isinstance(source, str) and source in BUILTIN_WORLDS:
        shipped = resources.files("fingerprint_slam.sim").joinpath("worlds", f"{source}.json")
        data = shipped.read_bytes()
        origin = f"built-in world {source!r}"
        raw = loads_json(data, origin=origin, error=WorldFormatError)
    else:
        origin = str(Path(source))
        raw = load_json_file(source, origin=origin, error=WorldFormatError)
    try:
        return parse_world(raw)
    except WorldFormatError as err:
        raise WorldFormatError(f"{origin}: {err}", source=origin, field=err.field) from None


def world_json(world: World) -> str:
    """The JSON text of ``world``: one line per top-level field and per element."""
    raw = world_to_dict(world)
    lines = ["{"]
    keys = list(raw)
    for i, key in enumerate(keys):
        comma = "," if i < len(keys) - 1 else ""
        value = raw[key]
        if isinstance(value, list) and key in _KEYS:
            if not value:
                lines.append(f'  "{key}": []{comma}')
                continue
            lines.append(f'  "{key}": [')
            items = [f"    {json.dumps(item)}" for item in value]
            lines.append(",\n".join(items))
            lines.append(f"  ]{comma}")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value)}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def save_world(world: World, path: str | Path) -> None:
    """Write ``world`` as JSON to ``path`` atomically (the old file survives a failure)."""
    from fingerprint_slam.io.atomic import atomic_write_text

    atomic_write_text(path, world_json(world))
