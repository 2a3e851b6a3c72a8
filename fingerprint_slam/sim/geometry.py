"""A parsed :class:`~fingerprint_slam.sim.world.World` compiled into flat segment arrays.

Every visible thing of a world becomes vertical rectangles standing on 2-D segments: wall
pieces (walls cut at their doors), door leaves, lintels above doors, coloured surfaces
(5 mm in front of their wall, below the laser's noise) and the four sides of each
furniture box.  Segment ``k`` runs from ``start[k]`` to ``end[k]`` (metres, world frame),
spans heights ``zlo[k]..zhi[k]`` (metres above the floor), has colour ``rgb[k]`` and
belongs to element ``elements[element[k]]`` (e.g. ``'doors["office-2"]'``).  ``kind``
tells wall, door leaf, lintel, surface or furniture apart; ``structural`` marks the
segments whose meeting points are physical corners (walls, leaves, furniture; not
surfaces or lintels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingerprint_slam.sim.world import World, WorldFormatError, wall_edge_of

__all__ = [
    "DOOR_LEAF",
    "FURNITURE",
    "LINTEL",
    "SURFACE",
    "WALL",
    "Geometry",
    "compile_world",
    "region_at",
]

WALL, DOOR_LEAF, LINTEL, SURFACE, FURNITURE = 0, 1, 2, 3, 4
#: a surface stands this far (metres) in front of its wall: less than the laser noise
SURFACE_OFFSET = 0.005


@dataclass(frozen=True, eq=False)
class Geometry:
    """Segment arrays of a compiled world (see the module doc); N segments."""

    start: np.ndarray  # (N, 2) metres
    end: np.ndarray  # (N, 2) metres
    zlo: np.ndarray  # (N,) metres
    zhi: np.ndarray  # (N,) metres
    rgb: np.ndarray  # (N, 3) in [0, 1]
    kind: np.ndarray  # (N,) int8: WALL, DOOR_LEAF, LINTEL, SURFACE, FURNITURE
    element: np.ndarray  # (N,) index into elements
    elements: tuple[str, ...]
    ceiling_height: float
    floor_rgb: tuple[float, float, float]
    ceiling_rgb: tuple[float, float, float] | None
    sky_rgb: tuple[float, float, float]
    light_azimuth: float  # radians, world frame

    @property
    def structural(self) -> np.ndarray:
        """(N,) bool: segments whose ends and junctions are physical corners."""
        return (self.kind == WALL) | (self.kind == DOOR_LEAF) | (self.kind == FURNITURE)

    def __len__(self) -> int:
        return int(self.start.shape[0])


def compile_world(world: World) -> Geometry:
    """The segment arrays of ``world`` (pure function of the world)."""
    rows: list[tuple] = []  # (start, end, zlo, zhi, rgb, kind, element name)
    cuts: dict[tuple[int, int], list[tuple[float, float, object]]] = {}
    for door in world.doors:
        found = wall_edge_of(world.walls, door.start, door.end)
        if found is None:
            raise WorldFormatError(f'doors["{door.id}"]: door not on a wall')
        wi, ei, t0, t1 = found
        cuts.setdefault((wi, ei), []).append((t0, t1, door))

    for wi, wall in enumerate(world.walls):
        name = f'walls["{wall.id}"]'
        rgb = wall.rgb or world.wall_rgb
        height = wall.height or world.wall_height
        for ei, (a, b) in enumerate(wall.edges()):
            t = 0.0
            for t0, t1, door in sorted(cuts.get((wi, ei), []), key=lambda c: c[0]):
                if t0 > t:
                    rows.append((_lerp(a, b, t), _lerp(a, b, t0), 0.0, height, rgb, WALL, name))
                if door.height < height:
                    rows.append(
                        (_lerp(a, b, t0), _lerp(a, b, t1), door.height, height, rgb, LINTEL, name)
                    )
                t = t1
            if t < 1.0:
                rows.append((_lerp(a, b, t), b, 0.0, height, rgb, WALL, name))

    for door in world.doors:
        leaf = _door_leaf(door)
        if leaf is not None:
            rows.append((*leaf, 0.0, door.height, door.rgb, DOOR_LEAF, f'doors["{door.id}"]'))

    for surface in world.surfaces:
        a, b = np.asarray(surface.start), np.asarray(surface.end)
        u = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-u[1], u[0]]) * (1.0 if surface.side == "left" else -1.0)
        shift = SURFACE_OFFSET * normal
        rows.append(
            (tuple(a + shift), tuple(b + shift), surface.bottom, surface.top, surface.rgb,
             SURFACE, f'surfaces["{surface.id}"]')
        )  # fmt: skip

    for box in world.furniture:
        corners = box.corners()
        for k in range(4):
            rows.append(
                (corners[k], corners[(k + 1) % 4], 0.0, box.height, box.rgb, FURNITURE,
                 f'furniture["{box.id}"]')
            )  # fmt: skip

    elements = tuple(dict.fromkeys(r[6] for r in rows))
    index = {name: i for i, name in enumerate(elements)}
    heights = [w.height or world.wall_height for w in world.walls] or [world.wall_height]
    return Geometry(
        start=_freeze(np.array([r[0] for r in rows], dtype=float).reshape(-1, 2)),
        end=_freeze(np.array([r[1] for r in rows], dtype=float).reshape(-1, 2)),
        zlo=_freeze(np.array([r[2] for r in rows], dtype=float)),
        zhi=_freeze(np.array([r[3] for r in rows], dtype=float)),
        rgb=_freeze(np.array([r[4] for r in rows], dtype=float).reshape(-1, 3)),
        kind=_freeze(np.array([r[5] for r in rows], dtype=np.int8)),
        element=_freeze(np.array([index[r[6]] for r in rows], dtype=np.int32)),
        elements=elements,
        ceiling_height=max(heights),
        floor_rgb=world.floor_rgb,
        ceiling_rgb=world.ceiling_rgb,
        sky_rgb=world.sky_rgb,
        light_azimuth=math.radians(world.light_azimuth_deg),
    )


def _freeze(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _lerp(a, b, t: float) -> tuple[float, float]:
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))


def _door_leaf(door) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The leaf of a door as a segment, or None for an empty doorway."""
    if door.state == "none":
        return None
    a, b = np.asarray(door.start, dtype=float), np.asarray(door.end, dtype=float)
    if door.state == "closed":
        return tuple(a), tuple(b)
    u = (b - a) / door.width
    left = np.array([-u[1], u[0]])
    swing = left if door.swing == "left" else -left
    if door.state == "open":
        hinge_is_start = door.hinge == "from"
        angle = math.pi / 2
    else:
        # a viewer on the far side of the swing looks along `swing`; its left is rot90(swing)
        viewer_left = np.array([-swing[1], swing[0]])
        start_on_left = float((a - 0.5 * (a + b)) @ viewer_left) > 0
        hinge_is_start = start_on_left == (door.state == "partly-open-left")
        angle = math.radians(door.opening_deg)
    hinge, other = (a, b) if hinge_is_start else (b, a)
    along = (other - hinge) / door.width
    tip = hinge + door.width * (math.cos(angle) * along + math.sin(angle) * swing)
    return tuple(hinge), tuple(tip)


def region_at(world: World, points: np.ndarray) -> list[str | None]:
    """The label (region id) under each point (..., 2) in metres, None outside every
    region; the first listed region wins where regions overlap (even-odd rule)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    labels: list[str | None] = [None] * len(pts)
    open_ = np.ones(len(pts), dtype=bool)
    for region in world.regions:
        if not open_.any():
            break
        inside = _inside(np.asarray(region.polygon, dtype=float), pts[open_])
        idx = np.flatnonzero(open_)[inside]
        for i in idx:
            labels[i] = region.id
        open_[idx] = False
    return labels


def _inside(polygon: np.ndarray, pts: np.ndarray) -> np.ndarray:
    a, b = polygon[:-1], polygon[1:]
    px, py = pts[:, 0:1], pts[:, 1:2]
    crosses = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(crosses & (px < x_at), axis=1) % 2) == 1
