"""Exploration of a simulated world: where to drive, in which order (thesis §6.3.1.1).

:func:`exploration_targets` orders the regions depth first from the start with
backtracking (every room whose door is open entered at its centre of free space, §5.4;
every passage driven, so that the rings of corridors are closed); :func:`exploration_route`
turns it into waypoints, crossing a wide hall again from passage to passage rather than
through its centre.
"""

from __future__ import annotations

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.sim.planning import FreeSpace

__all__ = ["exploration_route", "exploration_targets", "passage_points", "region_targets",
           "room_loop", "touching_regions"]


def region_targets(space: FreeSpace) -> dict[str, tuple[float, float]]:
    """For every region with free floor, its centre of free space: the free cell of the
    region with the largest clearance, nearest to the region's centroid among near-ties
    (metres)."""
    out = {}
    for k, name in enumerate(space.labels):
        rows, cols = np.nonzero(space.free & (space.label == k))
        if rows.size == 0:
            continue
        pts = space.xy(rows, cols)
        clear = space.clearance[rows, cols]
        centre = pts.mean(axis=0)
        near_best = clear >= clear.max() - 0.25
        d = np.hypot(*(pts - centre).T)
        j = int(np.flatnonzero(near_best)[np.argmin(d[near_best])])
        out[name] = (float(pts[j, 0]), float(pts[j, 1]))
    return out


def passage_points(space: FreeSpace) -> dict[frozenset[str], tuple[float, float]]:
    """The middle of the passage between every two regions that touch through free floor:
    the mean of the points on the boundary between their 4-neighbour free cells (metres)."""
    points: dict[frozenset[str], list[np.ndarray]] = {}
    lab = np.where(space.free, space.label, -1)
    for a, b, (di, dj) in ((lab[:, :-1], lab[:, 1:], (0, 1)), (lab[:-1, :], lab[1:, :], (1, 0))):
        ok = (a >= 0) & (b >= 0) & (a != b)
        rows, cols = np.nonzero(ok)
        mid = space.xy(rows + di / 2, cols + dj / 2)
        for i, j, xy in zip(a[ok].tolist(), b[ok].tolist(), mid, strict=True):
            points.setdefault(frozenset((space.labels[i], space.labels[j])), []).append(xy)
    return {key: tuple(float(v) for v in np.mean(xy, axis=0)) for key, xy in points.items()}


def touching_regions(space: FreeSpace) -> dict[str, set[str]]:
    """Which regions touch through free floor (4-neighbour cells of different regions)."""
    adj: dict[str, set[str]] = {}
    for a, b in passage_points(space):
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    return adj


def exploration_targets(space: FreeSpace, start: str) -> list[tuple[str, tuple[float, float]]]:
    """The regions to drive to, in order, from region ``start``: depth first with
    backtracking (§6.3.1.1), every passage between two touching regions driven once out
    and once back, nearest neighbour first (by name among equally near ones: the symmetric
    world has such ties); each with its centre of free space (metres).

    A passage into a region already visited (a corridor that closes a ring) is driven into
    and backed out of: the robot closes the loop and backtracks, as the thesis's
    depth-first exploration does.  A region appears once per arrival.
    """
    targets = region_targets(space)
    adj = touching_regions(space)
    if start not in targets:
        raise DomainError(f"region {start!r} has no free floor to start from")
    order = [start]
    seen, driven = {start}, set()

    def visit(name: str) -> None:
        here = np.asarray(targets[name])
        nxt = sorted((n for n in adj.get(name, ()) if n in targets),
                     key=lambda n: (float(np.hypot(*(np.asarray(targets[n]) - here))), n))
        for n in nxt:
            passage = frozenset((name, n))
            if passage in driven:
                continue
            driven.add(passage)
            order.append(n)
            if n not in seen:
                seen.add(n)
                visit(n)
            order.append(name)

    visit(start)
    return [(name, targets[name]) for name in order]


def room_loop(space: FreeSpace, name: str, inner: float = 1.2, spread: float = 1.5,
              entry: tuple[float, float] | None = None) -> list[tuple[float, float]]:
    """A loop through the free floor of region ``name``, to map a large room all over
    rather than at its centre only: one point per quadrant around the region's centre of
    free space (:func:`region_targets`), the free cell farthest from that centre among
    those at least ``inner`` metres from every floor segment, in turn around the centre
    starting from the one nearest to ``entry`` (x, y metres; None: the first by angle).
    Metres; empty when no such point lies ``spread`` metres or more from the centre (a
    small room, mapped from its centre)."""
    k = space.labels.index(name)
    rows, cols = np.nonzero(space.free & (space.label == k) & (space.clearance >= inner))
    if rows.size == 0:
        return []
    centre = np.asarray(region_targets(space)[name])
    rel = space.xy(rows, cols) - centre
    dist = np.hypot(*rel.T)
    points = []
    for quadrant in range(4):
        angle = np.arctan2(rel[:, 1], rel[:, 0])
        mask = (np.floor((angle + np.pi) / (np.pi / 2)).astype(int) % 4) == quadrant
        if mask.any() and dist[mask].max() >= spread:
            j = int(np.flatnonzero(mask)[np.argmax(dist[mask])])
            points.append(centre + rel[j])
    if not points:
        return []
    if entry is not None:
        first = int(np.argmin([np.hypot(*(p - np.asarray(entry))) for p in points]))
        points = points[first:] + points[:first]
    return [(float(p[0]), float(p[1])) for p in points]


def exploration_route(space: FreeSpace, start: str, regions: int | None = None,
                      wide: float = 2.0, loops: frozenset[str] | set[str] = frozenset(),
                      loop_clearance: float = 1.2) -> tuple[list[str], list[tuple[float, float]]]:
    """The exploration drive: the regions of :func:`exploration_targets` from ``start``
    (up to the first arrival in the ``regions + 1``-th distinct one, None: all) and the
    waypoints (metres) through them, back to the start at the end.

    A region of ``loops`` (the mission's rooms) is driven, on its first arrival, to its
    centre, round the :func:`room_loop` of its free floor and back to its centre, so that
    a large room is mapped all over (several nodes) and later paths to any part of it pass
    near a mapping reading; ``loop_clearance`` is the loop's ``inner`` clearance (metres).

    A region is driven to its centre of free space, except a wide one (its clearance
    reaches ``wide`` metres: a hall, not a corridor) crossed again from one neighbour to
    another: that crossing goes from passage to passage (:func:`passage_points`), the
    direct way later paths take.  Through its centre only, the office's 10 m wide east hall
    left a path along its west side 1.5–2.8 m from every mapping reading.
    """
    order = exploration_targets(space, start)
    if regions is not None:
        distinct = list(dict.fromkeys(name for name, _ in order))
        if len(distinct) > regions:
            order = order[: next(k for k, (name, _) in enumerate(order)
                                 if name == distinct[regions])]
    names = [name for name, _ in order]
    clearance = {name: float(space.clearance[space.free & (space.label == k)].max(initial=0.0))
                 for k, name in enumerate(space.labels)}
    passages = passage_points(space)
    waypoints: list[tuple[float, float]] = []
    for k, (name, centre) in enumerate(order):
        before, after = names[k - 1] if k else None, names[k + 1] if k + 1 < len(names) else None
        if (name in names[:k] and after is not None and before != after
                and clearance[name] >= wide):
            waypoints += [passages[frozenset((before, name))], passages[frozenset((name, after))]]
        else:
            waypoints.append(centre)
            if name in loops and name not in names[:k]:
                entry = waypoints[-2] if len(waypoints) > 1 else None
                ring = room_loop(space, name, loop_clearance, entry=entry)
                waypoints += [*ring, centre] if ring else []
    # the robot comes back to where it started: the exploration ends by closing a loop
    if names[-1] != names[0]:
        names.append(names[0])
        waypoints.append(order[0][1])
    return names, waypoints
