"""Belief-gated matching: the observation term evaluated only where it can matter.

A localization step SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s) needs OS(o, n) = exp(β s(o, n))
for every node n, and matching a reading against every node costs time linear in the map.
After convergence the predicted belief P'(n) = Σ_{s' of n} Σ_s T(s, d, s') SE(s) sits on a
handful of nodes; the others hold little more than the kidnap floor κ a(n).  Gating matches
the reading only against

* the nodes of largest predicted mass: those above ``mass``, at most ``belief_nodes`` of them;
* the nodes whose cheap key (a rotation-invariant summary of a descriptor,
  :meth:`~fingerprint_slam.place.fingerprint_model.FingerprintModel.key`) lies nearest the
  reading's, from a global index over the keys of every node's views (:class:`NodeIndex`):
  first ``candidates`` of them (``spread_candidates`` when the belief is spread, that is when
  the belief-gated nodes hold less than ``1 − spread`` of the predicted mass: at the start,
  after a kidnapping), then ``growth`` times as many, and so on up to ``max_candidates``, while
  the posterior mass the nodes left out hold is estimated above ``tolerance``
  (:func:`outside_mass`, from a few nodes probed in strata of them by key rank: the
  kidnap floor gives every node some predicted mass, and a reading that many places match
  about as well spreads it over all of them);

and gives every node it did not match the **lowest score among the matched nodes**: the
reading is taken to match an unmatched node no better than the worst node looked at.  An
unmatched node's OS is thus bounded above by min over the matched n of OS(o, n) and stays
positive (the kidnap mass keeps every node reachable).  With O the unmatched nodes, and F_O,
G_O the masses the full and the gated posteriors put on O, the two posteriors are
proportional off O, so

    TV(full, gated) ≤ max(F_O, G_O)

G_O is known at every step (:attr:`GatedMatch.unmatched_mass`).  ``exact=True`` is the full
match (every node, every step), which the tests compare against; a map no larger than
``belief_nodes + spread_candidates`` nodes is always matched in full.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError

__all__ = [
    "GatedMatch",
    "GatingConfig",
    "NodeIndex",
    "belief_nodes",
    "gated_match",
    "gated_scores",
    "outside_mass",
    "probe_strata",
]

@dataclass(frozen=True)
class GatingConfig:
    """Which nodes a localization step matches (module docstring).

    exact: match every node at every step; mass: the predicted node mass above which a node
    is matched (a probability); belief_nodes: at most this many of those, the most probable
    first; candidates: the nodes nearest the reading's key matched first; spread_candidates:
    as many when the belief is spread, that is when the belief-gated nodes hold less than
    1 − ``spread`` of the predicted mass; tolerance: the candidates grow ``growth``-fold while the
    estimated posterior mass outside the matched nodes exceeds it (:func:`outside_mass`,
    from ``probes`` nodes of each stratum of the others by key rank, matched too, see
    :func:`probe_strata`), up to max_candidates.  A map of at most
    belief_nodes + spread_candidates nodes is matched in full.
    """

    exact: bool = False
    mass: float = 1e-4
    belief_nodes: int = 256
    candidates: int = 64
    spread_candidates: int = 1024
    spread: float = 0.1
    tolerance: float = 3e-7
    probes: int = 8
    growth: int = 2
    max_candidates: int = 8192
    index: str = "brute"

    def __post_init__(self) -> None:
        if not isinstance(self.exact, bool):
            raise DomainError(f"GatingConfig.exact = {self.exact!r}: must be true or false")
        if not 0.0 <= self.mass < 1.0:
            raise DomainError(f"GatingConfig.mass = {self.mass!r}: must lie in [0, 1)")
        if not 0.0 < self.spread < 1.0:
            raise DomainError(f"GatingConfig.spread = {self.spread!r}: must lie in (0, 1)")
        if not 0.0 <= self.tolerance < 1.0:
            raise DomainError(f"GatingConfig.tolerance = {self.tolerance!r}: must lie in "
                              "[0, 1)")
        for name in ("belief_nodes", "candidates", "spread_candidates", "max_candidates",
                     "probes", "growth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise DomainError(f"GatingConfig.{name} = {value!r}: must be an integer >= 1")
        if self.growth < 2:
            raise DomainError(f"GatingConfig.growth = {self.growth!r}: must be >= 2")
        if not self.candidates <= self.spread_candidates <= self.max_candidates:
            raise DomainError(f"GatingConfig: candidates ({self.candidates}) <= "
                              f"spread_candidates ({self.spread_candidates}) <= "
                              f"max_candidates ({self.max_candidates}) must hold")

    def gates(self, nodes: int) -> bool:
        """Whether a map of ``nodes`` nodes is gated (not ``exact`` and larger than the
        first candidate set of a spread belief)."""
        return not self.exact and nodes > self.belief_nodes + self.spread_candidates


@dataclass(frozen=True, eq=False)
class NodeIndex:
    """The keys of every view of a map's nodes, searched by L1 distance in a K-d tree
    (scipy's cKDTree: ``benchmarks/scale.py`` times it against ranking every node by brute
    force, which costs a pass and a sort over all the keys).

    ``keys`` (V, K) float64, one per view; ``owner`` (V,) int64 the node of each view;
    ``nodes`` the number of nodes.
    """

    keys: np.ndarray
    owner: np.ndarray
    nodes: int

    def __post_init__(self) -> None:
        keys = np.ascontiguousarray(self.keys, dtype=np.float64)
        owner = np.asarray(self.owner, dtype=np.int64)
        if keys.ndim != 2 or owner.shape != (keys.shape[0],) or keys.shape[0] == 0:
            raise DomainError(f"NodeIndex needs keys (V, K) and owner (V,), V > 0; got "
                              f"{keys.shape} and {owner.shape}")
        if owner.min() < 0 or owner.max() >= self.nodes:
            raise DomainError(f"NodeIndex: view owners must lie in [0, {self.nodes})")
        if np.unique(owner).size != self.nodes:
            raise DomainError(f"NodeIndex: every one of the {self.nodes} nodes needs a view")
        if not np.all(np.isfinite(keys)):
            raise DomainError("NodeIndex: the keys must be finite")
        object.__setattr__(self, "keys", keys)
        object.__setattr__(self, "owner", owner)
        object.__setattr__(self, "_tree", cKDTree(keys))
        object.__setattr__(self, "_views_per_node", -(-keys.shape[0] // self.nodes))

    def ranked(self, key: np.ndarray, count: int) -> np.ndarray:
        """The ``count`` nodes (fewer when some have several views) whose nearest view's
        key lies nearest ``key`` (K,) in L1 distance, nearest first; every node when
        ``count`` reaches their number."""
        count = min(max(0, int(count)), self.nodes)
        if count == 0:
            return np.zeros(0, np.int64)
        views = min(self.keys.shape[0], count * self._views_per_node)
        if views == self.keys.shape[0]:
            d = np.abs(self.keys - np.asarray(key, dtype=np.float64)).sum(axis=1)
            near = np.argsort(d, kind="stable")
        else:
            near = np.atleast_1d(self._tree.query(np.asarray(key, dtype=np.float64),
                                                  k=views, p=1)[1])
        owners = self.owner[near]
        _, first = np.unique(owners, return_index=True)
        return owners[np.sort(first)][:count]


class GatedMatch(NamedTuple):
    """The nodes one step matched: ``nodes`` sorted indices (None: every node), whether the
    belief was ``spread``, ``unmatched_mass`` G_O, the posterior mass the gated step put on
    the nodes it did not match (0 for a full match), and ``outside`` the estimate of the
    full posterior's mass on them that stopped the candidate search."""

    nodes: np.ndarray | None
    spread: bool
    unmatched_mass: float
    outside: float = 0.0


def belief_nodes(node_mass: np.ndarray, config: GatingConfig) -> np.ndarray:
    """The nodes of predicted mass above ``config.mass``, at most ``config.belief_nodes``
    of them (the most probable), as sorted indices."""
    above = np.flatnonzero(node_mass > config.mass)
    if above.size > config.belief_nodes:
        top = np.argpartition(node_mass[above], above.size - config.belief_nodes)
        above = np.sort(above[top[above.size - config.belief_nodes:]])
    return above


def probe_strata(left: np.ndarray, per_stratum: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes to probe among the unmatched ones, ``left`` (U,) nearest the key first, and the
    weight of each: strata of doubling size [0, s), [s, 3s), [3s, 7s)… with s =
    ``per_stratum``, ``per_stratum`` nodes spread evenly over each, weighted by the
    stratum's size over its probes.  The strata follow the key ranking because the mass
    left out lies mostly just past the candidates: a uniform draw would miss it."""
    probes, weights = [], []
    lo, size = 0, per_stratum
    while lo < left.size:
        hi = min(left.size, lo + size)
        k = min(per_stratum, hi - lo)
        probes.append(left[lo + np.linspace(0, hi - lo - 1, k).astype(np.int64)])
        weights.append(np.full(k, (hi - lo) / k))
        lo, size = hi, 2 * size
    if not probes:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(probes), np.concatenate(weights)


def outside_mass(node_mass: np.ndarray, nodes: np.ndarray, log_lik: np.ndarray,
                 probes: np.ndarray, weights: np.ndarray) -> float:
    """An estimate of the posterior mass Σ_{n∉M} P'(n) OS(n) / Σ_n P'(n) OS(n) outside the
    matched nodes M = ``nodes`` (M,), whose log OS (up to a constant) is ``log_lik`` (M,):
    the stratified sum Σ_p w_p P'(p) OS(p) over the ``probes`` (positions in ``nodes`` of
    the nodes of :func:`probe_strata`, with their ``weights``)."""
    top = float(log_lik.max())
    joint = node_mass[nodes] * np.exp(log_lik - top)
    probed = np.zeros(nodes.size, bool)
    probed[probes] = True
    inside = float(joint[~probed].sum())
    out = float(np.sum(weights * joint[probes]))
    return out / (inside + out) if out > 0 else 0.0


def gated_match(node_mass: np.ndarray, key: np.ndarray, index: NodeIndex, scale: float,
                config: GatingConfig, match) -> tuple[np.ndarray, np.ndarray, bool, float]:
    """The nodes a step matches and their scores (module docstring).

    Args:
        node_mass: (N,) the predicted belief over the nodes.
        key: (K,) the reading's key.
        index: the key index of the map's views.
        scale: β, with log OS = β s.
        config: the gating settings.
        match: ``match(nodes) -> scores`` (M,) for sorted node indices (M,).

    Returns:
        (nodes (M,) sorted, their scores (M,), whether the belief was spread, the estimated
        outside mass of :func:`outside_mass` when the search stopped).
    """
    n = index.nodes
    gated = belief_nodes(node_mass, config)
    spread = float(node_mass[gated].sum()) < 1.0 - config.spread
    count = min(config.spread_candidates if spread else config.candidates, n)
    off_belief = n - gated.size
    nodes = np.zeros(0, np.int64)
    scores = np.zeros(0)
    while True:
        # the key ranking up to four times the candidates: the strata of the probes; the
        # nodes past it are one more stratum, probed evenly
        near = index.ranked(key, min(n, 4 * count))
        near = near[~np.isin(near, gated, assume_unique=True)]
        beyond = np.ones(n, bool)
        beyond[near] = beyond[gated] = False
        far = np.flatnonzero(beyond)
        probes, weights = probe_strata(near[count:], config.probes)
        if far.size:
            k = min(config.probes, far.size)
            probes = np.concatenate([probes, far[np.linspace(0, far.size - 1, k
                                                             ).astype(np.int64)]])
            weights = np.concatenate([weights, np.full(k, far.size / k)])
        wanted = np.union1d(np.union1d(gated, near[:count]), probes)
        new = np.setdiff1d(wanted, nodes, assume_unique=True)
        if new.size:
            nodes, at = np.unique(np.concatenate([nodes, new]), return_index=True)
            scores = np.concatenate([scores, np.asarray(match(new), dtype=float)])[at]
        outside = outside_mass(node_mass, nodes, scale * scores,
                               np.searchsorted(nodes, probes), weights)
        if outside <= config.tolerance or count >= min(config.max_candidates, off_belief):
            return nodes, scores, spread, outside
        count = min(config.growth * count, config.max_candidates, off_belief)


def gated_scores(n: int, nodes: np.ndarray, matched: np.ndarray) -> np.ndarray:
    """(N,) scores with ``matched`` (M,) at ``nodes`` (M,) and, at every other node, the
    lowest of the matched scores (module docstring)."""
    matched = np.asarray(matched, dtype=float)
    if matched.shape != nodes.shape or matched.size == 0:
        raise DomainError(f"gated_scores: {matched.shape} scores for {nodes.shape} nodes")
    out = np.full(n, float(matched.min()))
    out[nodes] = matched
    return out
