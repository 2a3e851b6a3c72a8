"""POMDP localization on a topological map, entropy-gated map update, loop closing.

The POMDP of paper 001 §III.B (thesis §6.3.3): states are the map's nodes, the action of a
step is the odometric distance d (metres) travelled since the previous fingerprint, the
observation is the fingerprint.  The belief update is

    SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s)

with, here,

* the observation function OS(o, s') = (1 / (1 + GA*(o, s')))^β: the thesis's
  fingerprint likelihood (global alignment with uncertainty, best over rotations), β = 1
  in the thesis; a larger β trusts one fingerprint more (see :class:`LocalizerConfig`).
  GA*(o, s') is the cost against the node's mean fingerprint and, by default, against a
  few of the readings the node was mapped from, whichever matches best
  (:func:`node_views`): a node covers up to 3 m, and one mean shows it from one spot;
* the transition T(s, d, s') of :class:`NodeMotion`: the robot leaves node s with
  probability p_s(d) = 1 − exp(−d / ℓ_s), ℓ_s being the distance the robot travelled in s
  while mapping it (its members × Δd), to one of its neighbours, weighted by how often
  the edge was travelled; with probability κ (the *kidnap mass*) it is anywhere
  (uniform).  κ keeps every node possible, which is what lets the belief recover from a
  kidnapping within a few steps instead of after the true node's mass has climbed back
  from 10⁻³⁰⁰.  With ``LocalizerConfig.phases`` and ``directed`` (what the mission uses)
  a state is a node, the neighbour it was entered from and the phase of the stay: the
  robot crosses a node before it leaves, and goes on rather than back.

Both terms are those of :mod:`programs.pomdp_localization`, the declarative program;
:class:`Localizer` evaluates them fast (numba alignment, sparse transition, the engine's
:func:`bayesprog.dynamic.filter_step` / ``filter_scan``).  The entropy of the belief
(nats) is reported at every step: low means confident, high means lost.

The map update of paper 001 §III.C (:func:`update_map`, :class:`UpdateConfig`) changes
the most probable node when the belief is confident, and returns a new map.  Loop closing
(§III.D, :func:`map_with_loops`, :class:`LoopConfig`) runs this localizer alongside the
mapper, with one more state for "the place being mapped now".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from bayesprog.dynamic import entropy, filter_scan, filter_step
from bayesprog.errors import DomainError, ZeroEvidenceError
from bayesprog.forms import Functional
from bayesprog.observations import LogLikelihoodObservation
from bayesprog.transitions import SparseTransition
from fingerprint_slam.alignment import EncodedReferences, best_rotation, encode_references
from fingerprint_slam.cost import CostModel, EncodedFingerprint
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.likelihood import alignment_log_likelihood
from fingerprint_slam.mapping import (
    MappingConfig,
    Segmenter,
    join_places,
    node_from_readings,
    odometric_travel,
)
from fingerprint_slam.stability import correspondence
from fingerprint_slam.topomap import MapEdge, MapNode, TopologicalMap, relative_pose

__all__ = [
    "Localizer",
    "LocalizerConfig",
    "NodeMotion",
    "NodeViews",
    "RunResult",
    "SlamResult",
    "StepResult",
    "UpdateConfig",
    "calibrate_sharpness",
    "map_with_loops",
    "node_extents",
    "node_motion",
    "node_views",
    "observation_log_likelihood",
    "observation_term",
    "relocalize",
    "transition_term",
    "truth_nodes",
    "truth_sets",
    "update_map",
    "update_node",
]


# --------------------------------------------------------------------------- the terms


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class NodeMotion:
    """The transition term P(X_t | X_{t−1}, D_t) over the motion states of a map (a pytree).

    A motion state x is a node (the thesis's POMDP), or with :func:`node_motion`'s
    ``phases`` and ``directed`` a node, the neighbour the robot entered it from and the
    phase of its stay.  ``node`` holds each state's node index; ``moves`` W(x, x'), where
    the robot goes when it leaves x (rows sum to one; a state without a way out stays);
    ``extent`` ℓ_x in metres; ``arrival`` a(x), where a kidnapped robot lands (1/N per node,
    shared by its states); ``kidnap`` κ.  States are ordered by node, then by the index of
    the neighbour entered from, then by phase.  With p_x(d) = 1 − exp(−d / ℓ_x):

        T(x, d, x') = (1 − κ) [(1 − p_x(d)) 1[x' = x] + p_x(d) W(x, x')] + κ a(x')
    """

    moves: SparseTransition
    extent: jax.Array
    kidnap: jax.Array
    node: jax.Array
    arrival: jax.Array

    @property
    def num_states(self) -> int:
        return self.moves.num_states

    @property
    def num_actions(self) -> int:
        return 1

    def _leave(self, distance: jax.Array) -> jax.Array:
        return 1.0 - jnp.exp(-jnp.abs(distance) / self.extent)

    def predict(self, belief: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_x belief[x] T(x, distance, x') for every x' (distance in metres)."""
        leave = self._leave(distance) * belief
        moved = belief - leave + self.moves.predict(leave, 0)
        return (1.0 - self.kidnap) * moved + self.kidnap * jnp.sum(belief) * self.arrival

    def pullback(self, values: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_{x'} T(x, distance, x') values[x'] for every x."""
        p = self._leave(distance)
        moved = (1.0 - p) * values + p * self.moves.pullback(values, 0)
        return (1.0 - self.kidnap) * moved + self.kidnap * jnp.sum(self.arrival * values)

    def matrix(self, distance: float) -> np.ndarray:
        """T(x, distance, x') as a dense (S, S) array (for checks on small maps)."""
        n = self.num_states
        return np.stack([np.asarray(self.predict(jnp.eye(n)[s], jnp.asarray(distance)))
                         for s in range(n)])

    def node_belief(self, belief: np.ndarray) -> np.ndarray:
        """P(node) from a belief over the motion states: (..., S) to (..., N)."""
        belief = np.asarray(belief, dtype=float)
        node = np.asarray(self.node)
        out = np.zeros((*belief.shape[:-1], int(node.max()) + 1))
        np.add.at(out, (..., node), belief)
        return out


def node_motion(
    topomap: TopologicalMap, delta_d: float = 0.15, kidnap: float = 0.01,
    min_extent: float = 0.5, phases: int = 1, directed: bool = False, u_turn: float = 0.05,
) -> NodeMotion:
    """The :class:`NodeMotion` of a map.

    ℓ_s = max(min_extent, members(s) · delta_d) metres; leaving s, the robot goes to a
    neighbour s' with W(s, s') ∝ the traversal counts of the edge; kidnap mass κ.

    ``phases`` k > 1 splits a node's stay into k phases of ℓ_s / k metres each (an Erlang
    stay of mean ℓ_s): the robot leaves a node after crossing it rather than with the same
    chance at every step, which keeps the belief from lagging a place behind in look-alike
    corridors.  ``directed``: a state also holds the neighbour the robot came from, and it
    goes on to another neighbour, back only with probability ``u_turn`` (a dead end sends
    it back).  The defaults are the thesis's POMDP: one state per node.
    """
    if not 0.0 <= kidnap < 1.0:
        raise DomainError(f"kidnap mass {kidnap!r} must lie in [0, 1)")
    if len(topomap) == 0:
        raise DomainError(f"map {topomap.name!r} has no nodes to localize in")
    if isinstance(phases, bool) or not isinstance(phases, int) or phases < 1:
        raise DomainError(f"phases = {phases!r}: must be an integer >= 1")
    if not 0.0 <= u_turn <= 1.0:
        raise DomainError(f"u_turn = {u_turn!r}: must lie in [0, 1]")
    n = len(topomap)
    weight = [dict() for _ in range(n)]
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        weight[a][b] = weight[a].get(b, 0) + e.traversals
        weight[b][a] = weight[b].get(a, 0) + e.traversals
    # heads: (node, the neighbour it was entered from, −1 for any)
    heads = [(s, p) for s in range(n)
             for p in (sorted(weight[s]) if directed and weight[s] else [-1])]
    first = {}
    for h, (s, p) in enumerate(heads):
        first.setdefault(s, {})[p] = h * phases
    src, dst, w = [], [], []
    for h, (s, came) in enumerate(heads):
        x = h * phases
        src += range(x, x + phases - 1)
        dst += range(x + 1, x + phases)
        w += [1.0] * (phases - 1)
        out = {t: float(c) for t, c in weight[s].items()}
        if came >= 0 and len(out) > 1:
            total = sum(c for t, c in out.items() if t != came)
            out = {t: u_turn if t == came else (1.0 - u_turn) * c / total
                   for t, c in out.items()}
        for t, c in out.items():
            if c > 0:
                src.append(x + phases - 1)
                dst.append(first[t][s] if directed else first[t][-1])
                w.append(c)
    states = len(heads) * phases
    moves = SparseTransition.from_edges(
        states, [(np.array(src, np.int64), np.array(dst, np.int64), np.array(w, float))])
    node = np.repeat([s for s, _ in heads], phases)
    per_node = np.bincount(node, minlength=n)
    dtype = jnp.result_type(float)
    extent = node_extents(topomap, delta_d, min_extent)[node] / phases
    return NodeMotion(moves, jnp.asarray(extent, dtype), jnp.asarray(kidnap, dtype),
                      jnp.asarray(node), jnp.asarray(1.0 / (n * per_node[node]), dtype))


def node_extents(topomap: TopologicalMap, delta_d: float, min_extent: float) -> np.ndarray:
    """ℓ_s = max(min_extent, members(s) · delta_d): metres the robot travelled in each node
    while mapping it, the mean distance before it leaves."""
    members = np.array([max(1, len(node.members)) for node in topomap.nodes], dtype=float)
    return np.maximum(min_extent, members * delta_d)


def observation_log_likelihood(costs: np.ndarray, sharpness: float = 1.0) -> np.ndarray:
    """log OS(o, s) = −β log(1 + GA*(o, fp_s)) for the best-rotation costs of every node."""
    return -float(sharpness) * np.log1p(np.asarray(costs, dtype=float))


def node_views(topomap: TopologicalMap, exemplars: int) -> tuple[list[Fingerprint], np.ndarray]:
    """The fingerprints each node is matched by, besides its mean: up to ``exemplars`` of the
    readings it was mapped from (its members), spread evenly along its run; with the state
    index of each.  Matching a place by its best view: a node is a run of up to 3 m of
    readings, and the readings at one end of it match the mean (the medoid's frame) less
    well than the next node's (on the office's localization drives, seed 0, the best mean
    is the right place for 87.5 % of the readings, the best of 5 members per node for
    93.2 %, the best of all members for 94.5 %)."""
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


@dataclass(frozen=True, eq=False)
class NodeViews:
    """The encoded references of a map's observation function: the mean fingerprints, and
    the member exemplars of :func:`node_views` with the state each belongs to."""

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


def transition_term(motion: NodeMotion) -> Functional:
    """P(S | S_prev D) of :mod:`programs.pomdp_localization` as a ``bp.Functional``:
    log T(s_prev, d, s), the dense matrix built in JAX from ``motion`` (small maps)."""
    n = motion.num_states

    def log_transition(s, s_prev, d):
        rows = jax.vmap(lambda e: motion.predict(e, jnp.asarray(d)))(jnp.eye(n))
        return jnp.log(rows[s_prev, s])

    return Functional(log_transition, name="T(s_prev, d, s) over the map's edges")


def observation_term(topomap: TopologicalMap, cost: CostModel,
                     sharpness: float = 1.0, exemplars: int | None = None,
                     states: np.ndarray | jax.Array | None = None) -> Functional:
    """P(Fp | S) of :mod:`programs.pomdp_localization` as a ``bp.Functional``:
    −β log(1 + GA*(fp, s)) by the JAX alignment kernel, GA*(fp, s) the best over the node's
    mean and ``exemplars`` members (:func:`node_views`; None: as many as a default
    :class:`Localizer` uses on this map, so that both give the same answer; 0: the mean
    only, the thesis's); encode the fingerprint with
    :func:`fingerprint_slam.likelihood.fingerprint_encoder` and the same ``cost``.
    ``states``: the node of every value of S when S ranges over motion states
    (:attr:`NodeMotion.node`) rather than nodes."""
    if exemplars is None:
        exemplars = LocalizerConfig().exemplars_for(len(topomap))
    views, owner = node_views(topomap, exemplars)
    n = len(topomap)
    base = alignment_log_likelihood([*topomap.means, *views], cost)
    owner = jnp.asarray(np.concatenate([np.arange(n), owner]))
    everything = jnp.arange(n + len(views))
    beta = float(sharpness)
    node_of = jnp.arange(n) if states is None else jnp.asarray(states)

    def log_os(encoded, s):
        per_view = base(encoded, everything)
        best = jax.ops.segment_max(per_view, owner, num_segments=n)
        return beta * best[node_of[jnp.asarray(s)]]

    return Functional(log_os, name=f"(1 / (1 + GA*))^{beta:g}")


def calibrate_sharpness(costs: np.ndarray, truth: np.ndarray,
                        bounds: tuple[float, float] = (0.1, 50.0)) -> float:
    """The β that makes OS a calibrated likelihood on labelled data.

    ``costs`` (T, N) are best-rotation costs of T fingerprints against the N nodes and
    ``truth`` (T,) their true nodes; β maximises Σ_t log softmax_s(−β log(1 + costs[t]))
    at the true node (the log score of the normalised OS), a 1-D bounded optimisation.
    A map of one node leaves β undetermined: 1 (the thesis's) is returned.
    """
    costs = np.log1p(np.asarray(costs, dtype=float))
    truth = np.asarray(truth, dtype=np.int64)
    if costs.ndim != 2 or truth.shape != (costs.shape[0],) or costs.shape[0] == 0:
        raise DomainError("calibrate_sharpness needs costs (T, N) and truth (T,), T > 0")
    if costs.shape[1] < 2:
        return 1.0  # one node: OS is constant over the states and β has no effect
    rows = np.arange(len(truth))

    def loss(beta: float) -> float:
        log_os = -beta * costs
        return float(-(log_os[rows, truth] - logsumexp(log_os, axis=1)).mean())

    return float(minimize_scalar(loss, bounds=bounds, method="bounded").x)


def _identity(params, encoded):
    del params
    return encoded


def relocalize(posterior: jax.Array, loglik: jax.Array, log_evidence: jax.Array,
               reset: float, mix: float, prior: jax.Array | None = None
               ) -> tuple[jax.Array, jax.Array]:
    """Sensor resetting: the posterior mixed with the observation alone when lost.

    The robot is lost when the best state explains the observation e^reset times better
    than the predicted belief does, log max_x OS(o, x) − log P(o | past) > ``reset``
    (a kidnapping, or a belief gone wrong); the posterior then becomes
    (1 − mix) · posterior + mix · OS · a / Σ OS · a, a = ``prior`` (uniform when None; a
    :class:`NodeMotion`'s ``arrival``, so that every node weighs the same however many
    states it has).  Returns (belief, lost).
    """
    top = jnp.max(loglik)
    lost = (top - log_evidence) > reset
    lik = jnp.exp(loglik - top)
    if prior is not None:
        lik = lik * prior
    mixed = (1.0 - mix) * posterior + mix * lik / jnp.sum(lik)
    return jnp.where(lost, mixed, posterior), lost


def _reset_step(motion, observation, belief, distance, loglik, reset, mix):
    posterior, log_ev, status = filter_step(motion, observation, belief, distance, loglik)
    posterior, lost = relocalize(posterior, loglik, log_ev, reset, mix, motion.arrival)
    return posterior, log_ev, status, lost


def _reset_scan(motion, observation, belief, distances, loglik, reset, mix):
    def body(b, x):
        d, ll = x
        posterior, log_ev, status, lost = _reset_step(motion, observation, b, d, ll, reset,
                                                      mix)
        return posterior, (posterior, log_ev, status, lost)

    _, out = jax.lax.scan(body, belief, (distances, loglik))
    return out


_step = jax.jit(filter_step, static_argnames=("predict", "observe"))
_scan = jax.jit(filter_scan, static_argnames=("observe_any", "keep_beliefs"))
_step_reset = jax.jit(_reset_step)
_scan_reset = jax.jit(_reset_scan)


# --------------------------------------------------------------------------- the localizer


@dataclass(frozen=True)
class LocalizerConfig:
    """Parameters of POMDP localization.

    sharpness β of the observation function (1 in the thesis); kidnap mass κ of the
    transition; delta_d: metres per mapping step (sets ℓ_s); min_extent ℓ_min in metres;
    confident: the entropy (nats) under which the belief is trusted (map update, loop
    closing, convergence); reset / reset_mix: sensor resetting (:func:`relocalize`) for
    kidnappings, None for the plain POMDP; exemplars: how many of a node's mapping readings
    it is matched by besides its mean (:func:`node_views`; 0: the mean only, the
    thesis's).  On the office mission (seed 0) 8 exemplars against 0 raised the success
    after convergence from 89.8 % to 97.2 % and the kidnappings recovered from 3/7 to 7/7.
    max_views bounds the alignments of one step, means included: a large map gets fewer
    exemplars per node (:meth:`exemplars_for`; a 1,000-node map 4, which keeps a step
    under 40 ms on two cores).  phases, directed, u_turn: the motion states of
    :func:`node_motion` (1, False: one state per node, the thesis's POMDP).
    """

    sharpness: float = 1.0
    kidnap: float = 0.01
    delta_d: float = 0.15
    min_extent: float = 0.5
    confident: float = 1.0
    reset: float | None = None
    reset_mix: float = 0.5
    exemplars: int = 8
    max_views: int = 5000
    phases: int = 1
    directed: bool = False
    u_turn: float = 0.05

    def exemplars_for(self, nodes: int) -> int:
        """Exemplars per node on a map of ``nodes`` nodes within ``max_views``."""
        return min(self.exemplars, max(0, (self.max_views - nodes) // max(nodes, 1)))

    def __post_init__(self) -> None:
        if not self.exemplars >= 0:
            raise DomainError(f"LocalizerConfig.exemplars = {self.exemplars!r}: must be >= 0")
        if not self.max_views >= 1:
            raise DomainError(f"LocalizerConfig.max_views = {self.max_views!r}: must be >= 1")
        if isinstance(self.phases, bool) or not isinstance(self.phases, int) or self.phases < 1:
            raise DomainError(f"LocalizerConfig.phases = {self.phases!r}: must be an integer "
                              ">= 1")
        if not 0.0 <= self.u_turn <= 1.0:
            raise DomainError(f"LocalizerConfig.u_turn = {self.u_turn!r}: must lie in [0, 1]")
        if not self.sharpness > 0:
            raise DomainError(f"LocalizerConfig.sharpness = {self.sharpness!r}: must be > 0")
        if not 0.0 <= self.kidnap < 1.0:
            raise DomainError(f"LocalizerConfig.kidnap = {self.kidnap!r}: must lie in [0, 1)")
        if not self.confident > 0:
            raise DomainError("LocalizerConfig.confident must be > 0 nats")
        if self.reset is not None and not self.reset > 0:
            raise DomainError("LocalizerConfig.reset must be > 0 nats or None")
        if not 0.0 < self.reset_mix <= 1.0:
            raise DomainError("LocalizerConfig.reset_mix must lie in (0, 1]")


class StepResult(NamedTuple):
    """One belief update: the posterior over nodes, its entropy (nats), the most probable
    node's index, the best-rotation costs against every node, log P(o | past) and the
    posterior over the motion states (the belief itself when a state is a node), which the
    next step starts from."""

    belief: np.ndarray
    entropy: float
    best: int
    costs: np.ndarray
    log_evidence: float
    state: np.ndarray


class RunResult(NamedTuple):
    """A localization run of T steps: beliefs over nodes (T, N), their entropies (T,) nats,
    argmax node indices (T,), best-rotation costs (T, N), log evidence (T,) and the last
    posterior over the motion states (S,)."""

    beliefs: np.ndarray
    entropy: np.ndarray
    best: np.ndarray
    costs: np.ndarray
    log_evidence: np.ndarray
    state: np.ndarray


@dataclass(frozen=True, eq=False)
class Localizer:
    """POMDP localization on ``topomap`` (see the module doc); beliefs are numpy vectors
    over the motion states (:class:`NodeMotion`; the map's nodes in order by default),
    passed in and returned (no hidden state); results give them over nodes too."""

    topomap: TopologicalMap
    cost: CostModel
    config: LocalizerConfig = LocalizerConfig()
    motion: NodeMotion = field(init=False)
    references: NodeViews = field(init=False)

    def __post_init__(self) -> None:
        c = self.config
        object.__setattr__(self, "motion", node_motion(
            self.topomap, c.delta_d, c.kidnap, c.min_extent, c.phases, c.directed, c.u_turn))
        object.__setattr__(self, "references", NodeViews.of(
            self.topomap, self.cost, c.exemplars_for(len(self.topomap))))

    @property
    def num_states(self) -> int:
        """Motion states of the belief (the nodes, unless ``phases`` or ``directed``)."""
        return self.motion.num_states

    def with_map(self, topomap: TopologicalMap) -> Localizer:
        """The localizer of an updated map with the same nodes, members and edges in the
        same order (after :func:`update_map`): the transition's edge layout and the encoded
        exemplars are reused, the node extents and the encoded means are rebuilt."""
        if (topomap.ids != self.topomap.ids or topomap.edges != self.topomap.edges
                or any(a.members is not b.members and a.members != b.members
                       for a, b in zip(topomap.nodes, self.topomap.nodes, strict=True))):
            return Localizer(topomap, self.cost, self.config)
        new = object.__new__(Localizer)
        c = self.config
        extent = node_extents(topomap, c.delta_d, c.min_extent)[np.asarray(self.motion.node)]
        extent = jnp.asarray(extent / c.phases, self.motion.extent.dtype)
        for name, value in (("topomap", topomap), ("cost", self.cost), ("config", c),
                            ("motion", replace(self.motion, extent=extent)),
                            ("references", self.references.with_means(topomap, self.cost))):
            object.__setattr__(new, name, value)
        return new

    def uniform(self) -> np.ndarray:
        """The belief of global localization: every node equally likely (over the motion
        states, each node's share split among its states)."""
        return np.asarray(self.motion.arrival, dtype=float)

    def costs(self, fingerprint: Fingerprint) -> np.ndarray:
        """GA*(o, s) at the best rotation of o and the best view of s (its mean or one of
        its exemplars), for every node s (dimensionless)."""
        return self.references.costs(fingerprint, self.cost)

    def _observation(self) -> LogLikelihoodObservation:
        return LogLikelihoodObservation(_identity, None, self.num_states)

    def step(self, belief: np.ndarray, distance: float | None,
             fingerprint: Fingerprint | None) -> StepResult:
        """SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s) for one step; ``distance`` None is a
        step without motion, ``fingerprint`` None one without observation."""
        belief = np.asarray(belief, dtype=float)
        if belief.shape != (self.num_states,):
            raise DomainError(f"belief must have {self.num_states} entries (the motion "
                              f"states), got {belief.shape}")
        n = len(self.topomap)
        costs = np.full(n, np.nan) if fingerprint is None else self.costs(fingerprint)
        loglik = (np.zeros(self.num_states) if fingerprint is None else
                  observation_log_likelihood(costs, self.config.sharpness)[self._node])
        d = jnp.asarray(0.0 if distance is None else float(distance))
        c = self.config
        if c.reset is not None and fingerprint is not None:
            posterior, log_ev, status, _ = _step_reset(
                self.motion, self._observation(), belief, d, loglik, c.reset, c.reset_mix)
        else:
            posterior, log_ev, status = _step(
                self.motion, self._observation(), belief, d, loglik,
                predict=distance is not None, observe=fingerprint is not None)
        if int(status) != 0:
            raise ZeroEvidenceError(
                "localization step: the fingerprint has probability zero under the belief",
                terms=("P(Fp | S)",))
        state = np.asarray(posterior)
        nodes = self.motion.node_belief(state)
        return StepResult(nodes, float(entropy(nodes)), int(np.argmax(nodes)), costs,
                          float(log_ev), state)

    @property
    def _node(self) -> np.ndarray:
        return np.asarray(self.motion.node)

    def run(self, distances: Sequence[float], fingerprints: Sequence[Fingerprint],
            belief: np.ndarray | None = None) -> RunResult:
        """The filter over a drive: step t moves ``distances[t]`` metres, then observes
        ``fingerprints[t]``; from ``belief`` (default uniform).  Alignments first (numba),
        then one ``lax.scan`` of the belief updates."""
        if len(distances) != len(fingerprints) or not len(fingerprints):
            raise DomainError(f"run needs one distance per fingerprint, got {len(distances)} "
                              f"and {len(fingerprints)}")
        costs = np.stack([self.costs(fp) for fp in fingerprints])
        loglik = observation_log_likelihood(costs, self.config.sharpness)[:, self._node]
        b0 = self.uniform() if belief is None else np.asarray(belief, dtype=float)
        steps = len(fingerprints)
        distances = jnp.asarray(np.asarray(distances, float))
        c = self.config
        if c.reset is not None:
            beliefs, log_ev, status, _ = _scan_reset(
                self.motion, self._observation(), b0, distances, loglik, c.reset, c.reset_mix)
            bad = np.flatnonzero(np.asarray(status) != 0)
            first_bad = bad[0] if bad.size else -1
        else:
            beliefs, log_ev, _, _, first_bad, _ = _scan(
                self.motion, self._observation(), b0, distances, np.ones(steps, bool), loglik,
                np.ones(steps, bool), observe_any=True, keep_beliefs=True)
        if int(first_bad) >= 0:
            raise ZeroEvidenceError(f"localization step {int(first_bad)}: the fingerprint has "
                                    "probability zero under the belief", terms=("P(Fp | S)",))
        states = np.asarray(beliefs)
        beliefs = self.motion.node_belief(states)
        return RunResult(beliefs, np.asarray(entropy(beliefs)), beliefs.argmax(axis=1), costs,
                         np.asarray(log_ev), states[-1])


# --------------------------------------------------------------------------- map update


@dataclass(frozen=True)
class UpdateConfig:
    """The entropy-gated map update of paper 001 §III.C (thesis §6.3.5).

    confident: the map is updated only when the belief's entropy is below this (nats);
    laser_weight / camera_weight / none_weight: the weight w of a new observation in the
    average u' = (1 − w) u_map + w u_obs of a re-observed feature's uncertainty, by the
    sensor of the feature (laser above camera: its extraction is more robust; ``f``
    counts as laser, ``n`` as none); a new feature enters with u = w u_obs, as if averaged
    with an absent one; decay: how much certainty an expected feature that is not seen
    loses per update; delete_below: features whose certainty falls under it are deleted;
    max_cost: only an observation that matches the node's mean fingerprint within this
    GA* updates it, so that a node is updated with views of the place its mean shows (a
    node mapped over a long corridor would otherwise gather every view's features and end
    up matching everything).  The node's members stay the readings it was mapped from
    (they measure its extent).

    The defaults are gentle, and were chosen on the paths of a calibration seed of the
    office (not a reported one): with the first guess (weights 0.6 / 0.3 / 0.3, decay
    0.05) updating cost 7 points of localization success (89 % against 96 % without
    update); with these it costs none (96 %).  A new camera feature then enters under
    ``delete_below`` and is dropped at once: only new laser features (w u ≥ 0.2) join a
    map fingerprint, the camera's being the less robust (paper 001).
    """

    confident: float = 1.0
    laser_weight: float = 0.3
    camera_weight: float = 0.1
    none_weight: float = 0.1
    decay: float = 0.02
    delete_below: float = 0.2
    max_cost: float = 2.0

    def __post_init__(self) -> None:
        for name in ("laser_weight", "camera_weight", "none_weight", "decay", "delete_below"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise DomainError(f"UpdateConfig.{name} = {value!r}: must lie in [0, 1]")
        if not self.confident > 0:
            raise DomainError("UpdateConfig.confident must be > 0 nats")
        if not self.max_cost >= 0:
            raise DomainError("UpdateConfig.max_cost must be >= 0")

    def weight(self, sensor: str) -> float:
        """The weight w of a new observation of a feature from ``sensor``."""
        if sensor in ("laser", "both"):
            return self.laser_weight
        return self.camera_weight if sensor == "camera" else self.none_weight


def update_node(node: MapNode, observed: Fingerprint, cost: CostModel,
                config: UpdateConfig = UpdateConfig()) -> MapNode:
    """The node after ``observed`` was taken in it (see :class:`UpdateConfig`).

    The observation is brought into the node's frame by :func:`~fingerprint_slam.
    stability.correspondence`; a re-observed feature gets its certainty averaged, its
    bearing moved by 1/(views + 1) of the difference and one more vote; an unseen one loses
    ``decay``; an unmatched observed feature is added; features under ``delete_below`` are
    removed (the most certain one always stays).  Returns a new node (nothing is
    mutated).
    """
    found = correspondence(node.mean, observed, cost)
    obs = observed.features
    matched = dict(found.pairs)
    rows: list[tuple[Feature, int]] = []
    for k, f in enumerate(node.mean.features):
        if k in matched:
            o = obs[matched[k]]
            w = config.weight(f.sensor)
            u = (1.0 - w) * f.uncertainty + w * o.uncertainty
            angle = f.angle + wrap_angle(o.angle + found.offset - f.angle) / (node.views + 1)
            rows.append((Feature(f.symbol, angle, u, f.sensor), node.counts[k] + 1))
        else:
            u = max(0.0, f.uncertainty - config.decay)
            rows.append((Feature(f.symbol, f.angle, u, f.sensor), node.counts[k]))
    for j in found.new:
        o = obs[j]
        rows.append((Feature(o.symbol, o.angle + found.offset,
                             config.weight(o.sensor) * o.uncertainty, o.sensor), 1))
    kept = [r for r in rows if r[0].uncertainty >= config.delete_below]
    if not kept:
        kept = [max(rows, key=lambda r: r[0].uncertainty)]
    kept.sort(key=lambda r: r[0].angle)
    return replace(node, mean=Fingerprint(tuple(f for f, _ in kept)),
                   counts=tuple(c for _, c in kept), views=node.views + 1)


def update_map(topomap: TopologicalMap, belief: np.ndarray, observed: Fingerprint,
               cost: CostModel, config: UpdateConfig = UpdateConfig(),
               costs: np.ndarray | None = None) -> tuple[TopologicalMap, int | None]:
    """The map after an observation, gated by the belief's entropy (paper 001 §III.C).

    When H(belief) < ``config.confident`` and the observation matches the most probable
    node within ``config.max_cost``, that node is updated with ``observed``
    (:func:`update_node`) and its state index returned; otherwise the map is returned
    unchanged with None: the robot keeps localizing to reduce its entropy.  With the
    step's matching ``costs`` (GA* against every node), the observation must also match
    the most probable node best: near a place boundary the belief lags the robot by a
    step or two, and a node updated with its neighbour's view comes to look like it (on
    the office mission, seed 0: success 98.6 % with this agreement, 97.7 % without, 98.4 %
    with no update at all).
    """
    belief = np.asarray(belief, dtype=float)
    if belief.shape != (len(topomap),):
        raise DomainError(f"belief must have {len(topomap)} entries, got {belief.shape}")
    if float(entropy(belief)) >= config.confident:
        return topomap, None
    best = int(np.argmax(belief))
    if costs is not None:
        costs = np.asarray(costs, dtype=float)
        if costs.shape != belief.shape:
            raise DomainError(f"costs must have {len(topomap)} entries, got {costs.shape}")
        if int(np.argmin(costs)) != best:
            return topomap, None
    node = _matching_update(topomap.nodes[best], observed, cost, config)
    if node is None:
        return topomap, None
    return topomap.replace_node(node), best


def _matching_update(node: MapNode, observed: Fingerprint, cost: CostModel,
                     config: UpdateConfig) -> MapNode | None:
    """:func:`update_node` if ``observed`` matches the node within ``config.max_cost``."""
    if best_rotation(observed, [node.mean], cost)[0][0] > config.max_cost:
        return None
    return update_node(node, observed, cost, config)


def truth_nodes(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
                true_xy: np.ndarray) -> np.ndarray:
    """The true node of each position (x, y metres): the node owning the member fingerprint
    taken nearest to it while mapping (state indices).  ``member_xy`` (M, 2) and
    ``member_node`` (M,) give every member's true position and node id."""
    return truth_sets(topomap, member_xy, member_node, true_xy, 0.0).argmax(axis=1)


def truth_sets(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
               true_xy: np.ndarray, tolerance: float = 0.75) -> np.ndarray:
    """(T, N) booleans: the nodes that are the robot's place at each true position.

    A node is when one of its mapping readings lies within ``tolerance`` metres of the
    nearest reading's distance: the nearest node always, and besides the nodes whose
    readings pass as close, give or take ``tolerance`` (the neighbour across a place
    boundary, a node mapped twice over the same place).  ``tolerance=0``: the nearest
    node only.
    """
    member_xy = np.asarray(member_xy, dtype=float)
    index = np.array([topomap.index(int(i)) for i in member_node])
    out = np.zeros((len(true_xy), len(topomap)), dtype=bool)
    for k, p in enumerate(np.asarray(true_xy, dtype=float)):
        d = np.hypot(*(member_xy - p[:2]).T)
        if tolerance > 0:
            out[k, index[d <= d.min() + tolerance]] = True
        else:
            out[k, index[np.argmin(d)]] = True
    return out


# --------------------------------------------------------------------------- loop closing


@dataclass(frozen=True)
class LoopConfig:
    """Mapping with loop closing by the localizer (paper 001 §III.D, thesis §6.3.6).

    While mapping, the belief is over the committed nodes and one more state, NEW: "the
    robot is in the place being mapped now".  NEW's observation function is the constant
    (1 / (1 + reference_cost))^β, the match a place has with its own mean (a revisited
    old node must match better than that to win); the last committed nodes within
    ``recent`` metres of travel share NEW's likelihood (they are the new chain, not loop
    candidates).  A mapped node is left into unmapped space with weight ``frontier``
    against one traversal of each of its edges; a robot in unmapped space arrives in a
    mapped place at ``arrive`` per metre, in one whose odometric position agrees with the
    robot's dead-reckoned one: weighted by exp(−d² / 2σ²), σ = ``gate`` + ``drift`` × the
    metres travelled since the node was last seen (``gate`` None: uniformly, a loop may
    close anywhere, as in paper 001).  The same weight multiplies an old node's
    likelihood (the dead-reckoned position is an observation too) and spreads the kidnap
    mass κ.  The gate is ours: on the office exploration two parallel corridors 19 m apart
    look alike and the ungated filter merged one into the other, while the dead-reckoning
    error stays under 2 m over 270 m of travel.

    The belief *splits* when the old nodes gain at least ``split`` of it: the mapper is
    turned off and both hypotheses, NEW and the old nodes, are followed.  The old one wins
    when the old nodes hold ``resolve`` of the mass for ``confirm`` steps and its peak has
    moved ``moves`` times in a row, each time to a node at most ``hops`` edges from the
    last (two peaks that move together: one similar view is not a loop), and the peak
    with its neighbours holds ``concentration`` of the old nodes' belief (one place, not
    several look-alikes): the loop is closed, the nodes created since the old nodes began
    to gain belief are merged into the old nodes the belief tracked them to, the old nodes
    are updated with the revisit's readings (:func:`update_map`), and the robot follows
    the map until NEW wins again.
    NEW wins the same way, or the split lasts ``patience`` metres without the old peak
    moving: an alias, the mapper resumes on the buffered readings.

    At the end, nodes whose readings come within ``join`` metres of each other in the
    odometric frame, or follow each other, are joined by an edge
    (:func:`~fingerprint_slam.mapping.join_places`; None: not).  On the office mission
    (seed 0) a radius of 0.5–1 m joined the dead-end copies of the central crossing to it,
    1.5 m joined places that are not adjacent and cost 16 steps of localization.
    """

    reference_cost: float = 1.5
    recent: float = 2.0
    frontier: float = 1.0
    arrive: float = 0.02
    split: float = 0.15
    resolve: float = 0.9
    confirm: int = 3
    patience: float = 6.0
    moves: int = 1
    hops: int = 3
    concentration: float = 0.9
    gate: float | None = 1.5
    drift: float = 0.03
    join: float | None = 0.75

    def __post_init__(self) -> None:
        if self.join is not None and not self.join >= 0:
            raise DomainError(f"LoopConfig.join = {self.join!r}: must be >= 0 metres or None")
        if not self.reference_cost >= 0:
            raise DomainError("LoopConfig.reference_cost must be >= 0")
        if not 0 < self.split < self.resolve < 1:
            raise DomainError("LoopConfig needs 0 < split < resolve < 1")
        if not 0 <= self.concentration <= 1:
            raise DomainError("LoopConfig.concentration must lie in [0, 1]")
        if self.gate is not None and not (self.gate > 0 and self.drift >= 0):
            raise DomainError("LoopConfig: gate must be > 0 metres (or None), drift >= 0")
        if self.hops < 1:
            raise DomainError("LoopConfig.hops must be at least 1")
        if self.confirm < 1 or self.moves < 0 or min(self.recent, self.frontier, self.arrive,
                                                       self.patience) < 0:
            raise DomainError("LoopConfig: confirm >= 1 and recent, frontier, arrive, "
                              "patience >= 0")


@dataclass(frozen=True)
class LoopEvent:
    """A closed loop: at ``step``; the old nodes had been gaining belief since ``start``,
    and the nodes mapped since were merged: ``merged`` lists (new id, old id) pairs; the
    robot was found in old node ``into``."""

    step: int
    start: int
    merged: tuple[tuple[int, int], ...]
    into: int


class SlamResult(NamedTuple):
    """Mapping with loop closing over a drive of T readings.

    ``topomap``: the final map; ``assignment`` (T,): the node id each reading ended in;
    ``events``: the closed loops; ``mode`` (T,): 0 mapping, 1 split (mapper off), 2 in a
    mapped place; ``new_mass`` (T,): the belief of NEW; ``entropy`` (T,) nats;
    ``snapshots``: (step, map after that step) for the steps asked for (the map as it
    grows).
    """

    topomap: TopologicalMap
    assignment: np.ndarray
    events: tuple[LoopEvent, ...]
    mode: np.ndarray
    new_mass: np.ndarray
    entropy: np.ndarray
    snapshots: tuple[tuple[int, TopologicalMap], ...] = ()


_MAPPING, _SPLIT, _TRACKING = 0, 1, 2


def _within_hops(topomap: TopologicalMap, node: int, hops: int) -> set[int]:
    """The node ids at most ``hops`` edges from ``node`` (itself included)."""
    reached, frontier = {node}, {node}
    for _ in range(hops):
        frontier = {m for k in frontier for m in topomap.neighbours(k)} - reached
        reached |= frontier
    return reached


def _slam_transition(topomap: TopologicalMap, extent: np.ndarray, distance: float,
                     kidnap: float, loop: LoopConfig, arrival: np.ndarray,
                     consistent: np.ndarray) -> np.ndarray:
    """T over [mapped nodes, NEW] for one step of ``distance`` metres (dense, small maps).

    ``arrival`` (N,) weighs the mapped nodes a robot in unmapped space may arrive in (0
    for the recent ones), ``consistent`` (N + 1,) where the odometry allows the robot to
    be: the kidnap mass κ is spread by it (a robot that maps is not carried away, and a
    look-alike place across the building gains nothing from κ)."""
    n = len(topomap)
    T = np.zeros((n + 1, n + 1))
    leave = 1.0 - np.exp(-abs(distance) / extent)
    weights = np.zeros((n, n))
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        weights[a, b] += e.traversals
        weights[b, a] += e.traversals
    total = weights.sum(axis=1) + loop.frontier
    T[:n, :n] = leave[:, None] * weights / total[:, None]
    T[np.arange(n), np.arange(n)] += 1.0 - leave
    T[:n, n] = leave * loop.frontier / total
    arrive = 1.0 - math.exp(-loop.arrive * abs(distance))
    if arrival.any():
        # spread over the consistent candidates; less in all when none is consistent
        T[n, :n] = arrive * arrival / max(arrival.sum(), 1.0)
    T[n, n] = 1.0 - T[n, :n].sum()
    return (1.0 - kidnap) * T + kidnap * consistent / consistent.sum()


class _Slam:
    """The state of mapping with loop closing (mutable; used by :func:`map_with_loops`)."""

    def __init__(self, cost, mapping, localizer, loop, update, name, fingerprints, odometry,
                 true_poses, labels):
        self.cost, self.mapping, self.loc, self.loop, self.update = (
            cost, mapping, localizer, loop, update)
        self.fps, self.odometry = fingerprints, odometry
        self.travelled = odometric_travel(odometry)
        self.true_poses, self.labels = true_poses, labels
        self.map = TopologicalMap((), (), name, {"theta": mapping.theta,
                                                 "delta_d": mapping.delta_d})
        self.segmenter = Segmenter(cost, mapping)
        self.open: list[int] = []  # reading indices of the place being mapped
        self.previous: int | None = None  # committed node the open place follows
        self.at: dict[int, float] = {}  # travel (metres) at each node's medoid
        self.last_seen: dict[int, float] = {}  # travel at each node's last reading
        self.belief = np.ones(1)  # [mapped nodes..., NEW]
        self.mode = _MAPPING
        self.split_at = -1  # step at which the belief split
        self.old_path: list[int] = []  # old nodes the old peak moved through since
        self.pending: list[int] = []  # readings taken while the mapper is off
        self.rise = 0  # first step of the current rise of the old nodes' mass
        self.old_streak = self.new_streak = 0  # steps a hypothesis held `resolve`
        self.owner: dict[int, int] = {}  # reading -> node id, for committed readings
        self.tracked: dict[int, int | None] = {}  # reading -> most probable old node
        self.events: list[LoopEvent] = []
        self.candidates = np.zeros(0)  # 1 for the mapped nodes that may close a loop
        self._views: NodeViews | None = None
        self._views_ids: tuple[int, ...] = ()

    def commit(self) -> None:
        """Make the open place a node joined to the previous one."""
        idx = self.open
        node_id = self.map.next_id
        node, medoid = node_from_readings(
            node_id, [self.fps[i] for i in idx], self.odometry[idx], self.cost,
            None if self.true_poses is None else self.true_poses[idx],
            None if self.labels is None else [self.labels[i] for i in idx])
        self.map = self.map.add_node(node)
        at = float(self.travelled[idx[medoid]])
        if self.previous is not None and self.previous in self.map:
            prev = self.map.node(self.previous)
            dx, dy, dth = relative_pose(prev.pose, node.pose)
            length = max(abs(at - self.at[self.previous]), math.hypot(dx, dy))
            self.map = self.map.add_edge(MapEdge(self.previous, node_id, dx, dy, dth, length))
        self.at[node_id] = at
        self.last_seen[node_id] = float(self.travelled[idx[-1]])
        for i in idx:
            self.owner[i] = node_id
        # the robot is in the next place, still NEW: the committed node starts with no mass,
        # and is recent (not a loop candidate)
        self.belief = np.concatenate([self.belief[:-1], [0.0], self.belief[-1:]])
        self.candidates = np.append(self.candidates, 0.0)
        self.previous = node_id
        self.open = []

    def extent(self) -> np.ndarray:
        return node_extents(self.map, self.loc.delta_d, self.loc.min_extent)

    def views(self) -> NodeViews:
        """The map's encoded views: exemplars re-encoded when nodes come or go, means at
        every step (tracking updates them)."""
        if self._views is None or self._views_ids != self.map.ids:
            self._views = NodeViews.of(self.map, self.cost,
                                       self.loc.exemplars_for(len(self.map)))
            self._views_ids = self.map.ids
        else:
            self._views = self._views.with_means(self.map, self.cost)
        return self._views

    def consistency(self, t: int) -> np.ndarray:
        """(N,) how well each node's odometric position agrees with the robot's:
        exp(−d² / 2σ²), σ = ``gate`` + ``drift`` × the travel since the node was last seen
        (the dead-reckoning error grows with it); ones without a gate."""
        loop, n = self.loop, len(self.map)
        if loop.gate is None or not n:
            return np.ones(n)
        here = float(self.travelled[t])
        xy = np.array([node.pose[:2] for node in self.map.nodes])
        since = np.array([here - self.last_seen[node.id] for node in self.map.nodes])
        d = np.hypot(*(xy - self.odometry[t, :2]).T)
        return np.exp(-0.5 * (d / (loop.gate + loop.drift * since)) ** 2)

    def filter(self, t: int, distance: float) -> None:
        n = len(self.map)
        here = float(self.travelled[t])
        recent = np.array([here - self.last_seen[node.id] < self.loop.recent
                           for node in self.map.nodes], dtype=bool)
        candidates = (~recent).astype(float)
        consistent = self.consistency(t)
        T = _slam_transition(self.map, self.extent(), distance, self.loc.kidnap, self.loop,
                             candidates * consistent, np.append(consistent, 1.0))
        predicted = self.belief @ T
        log_ref = -self.loc.sharpness * math.log1p(self.loop.reference_cost)
        loglik = np.full(n + 1, log_ref)
        if n:
            costs = self.views().costs(self.fps[t], self.cost)
            # the dead-reckoned position is an observation too: an old node far from it
            # is unlikely whatever its fingerprint looks like
            seen = (observation_log_likelihood(costs, self.loc.sharpness)
                    + np.log(np.maximum(consistent, 1e-300)))
            loglik[:n] = np.where(recent, log_ref, seen)
        post = predicted * np.exp(loglik - loglik.max())
        self.belief = post / post.sum()
        self.candidates = candidates

    def old_mass(self) -> float:
        return float(self.belief[:-1] @ self.candidates) if len(self.map) else 0.0

    def concentrated(self, peak: int) -> float:
        """The share of the old nodes' belief held by ``peak`` and its neighbours."""
        near = [self.map.index(n) for n in (peak, *self.map.neighbours(peak))]
        return float(self.belief[near].sum()) / max(self.old_mass(), 1e-300)

    def old_peak(self) -> int:
        return int(np.argmax(self.belief[:-1] * self.candidates))

    def close(self, t: int) -> None:
        """The old hypothesis won: merge what was mapped since the belief began to move to
        the old nodes, and follow the map from the old node the robot is in."""
        self.pending.append(t)
        into = self.map.nodes[self.old_peak()].id
        start = min(self.rise, t)
        committed_after = {}
        for i, o in self.owner.items():
            committed_after.setdefault(o, []).append(i)
        new_ids = [nid for nid, steps in committed_after.items()
                   if min(steps) >= start and nid != into]
        merged = []
        for nid in new_ids:
            votes = [self.tracked[i] for i in committed_after[nid]
                     if self.tracked.get(i) is not None and self.tracked[i] not in new_ids]
            merged.append((nid, max(dict.fromkeys(votes), key=votes.count) if votes else into))
        for nid, target in merged:
            mass = self.belief[self.map.index(nid)]
            node = self.map.node(target)
            for fp in self.map.node(nid).members:
                node = _matching_update(node, fp, self.cost, self.update) or node
            self.belief = np.delete(self.belief, self.map.index(nid))
            self.candidates = np.delete(self.candidates, self.map.index(nid))
            self.map = self.map.merge(target, nid, node)
            self.belief[self.map.index(target)] += mass
            for i in committed_after[nid]:
                self.owner[i] = target
            if self.previous == nid:
                self.previous = target
        # readings from before the loop began (the open place's, and those held while the
        # belief was split, if the old nodes' mass fell back and rose again) are a place
        # of their own
        held = sorted({*self.open, *self.pending})
        before = [i for i in held if i < start]
        after = [i for i in held if i >= start]
        if before:
            self.open = before
            self.commit()
        self.open, self.pending = [], []
        first = into
        for i in after:
            target = self.tracked.get(i)
            target = target if target is not None and target in self.map else into
            first = target if i == after[0] else first
            node = self.map.node(target)
            self.map = self.map.replace_node(
                _matching_update(node, self.fps[i], self.cost, self.update) or node)
            self.owner[i] = target
        if self.previous is not None and self.previous in self.map and self.previous != first:
            # the edge that closes the loop: the last new place to the first old one
            a, b = self.map.node(self.previous), self.map.node(first)
            dx, dy, dth = relative_pose(a.pose, b.pose)
            length = max(abs(self.at[first] - self.at[self.previous]), math.hypot(dx, dy))
            self.map = self.map.add_edge(MapEdge(a.id, b.id, dx, dy, dth, length))
        self.belief[self.map.index(into)] += self.belief[-1]
        self.belief[-1] = 0.0
        self.belief /= self.belief.sum()
        self.previous = into
        self.events.append(LoopEvent(t, start, tuple(merged), into))
        self.mode, self.old_streak, self.new_streak = _TRACKING, 0, 0

    def push_mapper(self, t: int) -> None:
        """The mapper's turn: ``t`` joins the open place or opens the next one (with the
        readings the segmenter held back while confirming the change)."""
        opened = self.segmenter.push(self.fps[t], self.odometry[t, :2])
        if opened:
            cut = len(self.open) - (opened - 1)
            carried = self.open[cut:]
            self.open = self.open[:cut]
            if self.open:
                self.commit()
            self.open = carried
        self.open.append(t)

    def step(self, t: int, distance: float) -> None:
        self.filter(t, distance)
        old, new = self.old_mass(), float(self.belief[-1])
        peak = self.map.nodes[self.old_peak()].id if len(self.map) else None
        self.tracked[t] = peak
        loop = self.loop
        self.old_streak = self.old_streak + 1 if old >= loop.resolve else 0
        self.new_streak = self.new_streak + 1 if new >= loop.resolve else 0
        if old < 0.5 * loop.split:
            self.rise = t + 1  # the old nodes hold (almost) nothing: no loop under way
        if self.mode == _TRACKING:
            if self.new_streak >= loop.confirm:
                # back into unmapped space: a new place follows the node last tracked
                self.mode = _MAPPING
                self.previous = self.tracked.get(t - loop.confirm) or self.previous
                self.segmenter.restart([])
                self.push_mapper(t)
                return
            old_belief = self.belief[:-1] / max(self.belief[:-1].sum(), 1e-300)
            self.map = update_map(self.map, old_belief, self.fps[t], self.cost, self.update)[0]
            self.owner[t] = peak
            return
        if self.mode == _MAPPING:
            if peak is not None and old >= loop.split:
                # the belief moved (in part) to the old nodes: the mapper is off, both
                # hypotheses are followed
                self.mode, self.split_at, self.old_path = _SPLIT, t, [peak]
                self.pending.append(t)
                return
            self.push_mapper(t)
            return
        self.pending.append(t)
        if peak != self.old_path[-1]:
            # the old peak moved: a few edges along the map it moves with the robot (look-
            # alike nodes of one corridor make it skip one), else it restarts
            near = _within_hops(self.map, self.old_path[-1], loop.hops)
            self.old_path = [*self.old_path, peak] if peak in near else [peak]
        if (self.old_streak >= loop.confirm and len(self.old_path) > loop.moves
                and self.concentrated(peak) >= loop.concentration):
            self.close(t)
            return
        travelled = float(self.travelled[t] - self.travelled[self.split_at])
        if self.new_streak >= loop.confirm or travelled > loop.patience:
            # an alias (or a hypothesis that never moved): the mapper catches up
            self.mode = _MAPPING
            buffered, self.pending = self.pending, []
            for i in buffered:
                self.push_mapper(i)


def map_with_loops(
    fingerprints: Sequence[Fingerprint],
    odometry: np.ndarray,
    cost: CostModel,
    mapping=None,
    localizer: LocalizerConfig = LocalizerConfig(),
    loop: LoopConfig = LoopConfig(),
    update: UpdateConfig = UpdateConfig(),
    *,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
    name: str = "map",
    progress=None,
    snapshots: Sequence[int] = (),
) -> SlamResult:
    """Topological SLAM over a drive: automatic mapping (§6.3.1.2) with the POMDP running
    alongside, which closes loops (see :class:`LoopConfig`) and updates revisited nodes.

    ``fingerprints[t]`` was taken at odometric pose ``odometry[t]`` (x, y metres, θ
    radians), sampled every Δd; ``mapping`` is a
    :class:`~fingerprint_slam.mapping.MappingConfig` (default: its defaults); ground truth
    (``true_poses``, ``labels``) is only carried into the nodes for evaluation;
    ``snapshots`` lists steps after which the map is kept (committed nodes only).
    """
    fingerprints = list(fingerprints)
    odometry = np.asarray(odometry, dtype=float)
    if not fingerprints or odometry.shape != (len(fingerprints), 3):
        raise DomainError(f"map_with_loops needs (T, 3) odometric poses for T > 0 "
                          f"fingerprints, got {len(fingerprints)} and {odometry.shape}")
    slam = _Slam(cost, mapping or MappingConfig(), localizer, loop, update, name, fingerprints,
                 odometry, None if true_poses is None else np.asarray(true_poses, dtype=float),
                 labels)
    steps = len(fingerprints)
    mode, new_mass, ent = np.zeros(steps, np.int8), np.zeros(steps), np.zeros(steps)
    keep, kept = {int(k) for k in snapshots}, []
    for t in range(steps):
        distance = float(slam.travelled[t] - slam.travelled[t - 1]) if t else 0.0
        slam.step(t, distance)
        mode[t], new_mass[t] = slam.mode, slam.belief[-1]
        ent[t] = float(entropy(slam.belief))
        if t in keep:
            kept.append((t, slam.map))
        if progress is not None:
            progress.update(1)
    slam.open += slam.pending
    if slam.open:
        slam.commit()
    assignment = np.array([slam.owner[t] for t in range(steps)], dtype=np.int64)
    if loop.join is not None:
        slam.map = join_places(slam.map, assignment, odometry, loop.join)
    return SlamResult(slam.map, assignment, tuple(slam.events), mode, new_mass, ent,
                      tuple(kept))
