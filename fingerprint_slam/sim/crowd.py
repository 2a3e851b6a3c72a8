"""People walking in a simulated world: moving occluders for the laser and the camera.

A person is an upright cylinder (a regular polygon of ``SIDES`` faces, so the ray caster
needs nothing new) of a stated diameter and height, in clothing colours.  A crowd is drawn
on the walkable floor (inside a region, at least a radius from every floor-standing
segment) at a density per 100 m², and walks: each person keeps a heading that wanders a
little, turns to a random new one where the way ahead is not walkable, and steps aside to
stay clear of the robot.  People are never compiled into the static world: at each step
:func:`with_people` returns the world's segments with the crowd's added.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fingerprint_slam.sim.geometry import FURNITURE, Geometry
from fingerprint_slam.sim.planning import FreeSpace

__all__ = ["CLOTHING", "SIDES", "Crowd", "is_person", "walkable", "with_people"]

#: faces of the polygon that stands for a person's cylinder
SIDES = 8
#: clothing colours (RGB in [0, 1]): dark, grey, blue, red, beige, green, white
CLOTHING = np.array([
    [0.12, 0.12, 0.14], [0.45, 0.45, 0.47], [0.15, 0.22, 0.50], [0.65, 0.12, 0.12],
    [0.76, 0.66, 0.50], [0.18, 0.42, 0.22], [0.90, 0.90, 0.88], [0.35, 0.25, 0.45],
])
#: how far (radians, per √second) a walker's heading wanders
HEADING_WANDER = 0.5


def walkable(space: FreeSpace, radius: float) -> np.ndarray:
    """(rows, cols) bool: cells where a person of ``radius`` metres may stand (inside a
    region, that far from every floor-standing segment)."""
    return (space.label >= 0) & (space.clearance >= radius)


def _cells(space: FreeSpace, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and in-grid mask of the cells holding points (K, 2)."""
    cols = np.rint((xy[:, 0] - space.x0) / space.resolution).astype(int)
    rows = np.rint((xy[:, 1] - space.y0) / space.resolution).astype(int)
    inside = (rows >= 0) & (rows < space.shape[0]) & (cols >= 0) & (cols < space.shape[1])
    return np.clip(rows, 0, space.shape[0] - 1), np.clip(cols, 0, space.shape[1] - 1), inside


def _on(mask: np.ndarray, space: FreeSpace, xy: np.ndarray) -> np.ndarray:
    rows, cols, inside = _cells(space, xy)
    return inside & mask[rows, cols]


@dataclass(frozen=True, eq=False)
class Crowd:
    """People at one instant: centres (P, 2) metres, headings (P,) radians, clothing
    colours (P, 3), on the walkable floor ``mask`` of ``space``; ``diameter`` and
    ``height`` in metres; ``visible`` (P,) those not hidden (stepped out of the robot's
    way where there was no room)."""

    space: FreeSpace
    mask: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    rgb: np.ndarray
    diameter: float
    height: float
    visible: np.ndarray

    @property
    def walkable_area(self) -> float:
        """Walkable floor in m²."""
        return float(self.mask.sum()) * self.space.resolution ** 2

    @classmethod
    def draw(cls, space: FreeSpace, density: float, diameter: float, height: float,
             rng: np.random.Generator) -> Crowd:
        """``round(density × walkable area / 100)`` people (``density`` per 100 m²)
        uniformly on the walkable floor, random headings and clothing."""
        mask = walkable(space, 0.5 * diameter + 0.05)
        rows, cols = np.nonzero(mask)
        area = float(rows.size) * space.resolution ** 2
        count = round(density * area / 100.0) if rows.size else 0
        pick = rng.integers(0, max(rows.size, 1), count)
        jitter = rng.uniform(-0.5, 0.5, (count, 2)) * space.resolution
        xy = space.xy(rows[pick], cols[pick]) + jitter if count else np.zeros((0, 2))
        heading = rng.uniform(-math.pi, math.pi, count)
        rgb = CLOTHING[rng.integers(0, len(CLOTHING), count)]
        return cls(space, mask, xy, heading, rgb, float(diameter), float(height),
                   np.ones(count, dtype=bool))

    def walk(self, dt: float, speed: float, robot_xy: np.ndarray, keep_off: float,
             rng: np.random.Generator) -> Crowd:
        """The crowd ``dt`` seconds later: each person walks ``speed`` m/s along a
        heading that wanders by N(0, HEADING_WANDER² dt); one whose next position is not
        walkable stays and turns to a random heading; one nearer than ``keep_off`` metres
        to ``robot_xy`` steps straight away from it to that distance (hidden if there is
        no walkable floor there)."""
        n = len(self.xy)
        if n == 0:
            return self
        heading = self.heading + HEADING_WANDER * math.sqrt(max(dt, 0.0)) * rng.standard_normal(n)
        ahead = self.xy + speed * dt * np.column_stack([np.cos(heading), np.sin(heading)])
        ok = _on(self.mask, self.space, ahead)
        xy = np.where(ok[:, None], ahead, self.xy)
        heading = np.where(ok, heading, rng.uniform(-math.pi, math.pi, n))
        away = xy - np.asarray(robot_xy, dtype=float)[None, :2]
        dist = np.hypot(away[:, 0], away[:, 1])
        near = dist < keep_off
        unit = away / np.maximum(dist, 1e-9)[:, None]
        pushed = np.asarray(robot_xy, dtype=float)[None, :2] + keep_off * unit
        room = _on(self.mask, self.space, pushed)
        xy = np.where((near & room)[:, None], pushed, xy)
        return replace(self, xy=xy, heading=heading, visible=~near | room)


def person_segments(xy: np.ndarray, diameter: float) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (P·SIDES, 2) of the faces of regular SIDES-gons of
    circumscribed ``diameter`` metres centred at ``xy`` (P, 2)."""
    angles = np.arange(SIDES + 1) * (2.0 * math.pi / SIDES)
    ring = 0.5 * diameter * np.column_stack([np.cos(angles), np.sin(angles)])
    pts = xy[:, None, :] + ring[None, :, :]
    return pts[:, :-1].reshape(-1, 2), pts[:, 1:].reshape(-1, 2)


def with_people(geometry: Geometry, crowd: Crowd) -> Geometry:
    """``geometry`` with the visible people of ``crowd`` added as floor-standing faces
    (kind FURNITURE: physical corners; element ``'people[k]'``)."""
    keep = np.flatnonzero(crowd.visible)
    if keep.size == 0:
        return geometry
    start, end = person_segments(crowd.xy[keep], crowd.diameter)
    m = start.shape[0]
    names = tuple(f"people[{k}]" for k in keep)
    element = len(geometry.elements) + np.repeat(np.arange(keep.size), SIDES)
    return replace(
        geometry,
        start=_frozen(np.concatenate([geometry.start, start])),
        end=_frozen(np.concatenate([geometry.end, end])),
        zlo=_frozen(np.concatenate([geometry.zlo, np.zeros(m)])),
        zhi=_frozen(np.concatenate([geometry.zhi, np.full(m, crowd.height)])),
        rgb=_frozen(np.concatenate([geometry.rgb, np.repeat(crowd.rgb[keep], SIDES, axis=0)])),
        kind=_frozen(np.concatenate([geometry.kind, np.full(m, FURNITURE, dtype=np.int8)])),
        element=_frozen(np.concatenate([geometry.element, element.astype(np.int32)])),
        elements=geometry.elements + names,
    )


def is_person(geometry: Geometry, segment: np.ndarray) -> np.ndarray:
    """(K,) bool: which segment indices (K,) (−1: none) belong to a person."""
    segment = np.asarray(segment)
    people = np.array([name.startswith("people[") for name in geometry.elements], dtype=bool)
    ok = segment >= 0
    out = np.zeros(segment.shape, dtype=bool)
    out[ok] = people[geometry.element[segment[ok]]]
    return out


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array
