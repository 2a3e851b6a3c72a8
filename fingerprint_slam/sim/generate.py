"""Building worlds: floor plans from rectangles, the built-in worlds, seeded random worlds.

Floor plans are laid out as axis-aligned rectangles (rooms, corridors, crossings), each
with a region label; :func:`walls_from_rooms` puts a wall on every rectangle side except
where two rectangles declared connected touch.  Doors, posters and furniture are then
placed on that plan.  The built-in worlds of ``worlds/*.json`` are made by
:func:`builtin_world` and written by ``python -m fingerprint_slam.sim`` (a test
checks that the shipped files equal what the code builds):

* ``office``: a 46 × 21 m part of an office floor (about the thesis's 50 × 25 m test
  environment of Fig. 4.8): ten offices along two horizontal corridors and a vertical one,
  an X crossing, a T and an L junction, dead ends, and an east hallway reached by a door
  from the main corridor (the door between two hallways) and by two open passages.
* ``symmetric``: a 40 × 24 m ring of corridors with three parallel cross aisles and eight
  identical offices behind identical doors, symmetric under a half turn: the look-alike
  corridors of Lafuente-Arroyo et al.; only three small red fire extinguishers break the
  symmetry.
* ``campus``: 60 × 40 m of streets between six 8 m tall building blocks, no ceiling,
  enclosed by a low hedge.

:func:`random_world` draws an office floor (a corridor, offices on both sides, random
widths, door states, colours, posters and furniture) from a seed.
"""

from __future__ import annotations

import argparse
import itertools
import math
from pathlib import Path

import numpy as np

from fingerprint_slam.features.vision import letter_rgb
from fingerprint_slam.fingerprint import HUE_LETTERS
from fingerprint_slam.sim.world import BUILTIN_WORLDS, FORMAT, World
from fingerprint_slam.sim.world_file import parse_world, world_json

__all__ = ["builtin_world", "random_world", "walls_from_rooms"]

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1 in metres


def walls_from_rooms(
    rooms: dict[str, Rect], connected: set[frozenset[str]] | None = None
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Wall segments (start, end) around non-overlapping axis-aligned rectangles: every
    rectangle side is a wall, except where two rectangles in ``connected`` touch; walls
    on one line are merged into maximal segments.  Metres."""
    connected = connected or set()
    walls = []
    for axis in (0, 1):  # 0: horizontal lines y = c, 1: vertical lines x = c
        lo_key, hi_key = (1, 3) if axis == 0 else (0, 2)  # coordinate of the line
        a_key, b_key = (0, 2) if axis == 0 else (1, 3)  # extent along the line
        lines = sorted({r[lo_key] for r in rooms.values()} | {r[hi_key] for r in rooms.values()})
        for c in lines:
            after = {n: r for n, r in rooms.items() if math.isclose(r[lo_key], c)}
            before = {n: r for n, r in rooms.items() if math.isclose(r[hi_key], c)}
            touching = [*after.values(), *before.values()]
            cuts = sorted({r[a_key] for r in touching} | {r[b_key] for r in touching})
            run_start = None
            for u, v in itertools.pairwise(cuts):
                mid = 0.5 * (u + v)
                side_a = next((n for n, r in after.items() if r[a_key] < mid < r[b_key]), None)
                side_b = next((n for n, r in before.items() if r[a_key] < mid < r[b_key]), None)
                open_ = side_a and side_b and frozenset((side_a, side_b)) in connected
                wall = (side_a or side_b) and not open_
                if wall and run_start is None:
                    run_start = u
                if not wall and run_start is not None:
                    walls.append(_line(axis, c, run_start, u))
                    run_start = None
            if run_start is not None:
                walls.append(_line(axis, c, run_start, cuts[-1]))
    return walls


def _line(axis: int, c: float, u: float, v: float):
    return ((u, c), (v, c)) if axis == 0 else ((c, u), (c, v))


def _rect_polygon(r: Rect) -> list[list[float]]:
    x0, y0, x1, y1 = r
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


def _round(value):
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, list | tuple):
        return [_round(v) for v in value]
    return value


class _Plan:
    """Accumulates the elements of a world being built (plain dicts of the JSON format)."""

    def __init__(self, name: str, description: str, **top):
        self.raw = {"format": FORMAT, "name": name, "description": description, **top}
        self.raw.update(walls=[], doors=[], surfaces=[], furniture=[], regions=[])

    def rooms(self, rooms: dict[str, tuple[str, Rect]], connected=()):
        for label, (kind, rect) in rooms.items():
            self.raw["regions"].append({"id": label, "kind": kind, "polygon": _rect_polygon(rect)})
        pairs = {frozenset(p) for p in connected}
        rects = {label: rect for label, (_, rect) in rooms.items()}
        for k, (a, b) in enumerate(walls_from_rooms(rects, pairs)):
            self.raw["walls"].append({"id": f"w{k}", "polyline": [list(a), list(b)]})

    def door(self, did, centre, axis, width=0.9, state="closed", letter=None, **kw):
        """A door centred at ``centre`` on a wall along ``axis`` ('x' or 'y')."""
        (cx, cy), h = centre, 0.5 * width
        a, b = ((cx - h, cy), (cx + h, cy)) if axis == "x" else ((cx, cy - h), (cx, cy + h))
        item = {"id": did, "from": list(a), "to": list(b), "state": state, **kw}
        if letter is not None:
            item["rgb"] = list(letter_rgb(letter))
        self.raw["doors"].append(item)

    def poster(self, sid, centre, axis, side, letter, width=1.0, bottom=0.5, top=1.9, **kw):
        (cx, cy), h = centre, 0.5 * width
        a, b = ((cx - h, cy), (cx + h, cy)) if axis == "x" else ((cx, cy - h), (cx, cy + h))
        rgb = list(letter_rgb(letter, **kw))
        self.raw["surfaces"].append(
            {"id": sid, "from": list(a), "to": list(b), "side": side, "rgb": rgb,
             "bottom": bottom, "top": top}
        )  # fmt: skip

    def box(self, fid, centre, size, rgb, angle=0.0, height=0.75):
        self.raw["furniture"].append(
            {"id": fid, "center": list(centre), "size": list(size), "angle_deg": angle,
             "height": height, "rgb": list(rgb)}
        )  # fmt: skip

    def world(self) -> World:
        return parse_world(_round(self.raw))


_GREY_DESK = (0.55, 0.52, 0.48)
_PILLAR = (0.6, 0.6, 0.6)


def _office() -> World:
    plan = _Plan(
        "office",
        "Office floor after the thesis's test environment (Fig. 4.8): ten offices, corridors "
        "with an X crossing, a T and an L junction, and an east hallway behind a door.",
    )
    rooms = {
        "corridor-a-west": ("corridor", (2, 11, 19, 13)),
        "crossing-centre": ("crossing", (19, 11, 21, 13)),
        "corridor-a-east": ("corridor", (21, 11, 38, 13)),
        "corridor-b-south": ("corridor", (19, 4, 21, 11)),
        "corner-south": ("crossing", (19, 2, 21, 4)),
        "corridor-d": ("corridor", (21, 2, 38, 4)),
        "corridor-b-north": ("corridor", (19, 13, 21, 21)),
        "crossing-north": ("crossing", (19, 21, 21, 23)),
        "corridor-c-west": ("corridor", (2, 21, 19, 23)),
        "corridor-c-east": ("corridor", (21, 21, 38, 23)),
        "hall-east": ("hallway", (38, 2, 48, 23)),
        "office-1": ("room", (2, 13, 7.5, 21)),
        "office-2": ("room", (7.5, 13, 13, 21)),
        "office-3": ("room", (13, 13, 19, 21)),
        "office-4": ("room", (21, 13, 26.5, 21)),
        "office-5": ("room", (26.5, 13, 32, 21)),
        "office-6": ("room", (32, 13, 38, 21)),
        "office-7": ("room", (2, 2, 10, 11)),
        "office-8": ("room", (10, 2, 19, 11)),
        "office-9": ("room", (21, 4, 29.5, 11)),
        "office-10": ("room", (29.5, 4, 38, 11)),
    }
    connected = [
        ("corridor-a-west", "crossing-centre"), ("crossing-centre", "corridor-a-east"),
        ("crossing-centre", "corridor-b-south"), ("crossing-centre", "corridor-b-north"),
        ("corridor-b-south", "corner-south"), ("corner-south", "corridor-d"),
        ("corridor-b-north", "crossing-north"), ("crossing-north", "corridor-c-west"),
        ("crossing-north", "corridor-c-east"), ("corridor-c-east", "hall-east"),
        ("corridor-d", "hall-east"),
    ]  # fmt: skip
    plan.rooms(rooms, connected)
    # a wall across corridor-a at the hallway, holding the door between the two hallways
    plan.door("hall-door", (38, 12), "y", width=1.6, state="open", letter="K", swing="right")
    # (id, centre, state, hue letter, swing): the doors swing into their offices
    doors = [
        ("office-1", (4.5, 13), "closed", "A", "left"),
        ("office-2", (10.0, 13), "open", "E", "left"),
        ("office-3", (16.5, 13), "partly-open-left", "I", "left"),
        ("office-4", (23.5, 13), "partly-open-right", "M", "left"),
        ("office-5", (29.0, 21), "closed", "C", "right"),
        ("office-6", (35.0, 13), "none", None, "left"),
        ("office-7", (6.0, 11), "closed", "O", "right"),
        ("office-8", (14.5, 11), "open", "G", "right"),
        ("office-9", (25.0, 11), "partly-open-left", "B", "right"),
        ("office-10", (34.0, 4), "closed", "J", "left"),
    ]  # fmt: skip
    for did, centre, state, letter, swing in doors:
        plan.door(did, centre, "x", state=state, letter=letter, swing=swing)
    posters = [
        ("poster-1", (8.0, 11), "x", "left", "L"), ("poster-2", (27.0, 13), "x", "right", "F"),
        ("poster-3", (12.0, 23), "x", "right", "N"), ("poster-4", (19, 8.0), "y", "right", "C"),
        ("poster-5", (30.0, 2), "x", "left", "H"), ("poster-6", (48, 9.0), "y", "left", "P"),
        ("poster-7", (43.0, 23), "x", "right", "D"), ("poster-8", (21, 17.0), "y", "left", "K"),
    ]  # fmt: skip
    for sid, centre, axis, side, letter in posters:
        plan.poster(sid, centre, axis, side, letter)
    # office furniture: a desk, a coloured cabinet against a wall
    desks = {
        "office-1": (4.5, 18.0), "office-2": (10.0, 17.5), "office-3": (16.0, 18.0),
        "office-4": (24.0, 17.0), "office-5": (29.0, 16.5), "office-6": (35.0, 18.0),
        "office-7": (5.0, 5.0), "office-8": (14.5, 6.0), "office-9": (25.0, 7.0),
        "office-10": (33.5, 8.0),
    }  # fmt: skip
    # cabinets stand against a wall (2 cm off it), 0.5 m deep and 1.2 m wide
    cabinets = {
        "office-1": (2.27, 16.0, "E"), "office-2": (12.73, 16.5, "O"),
        "office-3": (18.73, 15.5, "C"), "office-4": (21.27, 18.0, "K"),
        "office-5": (31.73, 17.0, "A"), "office-6": (37.73, 16.0, "G"),
        "office-7": (2.27, 7.0, "I"), "office-8": (18.73, 4.0, "M"),
        "office-9": (29.23, 6.0, "E"), "office-10": (37.73, 6.5, "A"),
    }  # fmt: skip
    for label, centre in desks.items():
        plan.box(f"desk-{label}", centre, (1.6, 0.8), _GREY_DESK, angle=0.0, height=0.75)
    for label, (x, y, letter) in cabinets.items():
        plan.box(f"cabinet-{label}", (x, y), (0.5, 1.2), letter_rgb(letter), height=1.9)
    for k, (x, y) in enumerate(((41.5, 7.0), (44.5, 7.0), (41.5, 17.0), (44.5, 17.0))):
        plan.box(f"pillar-{k + 1}", (x, y), (0.5, 0.5), _PILLAR, height=2.5)
    plan.box("bench-1", (43.0, 12.0), (2.0, 0.5), letter_rgb("M", 0.5, 0.4), height=0.5)
    return plan.world()


def _symmetric() -> World:
    plan = _Plan(
        "symmetric",
        "A ring of corridors with three cross aisles and eight identical offices behind "
        "identical doors (symmetric under a half turn); three fire extinguishers differ.",
    )
    rooms = {
        "ring-south": ("corridor", (0, 0, 40, 2)),
        "ring-north": ("corridor", (0, 22, 40, 24)),
        "ring-west": ("corridor", (0, 2, 2, 22)),
        "ring-east": ("corridor", (38, 2, 40, 22)),
        "aisle-1": ("corridor", (9, 2, 11, 22)),
        "aisle-2": ("corridor", (19, 2, 21, 22)),
        "aisle-3": ("corridor", (29, 2, 31, 22)),
    }
    blocks = [(2, 9), (11, 19), (21, 29), (31, 38)]
    for b, (x0, x1) in enumerate(blocks):
        rooms[f"office-{2 * b + 1}"] = ("room", (x0, 2, x1, 12))
        rooms[f"office-{2 * b + 2}"] = ("room", (x0, 12, x1, 22))
    connected = [
        ("ring-south", n) for n in ("ring-west", "ring-east", "aisle-1", "aisle-2", "aisle-3")
    ]
    connected += [
        ("ring-north", n) for n in ("ring-west", "ring-east", "aisle-1", "aisle-2", "aisle-3")
    ]
    plan.rooms(rooms, connected)
    door_x = {0: 9, 1: 19, 2: 21, 3: 31}  # every office opens onto its aisle
    for b in range(4):
        for k, y in enumerate((7.0, 17.0)):
            did = f"office-{2 * b + k + 1}"
            swing = "left" if door_x[b] in (9, 19) else "right"  # into the office
            plan.door(did, (door_x[b], y), "y", state="closed", letter="K", swing=swing)
    for sid, centre, axis, side in (
        ("extinguisher-1", (5.0, 0), "x", "left"),
        ("extinguisher-2", (21, 14.0), "y", "left"),
        ("extinguisher-3", (40, 4.0), "y", "left"),
    ):
        plan.poster(sid, centre, axis, side, "A", width=0.3, bottom=0.3, top=0.9)
    return plan.world()


def _campus() -> World:
    plan = _Plan(
        "campus",
        "Streets between six building blocks, open sky, a hedge around.",
        ceiling_rgb=None,
        floor_rgb=[0.40, 0.40, 0.38],
    )
    raw = plan.raw
    raw["walls"].append(
        {"id": "hedge", "polygon": _rect_polygon((0, 0, 60, 40)), "height": 1.2,
         "rgb": list(letter_rgb("G", 0.45, 0.3))}
    )  # fmt: skip
    facades = ["B", None, "O", None, "I", None]
    blocks = [(6, 6, 20, 16), (26, 6, 38, 16), (44, 6, 54, 16),
              (6, 24, 20, 34), (26, 24, 38, 34), (44, 24, 54, 34)]  # fmt: skip
    for k, rect in enumerate(blocks):
        item = {"id": f"building-{k + 1}", "polygon": _rect_polygon(rect), "height": 8.0}
        if facades[k] is not None:
            item["rgb"] = list(letter_rgb(facades[k], 0.4, 0.4))
        raw["walls"].append(item)
    streets = {
        "path-south": (0, 0, 60, 6), "path-north": (0, 34, 60, 40),
        "path-west": (0, 6, 6, 34), "path-east": (54, 6, 60, 34),
        "street-centre": (6, 16, 54, 24),
        "street-1": (20, 6, 26, 16), "street-2": (20, 24, 26, 34),
        "street-3": (38, 6, 44, 16), "street-4": (38, 24, 44, 34),
    }  # fmt: skip
    for label, rect in streets.items():
        raw["regions"].append({"id": label, "kind": "outdoor", "polygon": _rect_polygon(rect)})
    entrances = [("entrance-1", (13.0, 16), "C"), ("entrance-2", (32.0, 6), "E"),
                 ("entrance-3", (49.0, 24), "M"), ("entrance-4", (13.0, 34), "K")]  # fmt: skip
    for did, centre, letter in entrances:
        plan.door(did, centre, "x", width=1.8, state="closed", letter=letter, height=2.4)
    for k, (x, y) in enumerate(((23.0, 20.0), (41.0, 20.0))):
        plan.box(f"kiosk-{k + 1}", (x, y), (1.5, 1.5), letter_rgb("A", 0.5, 0.4), height=2.2)
    return plan.world()


_BUILDERS = {"office": _office, "symmetric": _symmetric, "campus": _campus}


def builtin_world(name: str) -> World:
    """The built-in world ``name`` (one of BUILTIN_WORLDS), built by code."""
    if name not in _BUILDERS:
        raise ValueError(f"unknown built-in world {name!r}; choose from {BUILTIN_WORLDS}")
    return _BUILDERS[name]()


def random_world(seed: int, offices_per_side: int | None = None) -> World:
    """An office floor drawn from ``seed``: a corridor along x with 2–6 offices on each
    side (random widths 3.5–7 m and depths 4–7 m), one door per office with a random
    state and colour, random posters in the corridor and a desk and a cabinet per office.
    The same seed gives the same world."""
    rng = np.random.default_rng(seed)
    n = int(offices_per_side or rng.integers(2, 7))
    width = float(np.round(rng.uniform(1.8, 3.0), 2))
    letters = HUE_LETTERS
    plan = _Plan(f"random-{seed}", f"Random office floor (seed {seed}).")
    rooms: dict[str, tuple[str, Rect]] = {}
    sides = []
    for side, sign in (("south", -1), ("north", 1)):
        x = 0.0
        depth = float(np.round(rng.uniform(4.0, 7.0), 2))
        for k in range(n):
            w = float(np.round(rng.uniform(3.5, 7.0), 2))
            y0, y1 = (-depth, 0.0) if sign < 0 else (width, width + depth)
            label = f"office-{side}-{k + 1}"
            rooms[label] = ("room", (x, y0, x + w, y1))
            sides.append((label, x, w, sign, y0, y1))
            x += w
    length = max(r[1][2] for r in rooms.values())
    # pad the shorter side with a storage room so the corridor has walls all along
    for side in ("south", "north"):
        right = max(r[1][2] for k, r in rooms.items() if k.startswith(f"office-{side}"))
        if right < length - 1e-9:
            y0, y1 = rooms[f"office-{side}-1"][1][1], rooms[f"office-{side}-1"][1][3]
            rooms[f"storage-{side}"] = ("room", (right, y0, length, y1))
    rooms["corridor"] = ("corridor", (0.0, 0.0, length, width))
    plan.rooms(rooms)
    for label, x, w, sign, _y0, _y1 in sides:
        state = str(rng.choice(["closed", "open", "partly-open-left", "partly-open-right", "none"]))
        door_w = float(np.round(rng.uniform(0.8, 1.1), 2))
        cx = float(np.round(x + rng.uniform(0.3 + door_w / 2, w - 0.3 - door_w / 2), 2))
        wall_y = 0.0 if sign < 0 else width
        swing = "right" if sign < 0 else "left"  # doors open into the offices
        plan.door(f"door-{label}", (cx, wall_y), "x", width=door_w, state=state,
                  letter=str(rng.choice(list(letters))), swing=swing)  # fmt: skip
    for k in range(int(rng.integers(1, 4))):
        for _ in range(20):  # a stretch of corridor wall with no door within 1.2 m
            cx = float(np.round(rng.uniform(1.0, length - 1.0), 2))
            wall_y = float(rng.choice([0.0, width]))
            clear = all(
                abs(cx - 0.5 * (d["from"][0] + d["to"][0])) > 1.2 or d["from"][1] != wall_y
                for d in plan.raw["doors"]
            )
            if clear:
                side = "left" if wall_y == 0.0 else "right"  # the face towards the corridor
                letter = str(rng.choice(list(letters)))
                plan.poster(f"poster-{k + 1}", (cx, wall_y), "x", side, letter)
                break
    for label, x, w, _sign, y0, y1 in sides:
        cx, cy = x + 0.5 * w, 0.5 * (y0 + y1)
        plan.box(f"desk-{label}", (round(cx, 2), round(cy, 2)), (1.4, 0.7), _GREY_DESK)
        plan.box(f"cabinet-{label}", (round(x + 0.245, 3), round(cy, 2)), (0.45, 1.0),
                 letter_rgb(str(rng.choice(list(letters)))), height=1.8)  # fmt: skip
    return plan.world()


def main(argv: list[str] | None = None) -> None:
    """Write the built-in worlds into a folder (default: the package's ``worlds/``)."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "worlds")
    args = parser.parse_args(argv)
    from fingerprint_slam.io.atomic import atomic_write_text

    for name in BUILTIN_WORLDS:
        atomic_write_text(args.out / f"{name}.json", world_json(builtin_world(name)))
