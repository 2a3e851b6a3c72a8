"""The thesis's place model: fingerprints of places matched by global alignment.

A reading (laser scan and, when there is a camera, a panorama) becomes its fingerprint
(:func:`~fingerprint_slam.features.extract.place_fingerprint`, thesis §3.4.3); a node
keeps the mean fingerprint of its members (:func:`mean_fingerprint`, §6.3.2) and is matched
by it and by a few of its members (:class:`NodeViews`); the match of a reading o with a node
n is the global alignment with uncertainty at the best rotation, GA*(o, n), and

    s(o, n) = log P(o | n) = −log(1 + GA*(o, n))          (OS = (1 / (1 + GA*))^β)

the thesis's likelihood (:func:`~fingerprint_slam.likelihood.log_match`); a node opens where
1 − 1 / (1 + GA*) exceeds θ (§6.3.1.2); a confident step updates the node's mean by
re-observation (:func:`update_node`, paper 001 §III.C).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import EncodedReferences, best_rotation, encode_references
from fingerprint_slam.cost import CostModel, EncodedFingerprint
from fingerprint_slam.features.extract import place_fingerprint
from fingerprint_slam.fingerprint import SYMBOLS, Feature, Fingerprint, wrap_angle
from fingerprint_slam.likelihood import log_match, match_probability
from fingerprint_slam.place.model import NodeSummary, Reading, register_place_model
from fingerprint_slam.place.stability import correspondence, long_term_map
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap

__all__ = [
    "CATEGORIES",
    "COSTS",
    "FingerprintModel",
    "NodeViews",
    "fingerprint_keys",
    "mean_fingerprint",
    "node_views",
    "place_category",
    "update_node",
]

#: the cost models a configuration may name
COSTS = {"uncertainty": CostModel.with_uncertainty, "plain": CostModel.plain,
         "hue": CostModel.hue_aware}


#: the node categories of the paper (§3.2), from the number and layout of open directions
CATEGORIES = ("end", "corridor", "L", "T", "cross")


def place_category(fp: Fingerprint, min_arc: float = math.radians(40.0)) -> str:
    """The category of a place from its fingerprint's open directions.

    An open direction is a run of consecutive ``n`` (empty space, circularly) spanning at
    least ``min_arc`` radians: nothing is seen that way, as down a corridor.  0 or 1 open
    direction: ``end``; 2: ``corridor`` when they are roughly opposite (more than 140°
    apart), ``L`` otherwise; 3: ``T``; 4 or more: ``cross``.
    """
    feats = fp.features
    m = len(feats)
    is_n = [f.symbol == "n" for f in feats]
    if all(is_n):
        return "cross"
    start = next(k for k in range(m) if not is_n[k])
    runs: list[list[int]] = []
    current: list[int] = []
    for step in range(1, m + 1):
        k = (start + step) % m
        if is_n[k]:
            current.append(k)
        elif current:
            runs.append(current)
            current = []
    centres = []
    for run in runs:
        # the run's span: from the feature before it to the feature after it
        before, after = (run[0] - 1) % m, (run[-1] + 1) % m
        span = (feats[after].angle - feats[before].angle) % (2 * math.pi)
        if span >= min_arc:
            centres.append(feats[before].angle + span / 2)
    count = len(centres)
    if count <= 1:
        return "end"
    if count == 2:
        apart = abs(wrap_angle(centres[0] - centres[1]))
        return "corridor" if apart > math.radians(140.0) else "L"
    return "T" if count == 3 else "cross"


def _circular_mean(angles: Sequence[float]) -> float:
    return wrap_angle(math.atan2(sum(map(math.sin, angles)), sum(map(math.cos, angles))))


def mean_fingerprint(
    members: Sequence[Fingerprint], cost: CostModel, candidates: int = 24
) -> tuple[Fingerprint, tuple[int, ...], int]:
    """The mean fingerprint of a node's members (thesis §6.3.2), its counts and medoid.

    Clustering: the medoid m = argmin_i Σ_j GA*(f_i, f_j) is the representative; every
    other member is aligned to it at its best rotation and turned into its frame
    (:func:`~fingerprint_slam.place.stability.correspondence`).  Feature k of m is
    re-observed by member j when the alignment pairs it with a feature of the same symbol.
    The mean fingerprint keeps m's symbols with, for feature k,

    * bearing: the circular mean of the re-observed bearings (m's included), radians in
      m's frame;
    * uncertainty: Σ_j u_jk / M over all M members, where u_jk is the uncertainty of the
      feature of j that re-observes k and 0 when j does not: the probability that the
      feature is present, as its extraction certainty times how often it is seen;
    * count: the number of members that re-observe it (m included).

    Returns (mean, counts, medoid index).  One member is its own mean with counts 1.
    The medoid is searched among at most ``candidates`` members spread evenly over the
    run (all of them for small nodes): Σ_j GA* is flat near its minimum and the exact
    medoid of a 300-member node would cost 90,000 alignments.
    """
    members = list(members)
    if not members:
        raise DomainError("mean_fingerprint: a node needs at least one member fingerprint")
    if len(members) == 1:
        return members[0], (1,) * len(members[0]), 0
    pool = np.unique(np.linspace(0, len(members) - 1, min(candidates, len(members))).round()
                     ).astype(int)
    encoded = encode_references(members, cost)
    # Σ_j GA*(f_c, f_j) for every candidate c: one call against all members each
    totals = [best_rotation(members[c], encoded, cost)[0].sum() for c in pool]
    medoid = int(pool[int(np.argmin(totals))])
    ref = members[medoid]
    angles = [[f.angle] for f in ref.features]
    certainty = [f.uncertainty for f in ref.features]
    counts = [1] * len(ref)
    for j, fp in enumerate(members):
        if j == medoid:
            continue
        found = correspondence(ref, fp, cost)
        for k, i in found.pairs:
            angles[k].append(fp.features[i].angle + found.offset)
            certainty[k] += fp.features[i].uncertainty
            counts[k] += 1
    n = len(members)
    mean = Fingerprint(tuple(
        Feature(f.symbol, _circular_mean(angles[k]), min(1.0, certainty[k] / n), f.sensor)
        for k, f in enumerate(ref.features)
    ))
    return mean, tuple(counts), medoid


def node_views(topomap: TopologicalMap, exemplars: int) -> tuple[list[Fingerprint], np.ndarray]:
    """The fingerprints each node is matched by, besides its mean: up to ``exemplars`` of the
    readings it was mapped from (its members), spread evenly along its run; with the state
    index of each.  A node is a run of up to 3 m of readings, and the readings at one end
    of it match the mean (the medoid's frame) less well than the next node's do."""
    if exemplars < 0:
        raise DomainError(f"exemplars = {exemplars!r}: must be >= 0")
    views: list[Fingerprint] = []
    owner: list[int] = []
    for k, node in enumerate(topomap.nodes):
        members = node.members
        if exemplars and members:
            count = min(exemplars, len(members))
            picked = np.unique(np.linspace(0, len(members) - 1, count).round().astype(int))
            views += [members[i] for i in picked]
            owner += [k] * len(picked)
    return views, np.array(owner, dtype=np.int64)


def fingerprint_keys(codes: np.ndarray, gap: np.ndarray, length: np.ndarray) -> np.ndarray:
    """(R, |SYMBOLS|) the occlusion cost each fingerprint carries per symbol: key[r, y] =
    Σ_i w_ri g(y) over the features i of fingerprint r with symbol y, from encoded arrays
    ``codes``, ``gap`` (R, L) and ``length`` (R,).

    The key ignores bearings, so it is invariant to any rotation, and a symbol that one
    fingerprint has more of than the other must be occluded or substituted by an
    alignment: the L1 distance of two keys loosely tracks their global-alignment cost,
    which is what a first candidate search by key needs.
    """
    codes = np.atleast_2d(codes)
    gap = np.atleast_2d(gap)
    rows, width = codes.shape
    used = np.arange(width)[None, :] < np.asarray(length).reshape(-1, 1)
    flat = (np.arange(rows)[:, None] * len(SYMBOLS) + codes)[used]
    return np.bincount(flat, weights=gap[used], minlength=rows * len(SYMBOLS)
                       ).reshape(rows, len(SYMBOLS))


@dataclass(frozen=True, eq=False)
class NodeViews:
    """The encoded references of a map's nodes: the mean fingerprints, and the member
    exemplars of :func:`node_views` with the state each belongs to."""

    means: EncodedReferences
    exemplars: EncodedReferences | None
    owner: np.ndarray

    @classmethod
    def of(cls, topomap: TopologicalMap, cost: CostModel, exemplars: int) -> NodeViews:
        views, owner = node_views(topomap, exemplars)
        return cls(encode_references(topomap.means, cost),
                   encode_references(views, cost) if views else None, owner)

    def with_means(self, topomap: TopologicalMap, cost: CostModel) -> NodeViews:
        """The same exemplars with the map's (updated) means re-encoded."""
        return replace(self, means=encode_references(topomap.means, cost))

    def costs(self, fingerprint: Fingerprint | EncodedFingerprint, cost: CostModel
              ) -> np.ndarray:
        """GA*(o, s) = min over the views of node s of the best-rotation cost, every s."""
        observed = fingerprint if isinstance(fingerprint, EncodedFingerprint) \
            else cost.encode(fingerprint)
        out = best_rotation(observed, self.means, cost)[0]
        if self.exemplars is not None:
            np.minimum.at(out, self.owner, best_rotation(observed, self.exemplars, cost)[0])
        return out

    def costs_at(self, fingerprint: Fingerprint | EncodedFingerprint, cost: CostModel,
                 nodes: np.ndarray) -> np.ndarray:
        """(M,) GA*(o, s) for the nodes ``nodes`` (M,) only: :meth:`costs` at those entries."""
        nodes = np.asarray(nodes, dtype=np.int64)
        observed = fingerprint if isinstance(fingerprint, EncodedFingerprint) \
            else cost.encode(fingerprint)
        out = best_rotation(observed, _rows(self.means, nodes), cost)[0]
        if self.exemplars is not None:
            # the exemplars are stored node by node: each node's are one contiguous run
            starts = np.searchsorted(self.owner, nodes, side="left")
            stops = np.searchsorted(self.owner, nodes, side="right")
            counts = stops - starts
            total = int(counts.sum())
            if total:
                # the runs laid end to end: row = the run's start + the position within it
                offsets = np.cumsum(counts) - counts
                rows = np.repeat(starts - offsets, counts) + np.arange(total)
                local = np.repeat(np.arange(nodes.size), counts)
                ex = best_rotation(observed, _rows(self.exemplars, rows), cost)[0]
                np.minimum.at(out, local, ex)
        return out

    def keys(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, K) the :func:`fingerprint_keys` of every view (means first, then exemplars)
        and (V,) the node of each."""
        parts = [fingerprint_keys(self.means.codes, self.means.gap, self.means.length)]
        owner = [np.arange(self.means.codes.shape[0])]
        if self.exemplars is not None:
            parts.append(fingerprint_keys(self.exemplars.codes, self.exemplars.gap,
                                          self.exemplars.length))
            owner.append(self.owner)
        return np.concatenate(parts), np.concatenate(owner)


def _rows(references: EncodedReferences, rows: np.ndarray) -> EncodedReferences:
    return EncodedReferences(*(np.ascontiguousarray(a[rows]) for a in references))


def update_node(node: MapNode, observed: Fingerprint, cost: CostModel,
                model: FingerprintModel) -> MapNode:
    """The node after ``observed`` was taken in it (paper 001 §III.C; weights of ``model``).

    The observation is brought into the node's frame by :func:`~fingerprint_slam.place.
    stability.correspondence`; a re-observed feature gets its certainty averaged,
    u' = (1 − w) u_map + w u_obs with w the weight of its sensor, its bearing moved by
    1/(views + 1) of the difference and one more vote; an unseen one loses ``decay``; an
    unmatched observed feature is added with u = w u_obs; features under ``delete_below``
    are removed (the most certain one always stays).  Returns a new node.
    """
    found = correspondence(node.mean, observed, cost)
    obs = observed.features
    matched = dict(found.pairs)
    rows: list[tuple[Feature, int]] = []
    for k, f in enumerate(node.mean.features):
        if k in matched:
            o = obs[matched[k]]
            w = model.weight(f.sensor)
            u = (1.0 - w) * f.uncertainty + w * o.uncertainty
            angle = f.angle + wrap_angle(o.angle + found.offset - f.angle) / (node.views + 1)
            rows.append((Feature(f.symbol, angle, u, f.sensor), node.counts[k] + 1))
        else:
            u = max(0.0, f.uncertainty - model.decay)
            rows.append((Feature(f.symbol, f.angle, u, f.sensor), node.counts[k]))
    for j in found.new:
        o = obs[j]
        rows.append((Feature(o.symbol, o.angle + found.offset,
                             model.weight(o.sensor) * o.uncertainty, o.sensor), 1))
    kept = [r for r in rows if r[0].uncertainty >= model.delete_below]
    if not kept:
        kept = [max(rows, key=lambda r: r[0].uncertainty)]
    kept.sort(key=lambda r: r[0].angle)
    return replace(node, mean=Fingerprint(tuple(f for f, _ in kept)),
                   counts=tuple(c for _, c in kept), views=node.views + 1)


@dataclass(frozen=True, eq=False)
class FingerprintModel:
    """The fingerprint place model (module docstring).

    cost: the alignment cost model, ``"uncertainty"`` (global alignment with uncertainty,
    the thesis's), ``"plain"`` or ``"hue"``; sharpness: β of OS = (1 / (1 + GA*))^β (1 in
    the thesis; the mission calibrates it); exemplars: how many of a node's members it is
    matched by besides its mean (0: the mean only, the thesis's); max_views bounds the
    alignments of one step, means included: a large map gets fewer exemplars per node
    (:meth:`exemplars_for`).

    The map update of a re-observed node (:func:`update_node`): laser_weight /
    camera_weight / none_weight, the weight w of a new observation of a feature by the
    sensor it comes from (laser above camera: its extraction is more robust; ``f`` counts
    as laser, ``n`` as none); decay: the certainty an expected feature that is not seen
    loses per update; delete_below: features whose certainty falls under it are removed;
    max_cost: only an observation within this GA* of the node's mean updates it, so that a
    node is updated with views of the place its mean shows; reference_cost: the GA* a
    reading has with the place it is in, whose score is loop closing's likelihood of
    "a place not mapped yet" (:attr:`reference_score`).  With these gentle defaults a
    new camera feature enters under ``delete_below`` and is dropped at once: only new laser
    features join a map fingerprint, the camera's being the less robust (paper 001).
    """

    cost: str = "uncertainty"
    sharpness: float = 1.0
    exemplars: int = 8
    max_views: int = 5000
    laser_weight: float = 0.3
    camera_weight: float = 0.1
    none_weight: float = 0.1
    decay: float = 0.02
    delete_below: float = 0.2
    max_cost: float = 2.0
    reference_cost: float = 1.5
    name: str = field(default="fingerprint", init=False)

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise DomainError(f"FingerprintModel.cost = {self.cost!r}: choose one of "
                              f"{', '.join(COSTS)}")
        if not self.sharpness > 0 or not math.isfinite(self.sharpness):
            raise DomainError(f"FingerprintModel.sharpness = {self.sharpness!r}: must be > 0")
        if isinstance(self.exemplars, bool) or not isinstance(self.exemplars, int) \
                or self.exemplars < 0:
            raise DomainError(f"FingerprintModel.exemplars = {self.exemplars!r}: must be an "
                              "integer >= 0")
        if isinstance(self.max_views, bool) or not isinstance(self.max_views, int) \
                or self.max_views < 1:
            raise DomainError(f"FingerprintModel.max_views = {self.max_views!r}: must be an "
                              "integer >= 1")
        for name in ("laser_weight", "camera_weight", "none_weight", "decay", "delete_below"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise DomainError(f"FingerprintModel.{name} = {value!r}: must lie in [0, 1]")
        for name in ("max_cost", "reference_cost"):
            if not getattr(self, name) >= 0:
                raise DomainError(f"FingerprintModel.{name} = {getattr(self, name)!r}: must "
                                  "be >= 0")
        object.__setattr__(self, "cost_model", COSTS[self.cost]())

    @property
    def reference_score(self) -> float:
        """−log(1 + reference_cost): the score of a reading with its own place's view."""
        return float(log_match(self.reference_cost))

    # ----------------------------------------------------------------- readings and nodes

    def start(self) -> None:
        """A fingerprint depends on its reading alone: the describer has no state."""
        return None

    def describe(self, state: None, reading: Reading) -> tuple[None, Fingerprint]:
        """The reading's fingerprint (laser-only when it has no image)."""
        return None, place_fingerprint(reading.scan, reading.image)

    def summarize(self, descriptors: Sequence[Fingerprint]) -> NodeSummary:
        """The mean fingerprint, its counts and the medoid (:func:`mean_fingerprint`)."""
        mean, counts, medoid = mean_fingerprint(descriptors, self.cost_model)
        return NodeSummary(mean, counts, medoid)

    def exemplars_for(self, nodes: int) -> int:
        """Exemplars per node on a map of ``nodes`` nodes within ``max_views``."""
        return min(self.exemplars, max(0, (self.max_views - nodes) // max(nodes, 1)))

    def views(self, topomap: TopologicalMap, exemplars: int | None = None) -> NodeViews:
        """The encoded means and exemplars (None: :meth:`exemplars_for` the map's size)."""
        count = self.exemplars_for(len(topomap)) if exemplars is None else exemplars
        return NodeViews.of(topomap, self.cost_model, count)

    def refresh(self, views: NodeViews, topomap: TopologicalMap) -> NodeViews:
        """The same exemplars with the map's updated means re-encoded."""
        return views.with_means(topomap, self.cost_model)

    def costs_of(self, views: NodeViews, descriptor: Fingerprint) -> np.ndarray:
        """(N,) GA*(o, n), the best over the views of node n, at the best rotation of o."""
        return views.costs(descriptor, self.cost_model)

    def scores(self, views: NodeViews, descriptor: Fingerprint) -> np.ndarray:
        """(N,) s(o, n) = −log(1 + GA*(o, n))."""
        return log_match(self.costs_of(views, descriptor))

    def scores_at(self, views: NodeViews, descriptor: Fingerprint, nodes: np.ndarray
                  ) -> np.ndarray:
        """(M,) s(o, n) for the nodes ``nodes`` (M,): :meth:`scores` at those entries."""
        return log_match(views.costs_at(descriptor, self.cost_model, nodes))

    def key(self, descriptor: Fingerprint) -> np.ndarray:
        """(K,) the descriptor's cheap key for candidate search (:func:`fingerprint_keys`)."""
        e = self.cost_model.encode(descriptor)
        return fingerprint_keys(e.codes[None], e.gap[None], e.length.reshape(1))[0]

    def view_keys(self, views: NodeViews) -> tuple[np.ndarray, np.ndarray]:
        """(V, K) the keys of every view and (V,) the node of each (:meth:`NodeViews.keys`)."""
        return views.keys()

    def dissimilarity(self, descriptor: Fingerprint, references: Sequence[Fingerprint]
                      ) -> float:
        """1 − 1 / (1 + min_r GA*(descriptor, r)), the node-opening test of §6.3.1.2."""
        costs, _ = best_rotation(descriptor, list(references), self.cost_model)
        return float(1.0 - match_probability(costs.min()))

    # ----------------------------------------------------------------- map update

    def weight(self, sensor: str) -> float:
        """The weight w of a new observation of a feature from ``sensor``."""
        if sensor in ("laser", "both"):
            return self.laser_weight
        return self.camera_weight if sensor == "camera" else self.none_weight

    def update(self, node: MapNode, descriptor: Fingerprint) -> MapNode | None:
        """:func:`update_node` if the reading matches the node's mean within ``max_cost``."""
        if best_rotation(descriptor, [node.mean], self.cost_model)[0][0] > self.max_cost:
            return None
        return update_node(node, descriptor, self.cost_model, self)

    def relative_pose(self, descriptor: Fingerprint, node: MapNode) -> None:
        """A fingerprint gives a bearing offset, not a pose: the edges come from odometry."""
        return None

    def category(self, descriptor: Fingerprint) -> str:
        """The category of the place from its open directions (:func:`place_category`)."""
        return place_category(descriptor)

    def long_term(self, topomap: TopologicalMap) -> TopologicalMap:
        """The map of the stability mode: long-term-memory features only (paper 004)."""
        return long_term_map(topomap)

    def with_sharpness(self, sharpness: float) -> FingerprintModel:
        return replace(self, sharpness=float(sharpness))

    # ----------------------------------------------------------------- map files

    def to_json(self, descriptor: Fingerprint) -> dict[str, Any]:
        """The map-file form of a fingerprint (:mod:`fingerprint_slam.io.mapfile`)."""
        from fingerprint_slam.io.mapfile import fingerprint_to_dict

        return fingerprint_to_dict(descriptor)

    def from_json(self, value: Any, where: str) -> Fingerprint:
        from fingerprint_slam.io.mapfile import fingerprint_from_dict

        return fingerprint_from_dict(value, where)

    def __repr__(self) -> str:
        return (f"FingerprintModel(cost={self.cost!r}, sharpness={self.sharpness:.3g}, "
                f"exemplars={self.exemplars}, max_views={self.max_views})")


register_place_model("fingerprint", FingerprintModel)
