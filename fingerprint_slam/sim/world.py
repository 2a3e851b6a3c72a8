"""2-D worlds for the simulator: walls, doors, surfaces, furniture and regions.

A world is a floor plan seen from above: walls, doors, coloured surfaces on walls,
furniture boxes and labelled regions (rooms, corridors, ...).  Lengths are metres, angles
degrees in the file (radians everywhere in the code), colours RGB in [0, 1].  Heights
matter only to the panoramic camera (and to the laser, which sees what crosses its
scanning plane).

The world is a tree of frozen dataclasses (:class:`World`, :class:`Wall`,
:class:`Door`, :class:`Surface`, :class:`Furniture`, :class:`Region`) holding tuples, no
arrays; :func:`fingerprint_slam.sim.geometry.compile_world` turns it into arrays.  Its JSON
file format, with the rules a file must keep and the size bounds, is in
:mod:`fingerprint_slam.sim.world_file`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bayesprog.errors import FileFormatError

__all__ = [
    "BUILTIN_WORLDS",
    "DOOR_STATES",
    "FORMAT",
    "MAX_COORDINATE",
    "MAX_ELEMENTS",
    "MAX_POINTS",
    "MAX_WALL_EDGES",
    "REGION_KINDS",
    "Door",
    "Furniture",
    "Region",
    "Surface",
    "Wall",
    "WallEdgeIndex",
    "World",
    "WorldFormatError",
    "wall_edge_of",
]

FORMAT = "fingerprint-slam-world/1"
DOOR_STATES = ("closed", "open", "partly-open-left", "partly-open-right", "none")
REGION_KINDS = ("room", "corridor", "hallway", "crossing", "outdoor")
#: names of the worlds shipped in ``fingerprint_slam/sim/worlds/``
BUILTIN_WORLDS = ("office", "symmetric", "campus")

#: how far (metres) a door or surface end point may lie from its wall
ON_WALL_TOLERANCE = 0.01
MIN_DOOR_WIDTH = 0.3
#: bound on the magnitude of every number of a world file (metres, degrees)
MAX_COORDINATE = 1e5
#: most elements in each of walls, doors, surfaces, furniture, regions
MAX_ELEMENTS = 10_000
#: most points in one polyline or polygon
MAX_POINTS = 10_000
#: most straight wall edges in one world
MAX_WALL_EDGES = 20_000

Point = tuple[float, float]
RGB = tuple[float, float, float]


class WorldFormatError(FileFormatError):
    """A world file that breaks the format; the message names the file, the element (or the
    line, for a file that is not valid JSON) and the rule."""


@dataclass(frozen=True)
class Wall:
    """A wall: a polyline of points (metres); ``closed`` when it is a polygon (the last
    point then repeats the first).  rgb None means the world's wall colour; height None
    the world's wall height."""

    id: str
    points: tuple[Point, ...]
    closed: bool = False
    rgb: RGB | None = None
    height: float | None = None

    def edges(self) -> tuple[tuple[Point, Point], ...]:
        """The straight edges of the wall, in order."""
        return tuple(zip(self.points[:-1], self.points[1:], strict=True))


@dataclass(frozen=True)
class Door:
    """A door in a wall from ``start`` to ``end`` (metres): see the module doc for states."""

    id: str
    start: Point
    end: Point
    state: str = "closed"
    rgb: RGB = (0.55, 0.35, 0.2)
    height: float = 2.0
    swing: str = "left"
    hinge: str = "from"
    opening_deg: float = 45.0

    @property
    def width(self) -> float:
        """Width of the opening, metres."""
        return math.dist(self.start, self.end)


@dataclass(frozen=True)
class Surface:
    """A coloured panel on the ``side`` face of a wall, ``start``→``end`` (metres),
    from ``bottom`` to ``top`` metres above the floor."""

    id: str
    start: Point
    end: Point
    rgb: RGB
    side: str = "left"
    bottom: float = 0.6
    top: float = 1.8


@dataclass(frozen=True)
class Furniture:
    """A box: rectangle of ``size`` (metres) centred at ``center``, turned by ``angle_deg``."""

    id: str
    center: Point
    size: tuple[float, float]
    rgb: RGB
    angle_deg: float = 0.0
    height: float = 0.75

    def corners(self) -> tuple[Point, ...]:
        """The four corners, counter-clockwise, metres."""
        a = math.radians(self.angle_deg)
        c, s = math.cos(a), math.sin(a)
        hx, hy = 0.5 * self.size[0], 0.5 * self.size[1]
        out = []
        for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)):
            out.append((self.center[0] + c * u - s * v, self.center[1] + s * u + c * v))
        return tuple(out)


@dataclass(frozen=True)
class Region:
    """A labelled area: ``id`` is the label (e.g. "office-3"), ``kind`` one of REGION_KINDS,
    ``polygon`` closed (last point = first), metres."""

    id: str
    kind: str
    polygon: tuple[Point, ...]


@dataclass(frozen=True)
class World:
    """A parsed world (see the module doc for the meaning of each field)."""

    name: str
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...] = ()
    surfaces: tuple[Surface, ...] = ()
    furniture: tuple[Furniture, ...] = ()
    regions: tuple[Region, ...] = ()
    description: str = ""
    wall_height: float = 2.5
    wall_rgb: RGB = (0.85, 0.85, 0.82)
    floor_rgb: RGB = (0.45, 0.42, 0.40)
    ceiling_rgb: RGB | None = (0.95, 0.95, 0.95)
    sky_rgb: RGB = (0.70, 0.80, 0.95)
    light_azimuth_deg: float = 30.0

    def region(self, label: str) -> Region:
        """The region with this id."""
        for region in self.regions:
            if region.id == label:
                return region
        raise KeyError(f"world {self.name!r} has no region {label!r}")


# ------------------------------------------------- which wall edge holds a segment

def wall_edge_of(
    walls: tuple[Wall, ...], start: Point, end: Point
) -> tuple[int, int, float, float] | None:
    """(wall index, edge index, t0, t1) of the first wall edge that holds the line
    start→end within ON_WALL_TOLERANCE metres (t0 <= t1 are positions along the edge in
    [0, 1]), or None."""
    for wi, wall in enumerate(walls):
        for ei, (a, b) in enumerate(wall.edges()):
            t0, d0 = _project(a, b, start)
            t1, d1 = _project(a, b, end)
            tol = ON_WALL_TOLERANCE / math.dist(a, b)
            if max(d0, d1) <= ON_WALL_TOLERANCE and -tol <= min(t0, t1) <= max(t0, t1) <= 1 + tol:
                return wi, ei, max(0.0, min(t0, t1)), min(1.0, max(t0, t1))
    return None


class WallEdgeIndex:
    """The wall edges of a world as arrays, to find the edge holding a door or a surface
    without a Python loop over every edge; gives exactly :func:`wall_edge_of`'s answer."""

    def __init__(self, walls: tuple[Wall, ...]) -> None:
        self.walls = walls
        owners, a, b = [], [], []
        for wi, wall in enumerate(walls):
            for ei, (p, q) in enumerate(wall.edges()):
                owners.append((wi, ei))
                a.append(p)
                b.append(q)
        self.owners = owners
        self.a = np.array(a, dtype=float).reshape(-1, 2)
        self.b = np.array(b, dtype=float).reshape(-1, 2)
        self.e = self.b - self.a
        self.length2 = self.e[:, 0] * self.e[:, 0] + self.e[:, 1] * self.e[:, 1]
        self.tol = ON_WALL_TOLERANCE / np.hypot(self.e[:, 0], self.e[:, 1])

    def find(self, start: Point, end: Point) -> tuple[int, int, float, float] | None:
        """(wall index, edge index, t0, t1) of the first edge holding start→end, or None."""
        if not self.owners:
            return None
        e, length2, tol = self.e, self.length2, self.tol
        margin = 1e-9  # numpy and math round differently; the exact test decides below
        ok = np.ones(len(self.owners), dtype=bool)
        ts = []
        for p in (start, end):
            t = ((p[0] - self.a[:, 0]) * e[:, 0] + (p[1] - self.a[:, 1]) * e[:, 1]) / length2
            d = np.hypot(p[0] - (self.a[:, 0] + t * e[:, 0]), p[1] - (self.a[:, 1] + t * e[:, 1]))
            ok &= d <= ON_WALL_TOLERANCE + margin
            ts.append(t)
        low, high = np.minimum(*ts), np.maximum(*ts)
        ok &= (low >= -tol - margin) & (high <= 1 + tol + margin)
        for k in np.flatnonzero(ok):
            wi, ei = self.owners[k]
            a, b = self.walls[wi].edges()[ei]
            t0, d0 = _project(a, b, start)
            t1, d1 = _project(a, b, end)
            tol_k = ON_WALL_TOLERANCE / math.dist(a, b)
            if (max(d0, d1) <= ON_WALL_TOLERANCE
                    and -tol_k <= min(t0, t1) <= max(t0, t1) <= 1 + tol_k):
                return wi, ei, max(0.0, min(t0, t1)), min(1.0, max(t0, t1))
        return None


def _project(a: Point, b: Point, p: Point) -> tuple[float, float]:
    ex, ey = b[0] - a[0], b[1] - a[1]
    length2 = ex * ex + ey * ey
    t = ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / length2
    qx, qy = a[0] + t * ex, a[1] + t * ey
    return t, math.hypot(p[0] - qx, p[1] - qy)
