"""Local scenes for the indoor-structure and door experiments (thesis §5.5, Tables 5.1–5.3).

Each scene is a small simulator world around a robot: the seven indoor structures of
Table 5.1 (a corridor and the L, T and X crossings, made of 2-D corridor arms around a
square crossing) and the five door types of Table 5.2 (a door in the wall of a corridor).
Like the thesis's tests, the scenes come from one building: corridors 1.9–2.1 m wide, doors
0.8–1.0 m wide.  What a real placement varies is random: arm lengths (4–14 m, some beyond
the laser's 8 m); the robot's offset from the crossing centre (±0.15 m on both axes, the
15 cm the thesis's centre-of-free-space behaviour reaches, §5.4) or from the door (±0.15 m
along the corridor, ±0.05 m across it, where mid-line following keeps it); its heading
(σ = 2°); and, in a third of the scenes, a person-sized box somewhere in view.  These
placement spreads were set on a calibration seed (100), not on the reported runs.

Observations are the maximum laser range per sector (Fig. 5.8): 8 sectors of 45° centred
on ahead, ahead-left, …, for structures; for doors, the 90° zone that faces the door, in 8
slices of 11.25° ordered from the viewer's left to right.
"""

from __future__ import annotations

import math

import numpy as np

from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import LaserConfig, simulate_scan
from fingerprint_slam.sim.world_file import parse_world
from fingerprint_slam.vocabulary import DOORS

__all__ = [
    "OPEN_ARMS",
    "door_observation",
    "door_scene",
    "sector_maxima",
    "structure_observation",
    "structure_scene",
]

#: the thesis's laser (0.5°, 8 m, σ = 5 mm)
DEFAULT_LASER = LaserConfig()

#: the open arms (ahead, left, behind, right) of each indoor structure of Table 5.1
OPEN_ARMS = {
    "corridor": ("ahead", "behind"),
    "left_L": ("behind", "left"),
    "right_L": ("behind", "right"),
    "left_T": ("behind", "ahead", "left"),
    "right_T": ("behind", "ahead", "right"),
    "middle_T": ("behind", "left", "right"),
    "X": ("ahead", "left", "behind", "right"),
}


def _wall(wid: str, *points) -> dict:
    return {"id": wid, "polyline": [[round(float(x), 4), round(float(y), 4)] for x, y in points]}


def _person(rng: np.random.Generator, wid: str, radius: tuple[float, float]) -> dict | None:
    """A 0.4 m box standing somewhere around the robot, a third of the time."""
    if rng.uniform() > 1 / 3:
        return None
    r = rng.uniform(*radius)
    a = rng.uniform(-math.pi, math.pi)
    x, y = r * math.cos(a), r * math.sin(a)
    s = 0.2
    return {"id": wid, "polygon": [[x - s, y - s], [x + s, y - s], [x + s, y + s], [x - s, y + s],
                                   [x - s, y - s]]}


def structure_scene(kind: str, rng: np.random.Generator) -> tuple[dict, np.ndarray]:
    """A world (as its JSON object) holding indoor structure ``kind`` around the origin, and
    the robot's pose (x, y metres, θ radians) near the crossing centre, facing "ahead" (+x)."""
    if kind not in OPEN_ARMS:
        raise ValueError(f"unknown indoor structure {kind!r}; one of {', '.join(OPEN_ARMS)}")
    h = rng.uniform(1.9, 2.1) / 2.0
    arms = OPEN_ARMS[kind]
    corners = {"ahead": ((h, -h), (h, h)), "left": ((h, h), (-h, h)),
               "behind": ((-h, h), (-h, -h)), "right": ((-h, -h), (h, -h))}
    outward = {"ahead": (1, 0), "left": (0, 1), "behind": (-1, 0), "right": (0, -1)}
    walls = []
    for side, (a, b) in corners.items():
        if side not in arms:
            walls.append(_wall(f"{side}-end", a, b))
            continue
        length = rng.uniform(4.0, 14.0)
        ux, uy = outward[side]
        far_a = (a[0] + ux * length, a[1] + uy * length)
        far_b = (b[0] + ux * length, b[1] + uy * length)
        walls.append(_wall(f"{side}-arm", a, far_a, far_b, b))
    person = _person(rng, "person", (0.8, 3.0))
    offset = rng.uniform(-0.15, 0.15, 2)
    pose = np.array([offset[0], offset[1], rng.normal(0.0, 0.035)])
    if person is not None and not _covers(person, pose):
        walls.append(person)
    return {"name": f"structure-{kind}", "walls": walls}, pose


def door_scene(kind: str, rng: np.random.Generator) -> tuple[dict, np.ndarray, float]:
    """A corridor along x with a door of type ``kind`` in its left wall (y = +h), and a robot
    pose beside it.  Returns (world JSON object, pose, bearing in radians of the zone that
    faces the door in the robot frame: +π/2 when the robot faces +x, −π/2 when it faces −x)."""
    if kind not in DOORS:
        raise ValueError(f"unknown door type {kind!r}; one of {', '.join(DOORS)}")
    h = rng.uniform(1.9, 2.1) / 2.0
    width = rng.uniform(0.8, 1.0)
    x0 = -width / 2.0
    x1 = width / 2.0
    far = 15.0
    walls = [_wall("right-wall", (-far, -h), (far, -h))]
    if kind == "none":
        walls.append(_wall("left-wall", (-far, h), (far, h)))
    elif kind == "closed":
        # a closed leaf sits a few centimetres behind the wall plane: the "jump near the
        # frame" the thesis relies on (§5.5.4)
        r = rng.uniform(0.06, 0.12)
        walls.append(_wall("left-wall", (-far, h), (x0, h), (x0, h + r), (x1, h + r), (x1, h),
                           (far, h)))
    else:
        depth = rng.uniform(3.0, 5.0)
        a, b = rng.uniform(0.5, 2.5), rng.uniform(0.5, 2.5)
        walls.append(_wall("left-wall-a", (-far, h), (x0, h)))
        walls.append(_wall("left-wall-b", (x1, h), (far, h)))
        walls.append(_wall("room", (x0 - a, h), (x0 - a, h + depth), (x1 + b, h + depth),
                           (x1 + b, h)))
        if kind == "open":
            hinge_x, direction = (x0, 1.0) if rng.uniform() < 0.5 else (x1, -1.0)
            opening = math.pi / 2
        else:
            # "left"/"right": the hinge side for a viewer in the corridor facing the door,
            # whose left is −x
            hinge_x, direction = (x0, 1.0) if kind == "partly_open_left" else (x1, -1.0)
            opening = math.radians(rng.uniform(35.0, 55.0))
        tip = (hinge_x + direction * width * math.cos(opening), h + width * math.sin(opening))
        walls.append(_wall("leaf", (hinge_x, h), tip))
    facing_plus_x = rng.uniform() < 0.5
    heading = (0.0 if facing_plus_x else math.pi) + rng.normal(0.0, 0.035)
    pose = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.05, 0.05), heading])
    zone = math.pi / 2 if facing_plus_x else -math.pi / 2
    person = _person(rng, "person", (0.8, 4.0))
    if person is not None and not _covers(person, pose):
        # keep people in the corridor, not inside walls
        ys = [p[1] for p in person["polygon"]]
        if -h < min(ys) and max(ys) < h:
            walls.append(person)
    return {"name": f"door-{kind}", "walls": walls}, pose, zone


def _covers(box: dict, pose: np.ndarray) -> bool:
    xs = [p[0] for p in box["polygon"]]
    ys = [p[1] for p in box["polygon"]]
    return min(xs) - 0.3 < pose[0] < max(xs) + 0.3 and min(ys) - 0.3 < pose[1] < max(ys) + 0.3


def sector_maxima(
    bearings: np.ndarray, ranges: np.ndarray, starts: np.ndarray, width: float
) -> np.ndarray:
    """The maximum range (metres) in each sector [start, start + width) of robot-frame
    bearings (radians); a sector without beams reads 0."""
    rel = np.mod(bearings[None, :] - starts[:, None], 2 * math.pi)
    inside = rel < width
    return np.max(np.where(inside, ranges[None, :], 0.0), axis=1)


def _scan(world: dict, pose: np.ndarray, rng: np.random.Generator, laser: LaserConfig):
    scan = simulate_scan(compile_world(parse_world(world)), pose, laser, rng)
    return scan.angles, scan.ranges


def structure_observation(
    kind: str, rng: np.random.Generator, laser: LaserConfig = DEFAULT_LASER, n: int = 8
) -> np.ndarray:
    """O_1 … O_n of Fig. 5.8(a) for a random scene of structure ``kind``: the maximum range
    in each of n equal sectors, the first centred on the robot's heading, counter-clockwise."""
    world, pose = structure_scene(kind, rng)
    bearings, ranges = _scan(world, pose, rng, laser)
    width = 2 * math.pi / n
    starts = np.arange(n) * width - width / 2
    return sector_maxima(bearings, ranges, starts, width)


def door_observation(
    kind: str, rng: np.random.Generator, laser: LaserConfig = DEFAULT_LASER, n: int = 8
) -> np.ndarray:
    """O_1 … O_n of Fig. 5.8(b) for a random scene with door ``kind``: the zone (90°) facing
    the door, split into n slices ordered from the viewer's left to right."""
    world, pose, zone = door_scene(kind, rng)
    bearings, ranges = _scan(world, pose, rng, laser)
    width = (math.pi / 2) / n
    # facing the zone, the viewer's left is the zone's counter-clockwise end
    starts = zone + math.pi / 4 - (np.arange(n) + 1) * width
    return sector_maxima(bearings, ranges, starts, width)

