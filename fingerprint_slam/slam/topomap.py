"""The topological map: places (nodes) holding fingerprints, joined by odometry edges.

A node is a place of the environment (thesis §6.2, paper 001 §III.A): its *mean* (the
place model's summary of the node: for the thesis's model the mean fingerprint, the
representative the localizer matches against), the member descriptors clustered into it,
and, where the place model has features, per feature of the mean a count of the views that
re-observed it (the feature-stability histogram of paper 004: stability = count / views).
What the descriptors are is the place model's business
(:mod:`fingerprint_slam.place.model`); the map only stores them.
A node also carries its odometric pose in the map frame and, when the map comes from the
simulator or a pose-corrected log, its true pose and region label (for evaluation only;
nothing in mapping or localization reads them).

An edge joins two places the robot travelled between; it carries the odometry
displacement of the target's pose expressed in the source's frame (dx, dy in metres,
dθ in radians) and the odometric path length in metres.  Edges are undirected: the reverse
move is the inverse displacement (:meth:`MapEdge.reversed`).

:class:`TopologicalMap` is immutable.  Every operation (adding, replacing, merging nodes)
returns a new map and leaves the old one untouched; ``graph`` is a networkx view built on
demand, not the storage.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import networkx as nx
import numpy as np

from bayesprog.errors import DataError
from fingerprint_slam.fingerprint import wrap_angle

__all__ = ["MapEdge", "MapNode", "Pose", "TopologicalMap", "relative_pose"]

#: (x, y, θ): metres, metres, radians
Pose = tuple[float, float, float]


def _pose(value: Any, where: str) -> Pose:
    try:
        x, y, theta = (float(v) for v in value)
    except (TypeError, ValueError):
        raise DataError(f"{where}: a pose must be (x, y, theta), got {value!r}") from None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise DataError(f"{where}: pose {value!r} is not finite")
    return (x, y, wrap_angle(theta))


def relative_pose(a: Sequence[float], b: Sequence[float]) -> Pose:
    """The pose of ``b`` in the frame of ``a`` (both (x, y, θ) in one frame; metres, radians)."""
    dx, dy = float(b[0]) - float(a[0]), float(b[1]) - float(a[1])
    c, s = math.cos(float(a[2])), math.sin(float(a[2]))
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(float(b[2]) - float(a[2])))


@dataclass(frozen=True)
class MapNode:
    """A place of the map.

    id: the node's name, unique in its map; mean: the place model's summary of the node
    (the mean fingerprint, bearings in the node's own frame: the robot's heading at
    ``pose``); members: the descriptors clustered into the node, each in the frame it was
    taken in; counts: for each feature of ``mean`` (a model with features), how many of the
    node's ``views`` re-observed it (votes of the stability histogram), None otherwise;
    views: how many observations voted; pose: the odometric pose (x, y m, θ rad) in the map
    frame; true_pose / label: ground truth for evaluation, None when unknown.
    """

    id: int
    mean: Any
    members: tuple[Any, ...] = ()
    counts: tuple[int, ...] | None = None
    views: int = 1
    pose: Pose = (0.0, 0.0, 0.0)
    true_pose: Pose | None = None
    label: str | None = None

    def __post_init__(self) -> None:
        where = f"node {self.id!r}"
        if isinstance(self.id, bool) or not isinstance(self.id, int | np.integer):
            raise DataError(f"{where}: the id must be an integer")
        object.__setattr__(self, "id", int(self.id))
        if self.mean is None:
            raise DataError(f"{where}: a node needs a mean (its place model's summary)")
        members = tuple(self.members)
        kind = type(self.mean)
        for k, member in enumerate(members):
            if not isinstance(member, kind):
                raise DataError(f"{where}: member {k} is a {type(member).__name__}, its mean "
                                f"a {kind.__name__}")
        object.__setattr__(self, "members", members)
        views = int(self.views)
        if views < 1:
            raise DataError(f"{where}: views = {self.views!r} must be at least 1")
        object.__setattr__(self, "views", views)
        features = getattr(self.mean, "features", None)
        counts = self.counts
        if counts is None and features is not None:
            counts = (views,) * len(features)
        if counts is not None:
            counts = tuple(counts)
            if features is None or len(counts) != len(features):
                raise DataError(f"{where}: {len(counts)} counts for the "
                                f"{0 if features is None else len(features)} features of its "
                                "mean")
            for k, c in enumerate(counts):
                if isinstance(c, bool) or not isinstance(c, int | np.integer) \
                        or not 0 <= c <= views:
                    raise DataError(f"{where}: counts[{k}] = {c!r} must be an integer in "
                                    "[0, views]")
            counts = tuple(int(c) for c in counts)
        object.__setattr__(self, "counts", counts)
        object.__setattr__(self, "pose", _pose(self.pose, f"{where}.pose"))
        if self.true_pose is not None:
            object.__setattr__(self, "true_pose", _pose(self.true_pose, f"{where}.true_pose"))

    @property
    def stability(self) -> np.ndarray:
        """Per feature of the mean, the fraction of views that re-observed it (empty for a
        model without features)."""
        return np.asarray(self.counts or (), dtype=float) / self.views


@dataclass(frozen=True)
class MapEdge:
    """A move between two places: ``target``'s pose in ``source``'s frame (dx, dy metres,
    dtheta radians), the odometric path ``length`` in metres (at least the straight
    distance) and how many times the robot travelled it."""

    source: int
    target: int
    dx: float
    dy: float
    dtheta: float
    length: float
    traversals: int = 1

    def __post_init__(self) -> None:
        where = f"edge {self.source!r} -> {self.target!r}"
        for name in ("source", "target"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise DataError(f"{where}: {name} must be an integer node id")
            object.__setattr__(self, name, int(value))
        if self.source == self.target:
            raise DataError(f"{where}: an edge joins two different nodes")
        for name in ("dx", "dy", "dtheta", "length"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise DataError(f"{where}: {name} = {value!r} is not finite")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "dtheta", wrap_angle(self.dtheta))
        straight = math.hypot(self.dx, self.dy)
        if self.length < straight - 1e-9:
            raise DataError(
                f"{where}: length {self.length} m is shorter than the displacement {straight} m"
            )
        if int(self.traversals) < 1:
            raise DataError(f"{where}: traversals = {self.traversals!r} must be at least 1")
        object.__setattr__(self, "traversals", int(self.traversals))

    @property
    def distance(self) -> float:
        """The straight distance between the two node poses, metres."""
        return math.hypot(self.dx, self.dy)

    def reversed(self) -> MapEdge:
        """The same move travelled from ``target`` to ``source`` (the inverse displacement)."""
        c, s = math.cos(self.dtheta), math.sin(self.dtheta)
        dx = -(c * self.dx + s * self.dy)
        dy = -(-s * self.dx + c * self.dy)
        return MapEdge(self.target, self.source, dx, dy, -self.dtheta, self.length,
                       self.traversals)


def _key(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


@dataclass(frozen=True, eq=False)
class TopologicalMap:
    """An immutable topological map: ``nodes`` (ids unique) and ``edges`` between them.

    The state index of a node (its row in every array the localizer builds) is its
    position in ``nodes``.  Operations return new maps.  ``meta`` holds free JSON-able
    facts about how the map was made (threshold, cost model, source).
    """

    nodes: tuple[MapNode, ...]
    edges: tuple[MapEdge, ...] = ()
    name: str = "map"
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nodes, edges = tuple(self.nodes), tuple(self.edges)
        seen: dict[int, int] = {}
        for k, node in enumerate(nodes):
            if not isinstance(node, MapNode):
                raise DataError(f"map {self.name!r}: nodes[{k}] is not a MapNode")
            if node.id in seen:
                raise DataError(f"map {self.name!r}: nodes[{k}] repeats the id {node.id}")
            seen[node.id] = k
        pairs: set[tuple[int, int]] = set()
        for k, edge in enumerate(edges):
            if not isinstance(edge, MapEdge):
                raise DataError(f"map {self.name!r}: edges[{k}] is not a MapEdge")
            for end in (edge.source, edge.target):
                if end not in seen:
                    raise DataError(
                        f"map {self.name!r}: edges[{k}] ({edge.source} -> {edge.target}) "
                        f"refers to node {end}, which is not in the map"
                    )
            key = _key(edge.source, edge.target)
            if key in pairs:
                raise DataError(
                    f"map {self.name!r}: edges[{k}] repeats the edge {edge.source} - {edge.target}"
                )
            pairs.add(key)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "meta", dict(self.meta))
        object.__setattr__(self, "_index", seen)

    # --- views ---------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.nodes)

    def _repr_html_(self) -> str:
        """A table of the map for notebooks: size, then each node's label, pose (metres,
        degrees), views, degree and mean fingerprint (the first 40 nodes)."""
        import html

        degree: dict[int, int] = {}
        for edge in self.edges:
            degree[edge.source] = degree.get(edge.source, 0) + 1
            degree[edge.target] = degree.get(edge.target, 0) + 1
        length = sum(edge.length for edge in self.edges)
        rows = []
        for node in self.nodes[:40]:
            x, y, theta = node.pose
            rows.append(
                f"<tr><td>{node.id}</td><td>{html.escape(str(node.label or ''))}</td>"
                f"<td>({x:.2f}, {y:.2f}, {math.degrees(theta):.0f}°)</td><td>{node.views}</td>"
                f"<td>{degree.get(node.id, 0)}</td>"
                f"<td><code>{html.escape(str(node.mean))}</code></td></tr>"
            )
        more = f"<p>… and {len(self) - 40} more nodes</p>" if len(self) > 40 else ""
        return (
            f"<div><b>TopologicalMap {html.escape(self.name)}</b>: {len(self)} nodes, "
            f"{len(self.edges)} edges, {length:.1f} m of edges"
            "<table><tr><th>id</th><th>label</th><th>pose</th><th>views</th><th>degree</th>"
            f"<th>mean fingerprint</th></tr>{''.join(rows)}</table>{more}</div>"
        )

    @property
    def ids(self) -> tuple[int, ...]:
        """The node ids in state order."""
        return tuple(node.id for node in self.nodes)

    def index(self, node_id: int) -> int:
        """The state index of node ``node_id``."""
        try:
            return self._index[int(node_id)]  # type: ignore[attr-defined]
        except KeyError:
            raise DataError(f"map {self.name!r} has no node {node_id!r}") from None

    def node(self, node_id: int) -> MapNode:
        """The node with id ``node_id``."""
        return self.nodes[self.index(node_id)]

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._index  # type: ignore[attr-defined]

    @property
    def means(self) -> tuple[Any, ...]:
        """The node means (the place model's summaries) in state order."""
        return tuple(node.mean for node in self.nodes)

    def poses(self) -> np.ndarray:
        """(N, 3) odometric node poses in the map frame (metres, radians)."""
        return np.array([node.pose for node in self.nodes], dtype=float).reshape(-1, 3)

    def true_poses(self) -> np.ndarray:
        """(N, 3) true node poses; NaN rows where unknown."""
        rows = [node.true_pose if node.true_pose is not None else (math.nan,) * 3
                for node in self.nodes]
        return np.array(rows, dtype=float).reshape(-1, 3)

    @property
    def next_id(self) -> int:
        """An id no node of the map has (one more than the largest)."""
        return max(self.ids, default=-1) + 1

    @cached_property
    def graph(self) -> nx.Graph:
        """The map as an undirected networkx graph: nodes by id with a ``node`` attribute,
        edges with ``edge`` (the stored :class:`MapEdge`) and ``length`` (metres)."""
        g = nx.Graph(name=self.name)
        for node in self.nodes:
            g.add_node(node.id, node=node)
        for edge in self.edges:
            g.add_edge(edge.source, edge.target, edge=edge, length=edge.length)
        return g

    def edge_index(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges as state indices: (source (E,), target (E,), traversals (E,)), each
        edge once (the map is undirected: a move goes either way)."""
        src = np.array([self.index(e.source) for e in self.edges], dtype=np.int64)
        dst = np.array([self.index(e.target) for e in self.edges], dtype=np.int64)
        return src, dst, np.array([e.traversals for e in self.edges], dtype=np.int64)

    def traversal_weights(self) -> list[dict[int, int]]:
        """Per state index, the neighbours' state indices and how many times the robot
        travelled between them (both directions summed)."""
        weight: list[dict[int, int]] = [{} for _ in self.nodes]
        for a, b, count in zip(*self.edge_index(), strict=True):
            a, b, count = int(a), int(b), int(count)
            weight[a][b] = weight[a].get(b, 0) + count
            weight[b][a] = weight[b].get(a, 0) + count
        return weight

    def edge(self, a: int, b: int) -> MapEdge | None:
        """The move from ``a`` to ``b`` (reversed if stored the other way), or None."""
        data = self.graph.get_edge_data(a, b)
        if data is None:
            return None
        edge = data["edge"]
        return edge if edge.source == a else edge.reversed()

    def neighbours(self, node_id: int) -> tuple[int, ...]:
        """The ids of the nodes joined to ``node_id`` by an edge."""
        self.index(node_id)
        return tuple(self.graph.neighbors(node_id))

    def hops(self, a: int, b: int) -> float:
        """The number of edges on a shortest path from ``a`` to ``b`` (inf if unconnected)."""
        try:
            return float(nx.shortest_path_length(self.graph, a, b))
        except nx.NetworkXNoPath:
            return math.inf

    # --- operations (each returns a new map) -----------------------------------------

    def _with(self, nodes: Iterable[MapNode], edges: Iterable[MapEdge]) -> TopologicalMap:
        return TopologicalMap(tuple(nodes), tuple(edges), self.name, self.meta)

    def with_meta(self, **facts: Any) -> TopologicalMap:
        """The same map with ``facts`` added to ``meta``."""
        return TopologicalMap(self.nodes, self.edges, self.name, {**self.meta, **facts})

    def add_node(self, node: MapNode) -> TopologicalMap:
        """The map with ``node`` added (its id must be new)."""
        return self._with((*self.nodes, node), self.edges)

    def replace_node(self, node: MapNode) -> TopologicalMap:
        """The map with the node of the same id replaced by ``node``."""
        k = self.index(node.id)
        return self._with((*self.nodes[:k], node, *self.nodes[k + 1 :]), self.edges)

    def add_edge(self, edge: MapEdge) -> TopologicalMap:
        """The map with ``edge`` added; travelling an existing edge again counts one more
        traversal and averages the displacement and length (weighted by traversals)."""
        old = self.edge(edge.source, edge.target)
        if old is None:
            return self._with(self.nodes, (*self.edges, edge))
        n, m = old.traversals, edge.traversals
        angle = math.atan2(n * math.sin(old.dtheta) + m * math.sin(edge.dtheta),
                           n * math.cos(old.dtheta) + m * math.cos(edge.dtheta))
        dx, dy = (n * old.dx + m * edge.dx) / (n + m), (n * old.dy + m * edge.dy) / (n + m)
        length = max((n * old.length + m * edge.length) / (n + m), math.hypot(dx, dy))
        merged = MapEdge(edge.source, edge.target, dx, dy, angle, length, n + m)
        key = _key(edge.source, edge.target)
        kept = [e for e in self.edges if _key(e.source, e.target) != key]
        return self._with(self.nodes, (*kept, merged))

    def remove_node(self, node_id: int) -> TopologicalMap:
        """The map without node ``node_id`` and its edges."""
        self.index(node_id)
        return self._with(
            (n for n in self.nodes if n.id != node_id),
            (e for e in self.edges if node_id not in (e.source, e.target)),
        )

    def merge(self, keep: int, drop: int, merged: MapNode | None = None) -> TopologicalMap:
        """The map where node ``drop`` is folded into node ``keep`` (a closed loop).

        ``merged`` (with id ``keep``) replaces node ``keep`` when given.  Every edge of
        ``drop`` is re-attached to ``keep`` through ``drop``'s pose in ``keep``'s frame:
        no translation (both nodes are the same place) and the rotation between the two
        poses' headings (the robot's when it mapped each, which may differ by half a turn
        when it passed the place the other way), so that each moved edge keeps its
        direction in the map frame; an edge that would join ``keep`` to itself is
        dropped, and one that duplicates an edge of ``keep`` is averaged into it by
        :meth:`add_edge`.
        """
        if keep == drop:
            raise DataError(f"map {self.name!r}: cannot merge node {keep} into itself")
        self.index(keep)
        out = self if merged is None else self.replace_node(replace(merged, id=keep))
        turn = self.node(drop).pose[2] - out.node(keep).pose[2]
        c, s = math.cos(turn), math.sin(turn)
        moved = [out.edge(drop, other) for other in out.neighbours(drop)]
        out = out.remove_node(drop)
        for edge in moved:
            if edge is None or edge.target == keep:
                continue
            out = out.add_edge(replace(edge, source=keep, dx=c * edge.dx - s * edge.dy,
                                       dy=s * edge.dx + c * edge.dy,
                                       dtheta=edge.dtheta + turn))
        return out

    def relabel(self) -> TopologicalMap:
        """The same map with node ids renumbered 0..N−1 in state order."""
        new = {node.id: k for k, node in enumerate(self.nodes)}
        nodes = [replace(node, id=new[node.id]) for node in self.nodes]
        edges = [replace(e, source=new[e.source], target=new[e.target]) for e in self.edges]
        return self._with(nodes, edges)
