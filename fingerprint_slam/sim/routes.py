"""Routes through a world: the graph of its regions and passages, and waypoints along it.

Two regions are linked where a door that is not closed joins them (through the door's
centre) or where they share a stretch of boundary free of walls (through its middle).
:func:`plan_route` gives waypoints (metres) from one point to another: the passages on
the shortest chain of regions, each approached and left along the normal of its
boundary so that the robot goes through door openings straight.
"""

from __future__ import annotations

import itertools
import math

import networkx as nx
import numpy as np

from fingerprint_slam.sim.geometry import Geometry, region_at
from fingerprint_slam.sim.world import World

__all__ = ["plan_route", "region_graph"]


def _centroid(polygon) -> tuple[float, float]:
    pts = np.asarray(polygon[:-1], dtype=float)
    return float(pts[:, 0].mean()), float(pts[:, 1].mean())


def _on_segments(geometry: Geometry, point: np.ndarray, tol: float = 1e-3) -> bool:
    a, b = geometry.start, geometry.end
    e = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, e) / np.einsum("ij,ij->i", e, e), 0, 1)
    d = np.hypot(*(a + t[:, None] * e - point).T)
    floor = geometry.zlo <= 0.05
    return bool((d[floor] < tol).any())


def region_graph(world: World, geometry: Geometry) -> nx.Graph:
    """Undirected graph: nodes are region ids (attributes ``kind``, ``centre``), edges carry
    ``passages`` (list of ((x, y), normal)) and ``weight`` (metres between the centres)."""
    graph = nx.Graph()
    for region in world.regions:
        graph.add_node(region.id, kind=region.kind, centre=_centroid(region.polygon))

    def link(a: str | None, b: str | None, point, normal) -> None:
        if a is None or b is None or a == b:
            return
        if not graph.has_edge(a, b):
            ca, cb = graph.nodes[a]["centre"], graph.nodes[b]["centre"]
            graph.add_edge(a, b, passages=[], weight=math.dist(ca, cb))
        graph.edges[a, b]["passages"].append((tuple(point), tuple(normal)))

    for door in world.doors:
        if door.state == "closed":
            continue
        mid = 0.5 * (np.asarray(door.start) + np.asarray(door.end))
        u = (np.asarray(door.end) - np.asarray(door.start)) / door.width
        normal = np.array([-u[1], u[0]])
        a, b = region_at(world, np.stack([mid + 0.3 * normal, mid - 0.3 * normal]))
        link(a, b, mid, normal)
    # open boundaries: edges of two regions that overlap on a line with no wall there
    edges = []
    for region in world.regions:
        pts = np.asarray(region.polygon, dtype=float)
        edges += [(region.id, pts[k], pts[k + 1]) for k in range(len(pts) - 1)]
    for i, (ra, a0, a1) in enumerate(edges):
        for rb, b0, b1 in edges[i + 1 :]:
            if ra == rb:
                continue
            u = a1 - a0
            length = float(np.hypot(*u))
            u = u / length
            if abs(u[0] * (b1 - b0)[1] - u[1] * (b1 - b0)[0]) > 1e-9:
                continue  # not parallel
            if abs(u[0] * (b0 - a0)[1] - u[1] * (b0 - a0)[0]) > 1e-6:
                continue  # not on the same line
            lo = max(0.0, min((b0 - a0) @ u, (b1 - a0) @ u))
            hi = min(length, max((b0 - a0) @ u, (b1 - a0) @ u))
            if hi - lo < 0.6:
                continue
            mid = a0 + 0.5 * (lo + hi) * u
            if not _on_segments(geometry, mid):
                link(ra, rb, mid, np.array([-u[1], u[0]]))
    return graph


def plan_route(
    world: World,
    geometry: Geometry,
    start: tuple[float, float],
    goal: tuple[float, float],
    approach: float = 0.6,
) -> list[tuple[float, float]]:
    """Waypoints (metres) from ``start`` to ``goal``: through the passages of the shortest
    chain of regions, each passage preceded and followed by a point ``approach`` metres
    off it along its normal.  Raises ValueError when no chain joins the two regions."""
    a, b = region_at(world, np.array([start, goal]))
    if a is None or b is None:
        raise ValueError(f"start {start} or goal {goal} lies outside every region")
    graph = region_graph(world, geometry)
    try:
        chain = nx.shortest_path(graph, a, b, weight="weight")
    except nx.NetworkXNoPath:
        raise ValueError(f"no route from region {a!r} to region {b!r}") from None
    waypoints: list[tuple[float, float]] = []
    here = np.asarray(start, dtype=float)
    for r0, r1 in itertools.pairwise(chain):
        passages = graph.edges[r0, r1]["passages"]
        point, normal = min(passages, key=lambda p: math.dist(p[0], tuple(here)))
        point, normal = np.asarray(point), np.asarray(normal)
        # orient the normal from r0 towards r1
        side = region_at(world, np.array([point + 0.3 * normal]))[0]
        if side != r1:
            normal = -normal
        for q in (point - approach * normal, point, point + approach * normal):
            waypoints.append((round(float(q[0]), 3), round(float(q[1]), 3)))
        here = point
    waypoints.append((float(goal[0]), float(goal[1])))
    return waypoints
