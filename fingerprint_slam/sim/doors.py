"""Door states of a world: all open for mapping, some changed on later paths.

The thesis's robot mapped its floor with the office doors open and was then tested on
other days, when some doors had been shut or left ajar.  :func:`doors_opened` is the world
as mapped (every door with a leaf open; a doorway without a door stays one);
:func:`changed_doors` draws which doors change for one later path and
:func:`with_door_states` gives the world seen on it.  Doors are drawn among those with a
leaf that the path does not pass (:func:`doors_on_path`), so that the path planned in the
mapped world stays drivable in the changed one: a door the robot drives through is, in
that path's world, as it was while mapping.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.sim.world import DOOR_STATES, World

__all__ = ["CHANGED_STATES", "changed_doors", "doors_on_path", "doors_opened",
           "with_door_states"]

#: the states a door with a leaf can be found in on a later path
CHANGED_STATES = ("closed", "open", "partly-open-left", "partly-open-right")


def with_door_states(world: World, states: Mapping[str, str]) -> World:
    """``world`` with the doors named in ``states`` (door id → state) set to those states."""
    known = {d.id for d in world.doors}
    for did, state in states.items():
        if did not in known:
            raise DomainError(f"world {world.name!r} has no door {did!r}")
        if state not in DOOR_STATES:
            raise DomainError(f"door {did!r}: state {state!r} is not one of {DOOR_STATES}")
    return replace(world, doors=tuple(replace(d, state=states.get(d.id, d.state))
                                      for d in world.doors))


def doors_opened(world: World) -> World:
    """``world`` with every door that has a leaf open (state ``"none"``, an empty doorway,
    is kept)."""
    return with_door_states(world, {d.id: "open" for d in world.doors if d.state != "none"})


def doors_on_path(world: World, points: np.ndarray, margin: float = 0.35) -> set[str]:
    """The ids of the doors whose leaf could touch the path ``points`` ((K, ≥2) metres) or
    be passed through by it: a point within 1.5 door widths + ``margin`` (the robot's
    radius) of the doorway's centre.  A leaf hinged at one end of the doorway reaches at
    most 1.5 widths from its centre, in any state."""
    xy = np.asarray(points, dtype=float)[:, :2]
    out = set()
    for door in world.doors:
        centre = 0.5 * (np.asarray(door.start) + np.asarray(door.end))
        if np.hypot(*(xy - centre).T).min() <= 1.5 * door.width + margin:
            out.add(door.id)
    return out


def changed_doors(world: World, rng: np.random.Generator, share: float,
                  exclude: Iterable[str] = (), states: Sequence[str] = CHANGED_STATES
                  ) -> dict[str, str]:
    """The doors changed for one path and their new states (door id → state).

    ``round(share × n)`` of the ``n`` doors with a leaf (state other than ``"none"``) are
    drawn, each given a state of ``states`` other than its state in ``world``; when fewer
    than that many are outside ``exclude`` (the doors on the path), all of those change.
    """
    if not 0.0 <= share <= 1.0:
        raise DomainError(f"door change share {share!r}: must lie in [0, 1]")
    bad = [s for s in states if s not in DOOR_STATES or s == "none"]
    if bad:
        raise DomainError(f"door change states: {bad[0]!r} is not a state of a door leaf")
    leaves = [d for d in world.doors if d.state != "none"]
    wanted = math.floor(share * len(leaves) + 0.5)
    skip = set(exclude)
    free = [d for d in leaves if d.id not in skip]
    if wanted == 0 or not free:
        return {}
    picked = rng.choice(len(free), size=min(wanted, len(free)), replace=False)
    out = {}
    for k in sorted(int(i) for i in picked):
        door = free[k]
        options = [s for s in states if s != door.state]
        if options:
            out[door.id] = str(options[int(rng.integers(len(options)))])
    return out
