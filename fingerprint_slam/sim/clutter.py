"""Furniture and clutter for a simulated world, placed from a seed without blocking the way.

:func:`add_clutter` returns the world with tables, shelves, cabinets, bins and plants added
to its furniture (boxes with heights and colours, so the laser and the camera both see
them): in every room ``room_density`` items per m² of floor, along the walls of corridors,
hallways and crossings ``corridor_density`` shallow items per metre of wall.  An item

* stands against a wall (its back on a wall, never across an opening between regions) or,
  for tables, free in a room with ``FREE_CLEARANCE`` metres around it;
* keeps ``door_clearance`` metres from every door's centre and leaves ``passage`` metres of
  free floor in front of it;
* overlaps no other furniture.

Last, the free floor of the cluttered world must connect the same regions as the bare
world's (the free-space planner still finds every path it found); the clutter of a region
that breaks this is taken out again.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
from scipy import ndimage

from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.planning import free_space_grid
from fingerprint_slam.sim.raycast import nearest_hits
from fingerprint_slam.sim.world import Furniture, Region, World

__all__ = ["CORRIDOR_ITEMS", "FREE_CLEARANCE", "ROOM_ITEMS", "add_clutter", "connected_regions"]

#: (name, width m, depth m, height m, placement, colours): the items of a room
ROOM_ITEMS = (
    ("table", (1.0, 1.6), (0.6, 0.8), 0.72, "free",
     ((0.55, 0.40, 0.25), (0.75, 0.62, 0.45), (0.92, 0.92, 0.90), (0.35, 0.35, 0.37))),
    ("shelf", (0.8, 1.2), (0.3, 0.4), 1.8, "wall",
     ((0.60, 0.45, 0.30), (0.80, 0.80, 0.78), (0.20, 0.30, 0.55), (0.30, 0.30, 0.30))),
    ("cabinet", (0.5, 0.9), (0.45, 0.6), 1.0, "wall",
     ((0.55, 0.55, 0.58), (0.82, 0.78, 0.68), (0.70, 0.20, 0.18))),
    ("bin", (0.3, 0.4), (0.3, 0.4), 0.6, "wall",
     ((0.10, 0.10, 0.10), (0.15, 0.30, 0.65), (0.20, 0.55, 0.25), (0.85, 0.75, 0.15))),
    ("plant", (0.4, 0.5), (0.4, 0.5), 1.3, "wall",
     ((0.18, 0.50, 0.20), (0.30, 0.60, 0.15))),
)
#: the shallow items that stand along corridor walls
CORRIDOR_ITEMS = tuple(item for item in ROOM_ITEMS if item[0] in ("shelf", "bin", "plant"))
#: free floor (metres) a free-standing table keeps around it
FREE_CLEARANCE = 0.9
#: a point is on a wall when a floor segment lies this close (metres)
ON_WALL = 0.06
#: items between other items keep this gap (metres)
GAP = 0.1
TRIES = 60


def _poly_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    px, py = pts[:, 0:1], pts[:, 1:2]
    crosses = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(crosses & (px < x_at), axis=1) % 2) == 1


def _distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M,) distance (metres) from points (M, 2) to the nearest of segments a→b (N, 2)."""
    if a.shape[0] == 0:
        return np.full(pts.shape[0], np.inf)
    e = b - a
    d = pts[:, None, :] - a[None]
    t = np.clip(np.einsum("mnk,nk->mn", d, e) / np.maximum(np.einsum("nk,nk->n", e, e), 1e-12),
                0.0, 1.0)
    nearest = a[None] + t[..., None] * e[None]
    return np.hypot(*(pts[:, None, :] - nearest).transpose(2, 0, 1)).min(axis=1)


def _wall_samples(poly: np.ndarray, a: np.ndarray, b: np.ndarray, spacing: float = 0.2):
    """Points every ``spacing`` m along the polygon's edges that lie on a floor segment,
    with the inward unit normal and the edge direction there."""
    sign = 1.0 if _poly_area(poly) > 0 else -1.0  # counter-clockwise: inward is the left
    pts, normals, dirs = [], [], []
    for p, q in itertools.pairwise(poly):
        length = float(np.hypot(*(q - p)))
        if length < 1e-9:
            continue
        u = (q - p) / length
        t = np.arange(0.5 * spacing, length, spacing)
        pts.append(p + t[:, None] * u)
        normals.append(np.repeat([sign * np.array([-u[1], u[0]])], t.size, axis=0))
        dirs.append(np.repeat([u], t.size, axis=0))
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    pts, normals, dirs = (np.concatenate(x) for x in (pts, normals, dirs))
    on = _distance(pts, a, b) <= ON_WALL
    return pts[on], normals[on], dirs[on]


def _box_segments(box: Furniture) -> tuple[np.ndarray, np.ndarray]:
    c = np.asarray(box.corners())
    return c, np.roll(c, -1, axis=0)


def _place_region(region: Region, items: tuple, count: int, a: np.ndarray, b: np.ndarray,
                  doors: np.ndarray, boxes: list[Furniture], door_clearance: float,
                  passage: float, rng: np.random.Generator) -> list[Furniture]:
    """Up to ``count`` items in ``region`` (see the module doc); ``a``, ``b`` the floor
    segments so far (grown by every item placed), ``boxes`` the furniture so far."""
    poly = np.asarray(region.polygon, dtype=float)
    wall_pts, normals, dirs = _wall_samples(poly, a, b)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    placed: list[Furniture] = []
    for _ in range(count):
        for _try in range(TRIES):
            name, widths, depths, height, where, colours = items[rng.integers(len(items))]
            w, d = rng.uniform(*widths), rng.uniform(*depths)
            rgb = np.clip(np.asarray(colours[rng.integers(len(colours))])
                          + rng.uniform(-0.04, 0.04, 3), 0.0, 1.0)
            if where == "wall":
                if wall_pts.shape[0] == 0:
                    continue
                k = rng.integers(wall_pts.shape[0])
                centre = wall_pts[k] + normals[k] * (0.5 * d + 0.02)
                # the box's local +y (its front) along the inward normal: its back on the wall
                angle = math.atan2(-normals[k][0], normals[k][1])
            else:
                centre = rng.uniform(lo, hi)
                angle = math.atan2(*dirs[rng.integers(len(dirs))][::-1]) if len(dirs) else 0.0
                angle += 0.5 * math.pi * rng.integers(2)
            box = Furniture(f"{name}-{region.id}-{len(placed) + 1}", tuple(map(float, centre)),
                            (float(w), float(d)), tuple(map(float, rgb)), math.degrees(angle),
                            float(height))
            if _fits(box, where, poly, a, b, doors, boxes + placed, door_clearance, passage):
                placed.append(box)
                sa, sb = _box_segments(box)
                a, b = np.concatenate([a, sa]), np.concatenate([b, sb])
                break
    return placed


def _fits(box: Furniture, where: str, poly: np.ndarray, a: np.ndarray, b: np.ndarray,
          doors: np.ndarray, others: list[Furniture], door_clearance: float,
          passage: float) -> bool:
    corners = np.asarray(box.corners())
    centre = np.asarray(box.center)
    radius = 0.5 * math.hypot(*box.size)
    shrunk = centre + (corners - centre) * 0.98
    if not _inside(poly, shrunk).all():
        return False
    if doors.size and np.hypot(*(doors - centre).T).min() < door_clearance + radius:
        return False
    for other in others:
        if math.dist(other.center, box.center) < radius + 0.5 * math.hypot(*other.size) + GAP:
            return False
    if where == "free":
        outline = np.concatenate([corners, 0.5 * (corners + np.roll(corners, -1, axis=0))])
        return bool(_distance(outline, a, b).min() >= FREE_CLEARANCE)
    # against a wall: both back corners on a wall, the front clear of every segment
    back = corners[:2]
    if _distance(back, a, b).max() > ON_WALL + 0.03:
        return False
    if _distance(corners[2:], a, b).min() < 0.5 * GAP:
        return False
    front = 0.5 * (corners[2] + corners[3])
    normal = front - 0.5 * (corners[0] + corners[1])
    bearing = math.atan2(normal[1], normal[0])
    dist, _ = nearest_hits(front, np.array([bearing]), a, b)
    return bool(dist[0] >= passage)


def connected_regions(world: World) -> list[frozenset[str]]:
    """The regions (with free floor) joined by each connected piece of ``world``'s free
    floor (the planner's 8-neighbour grid)."""
    space = free_space_grid(world, compile_world(world))
    pieces, n = ndimage.label(space.free, structure=np.ones((3, 3), dtype=int))
    out = []
    for k in range(1, n + 1):
        labels = np.unique(space.label[pieces == k])
        out.append(frozenset(space.labels[i] for i in labels if i >= 0))
    return out


def _joined(bare: list[frozenset[str]], cluttered: list[frozenset[str]]) -> set[str]:
    """Regions the bare world joins that the cluttered world no longer joins (or loses)."""
    broken: set[str] = set()
    for piece in bare:
        if not any(piece <= other for other in cluttered):
            best = max(cluttered, key=lambda other: len(piece & other), default=frozenset())
            broken |= piece - best
    return broken


def add_clutter(world: World, room_density: float, corridor_density: float,
                rng: np.random.Generator, door_clearance: float = 1.0,
                passage: float = 1.2) -> World:
    """``world`` with clutter added to its furniture (module doc); ``room_density`` items
    per m² of room, ``corridor_density`` per metre of corridor, hallway or crossing wall.
    The expected count of a region is met in mean (its fraction drawn); an item that does
    not fit after ``TRIES`` draws is left out."""
    if room_density <= 0 and corridor_density <= 0:
        return world
    geometry = compile_world(world)
    floor = geometry.zlo <= 0.05
    a, b = geometry.start[floor], geometry.end[floor]
    doors = np.array([[0.5 * (d.start[0] + d.end[0]), 0.5 * (d.start[1] + d.end[1])]
                      for d in world.doors]).reshape(-1, 2)
    boxes = list(world.furniture)
    by_region: dict[str, list[Furniture]] = {}
    for region in world.regions:
        poly = np.asarray(region.polygon, dtype=float)
        if region.kind == "room":
            expected, items = room_density * abs(_poly_area(poly)), ROOM_ITEMS
        elif region.kind in ("corridor", "hallway", "crossing"):
            wall_length = 0.2 * _wall_samples(poly, a, b)[0].shape[0]
            expected, items = corridor_density * wall_length, CORRIDOR_ITEMS
        else:
            continue
        count = int(expected) + int(rng.random() < expected - int(expected))
        placed = _place_region(region, items, count, a, b, doors, boxes, door_clearance,
                               passage, rng)
        for box in placed:
            sa, sb = _box_segments(box)
            a, b = np.concatenate([a, sa]), np.concatenate([b, sb])
        boxes += placed
        by_region[region.id] = placed
    bare = connected_regions(world)
    for _ in range(len(by_region) + 1):
        extra = tuple(box for placed in by_region.values() for box in placed)
        cluttered = replace(world, furniture=world.furniture + extra)
        broken = _joined(bare, connected_regions(cluttered))
        if not broken:
            return cluttered
        drop = [name for name in by_region if name in broken and by_region[name]]
        if not drop:  # a region broken by a neighbour's clutter: take out every item
            by_region = {}
            continue
        for name in drop:
            by_region[name] = []
    return world
