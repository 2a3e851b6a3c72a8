"""POMDP localization on a topological map, entropy-gated map update, loop closing.

The POMDP of paper 001 §III.B (thesis §6.3.3): states are the map's nodes, the action of a
step is the odometric distance d (metres) travelled since the previous fingerprint, the
observation is the fingerprint.  The belief update is

    SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s)

with, here,

* the observation function OS(o, s') = (1 / (1 + GA*(o, fp_s')))^β: the thesis's
  fingerprint likelihood (global alignment with uncertainty, best over rotations, against
  the node's mean fingerprint), β = 1 in the thesis; a larger β trusts one fingerprint
  more (see :class:`LocalizerConfig`);
* the transition T(s, d, s') of :class:`NodeMotion`: the robot leaves node s with
  probability p_s(d) = 1 − exp(−d / ℓ_s), ℓ_s being the distance the robot travelled in s
  while mapping it (its members × Δd), to one of its neighbours, weighted by how often
  the edge was travelled; with probability κ (the *kidnap mass*) it is anywhere
  (uniform).  κ keeps every node possible, which is what lets the belief recover from a
  kidnapping within a few steps instead of after the true node's mass has climbed back
  from 10⁻³⁰⁰.

Both terms are those of :mod:`programs.pomdp_localization`, the declarative program;
this module evaluates them fast (numba alignment, sparse transition, the engine's
:func:`bayesprog.dynamic.filter_step` / ``filter_scan``).  The entropy of the belief
(nats) is reported at every step: low means confident, high means lost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.dynamic import entropy, filter_scan, filter_step
from bayesprog.errors import DomainError, ZeroEvidenceError
from bayesprog.observations import LogLikelihoodObservation
from bayesprog.transitions import SparseTransition
from fingerprint_slam.alignment import EncodedReferences, best_rotation, encode_references
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Fingerprint
from fingerprint_slam.topomap import TopologicalMap

__all__ = [
    "Localizer",
    "LocalizerConfig",
    "NodeMotion",
    "RunResult",
    "StepResult",
    "calibrate_sharpness",
    "node_motion",
    "observation_log_likelihood",
    "observation_term",
    "transition_term",
    "truth_nodes",
]


# --------------------------------------------------------------------------- the terms


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class NodeMotion:
    """The transition term P(S_t | S_{t−1}, D_t) over the nodes of a map (a JAX pytree).

    ``moves`` holds W(s, s'), the probability of going to neighbour s' when leaving s
    (rows sum to one; a node without neighbours stays); ``extent`` ℓ_s in metres;
    ``kidnap`` κ.  With p_s(d) = 1 − exp(−d / ℓ_s):

        T(s, d, s') = (1 − κ) [(1 − p_s(d)) 1[s' = s] + p_s(d) W(s, s')] + κ / N
    """

    moves: SparseTransition
    extent: jax.Array
    kidnap: jax.Array

    @property
    def num_states(self) -> int:
        return self.moves.num_states

    @property
    def num_actions(self) -> int:
        return 1

    def _leave(self, distance: jax.Array) -> jax.Array:
        return 1.0 - jnp.exp(-jnp.abs(distance) / self.extent)

    def predict(self, belief: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_s belief[s] T(s, distance, s') for every s' (distance in metres)."""
        leave = self._leave(distance) * belief
        moved = belief - leave + self.moves.predict(leave, 0)
        return (1.0 - self.kidnap) * moved + self.kidnap * jnp.sum(belief) / belief.shape[0]

    def pullback(self, values: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_{s'} T(s, distance, s') values[s'] for every s."""
        p = self._leave(distance)
        moved = (1.0 - p) * values + p * self.moves.pullback(values, 0)
        return (1.0 - self.kidnap) * moved + self.kidnap * jnp.mean(values)

    def matrix(self, distance: float) -> np.ndarray:
        """T(s, distance, s') as a dense (N, N) array (for checks on small maps)."""
        n = self.num_states
        return np.stack([np.asarray(self.predict(jnp.eye(n)[s], jnp.asarray(distance)))
                         for s in range(n)])


def node_motion(
    topomap: TopologicalMap, delta_d: float = 0.15, kidnap: float = 0.01,
    min_extent: float = 0.5,
) -> NodeMotion:
    """The :class:`NodeMotion` of a map: ℓ_s = max(min_extent, members(s) · delta_d) metres,
    W(s, ·) ∝ the traversal counts of s's edges, kidnap mass κ = ``kidnap``."""
    if not 0.0 <= kidnap < 1.0:
        raise DomainError(f"kidnap mass {kidnap!r} must lie in [0, 1)")
    if len(topomap) == 0:
        raise DomainError(f"map {topomap.name!r} has no nodes to localize in")
    n = len(topomap)
    src, dst, w = [], [], []
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        src += [a, b]
        dst += [b, a]
        w += [e.traversals, e.traversals]
    moves = SparseTransition.from_edges(
        n, [(np.array(src, np.int64), np.array(dst, np.int64), np.array(w, float))])
    members = np.array([max(1, len(node.members)) for node in topomap.nodes], dtype=float)
    extent = np.maximum(min_extent, members * delta_d)
    dtype = jnp.result_type(float)
    return NodeMotion(moves, jnp.asarray(extent, dtype), jnp.asarray(kidnap, dtype))


def observation_log_likelihood(costs: np.ndarray, sharpness: float = 1.0) -> np.ndarray:
    """log OS(o, s) = −β log(1 + GA*(o, fp_s)) for the best-rotation costs of every node."""
    return -float(sharpness) * np.log1p(np.asarray(costs, dtype=float))


def transition_term(motion: NodeMotion):
    """P(S | S_prev D) of :mod:`programs.pomdp_localization` as a ``bp.Functional``:
    log T(s_prev, d, s), the dense matrix built in JAX from ``motion`` (small maps)."""
    from bayesprog import Functional

    n = motion.num_states

    def log_transition(s, s_prev, d):
        rows = jax.vmap(lambda e: motion.predict(e, jnp.asarray(d)))(jnp.eye(n))
        return jnp.log(rows[s_prev, s])

    return Functional(log_transition, name="T(s_prev, d, s) over the map's edges")


def observation_term(topomap: TopologicalMap, cost: CostModel, sharpness: float = 1.0):
    """P(Fp | S) of :mod:`programs.pomdp_localization` as a ``bp.Functional``:
    −β log(1 + GA*(fp, fp_s)) by the JAX alignment kernel; encode the fingerprint with
    :func:`fingerprint_slam.likelihood.fingerprint_encoder` and the same ``cost``."""
    from bayesprog import Functional
    from fingerprint_slam.likelihood import alignment_log_likelihood

    base = alignment_log_likelihood(topomap.means, cost)
    beta = float(sharpness)

    def log_os(encoded, s):
        return beta * base(encoded, s)

    return Functional(log_os, name=f"(1 / (1 + GA*))^{beta:g}")


def calibrate_sharpness(costs: np.ndarray, truth: np.ndarray,
                        bounds: tuple[float, float] = (0.1, 50.0)) -> float:
    """The β that makes OS a calibrated likelihood on labelled data.

    ``costs`` (T, N) are best-rotation costs of T fingerprints against the N nodes and
    ``truth`` (T,) their true nodes; β maximises Σ_t log softmax_s(−β log(1 + costs[t]))
    at the true node (the log score of the normalised OS), a 1-D bounded optimisation.
    """
    from scipy.optimize import minimize_scalar
    from scipy.special import logsumexp

    costs = np.log1p(np.asarray(costs, dtype=float))
    truth = np.asarray(truth, dtype=np.int64)
    if costs.ndim != 2 or truth.shape != (costs.shape[0],) or costs.shape[0] == 0:
        raise DomainError("calibrate_sharpness needs costs (T, N) and truth (T,), T > 0")
    rows = np.arange(len(truth))

    def loss(beta: float) -> float:
        log_os = -beta * costs
        return float(-(log_os[rows, truth] - logsumexp(log_os, axis=1)).mean())

    return float(minimize_scalar(loss, bounds=bounds, method="bounded").x)


def _identity(params, encoded):
    del params
    return encoded


_step = jax.jit(filter_step, static_argnames=("predict", "observe"))
_scan = jax.jit(filter_scan, static_argnames=("observe_any", "keep_beliefs"))


# --------------------------------------------------------------------------- the localizer


@dataclass(frozen=True)
class LocalizerConfig:
    """Parameters of POMDP localization.

    sharpness β of the observation function (1 in the thesis); kidnap mass κ of the
    transition; delta_d: metres per mapping step (sets ℓ_s); min_extent ℓ_min in metres;
    confident: the entropy (nats) under which the belief is trusted (map update, loop
    closing, convergence).
    """

    sharpness: float = 1.0
    kidnap: float = 0.01
    delta_d: float = 0.15
    min_extent: float = 0.5
    confident: float = 1.0

    def __post_init__(self) -> None:
        if not self.sharpness > 0:
            raise DomainError(f"LocalizerConfig.sharpness = {self.sharpness!r}: must be > 0")
        if not 0.0 <= self.kidnap < 1.0:
            raise DomainError(f"LocalizerConfig.kidnap = {self.kidnap!r}: must lie in [0, 1)")
        if not self.confident > 0:
            raise DomainError("LocalizerConfig.confident must be > 0 nats")


class StepResult(NamedTuple):
    """One belief update: the posterior over nodes, its entropy (nats), the most probable
    node's state index, the best-rotation costs against every node and log P(o | past)."""

    belief: np.ndarray
    entropy: float
    best: int
    costs: np.ndarray
    log_evidence: float


class RunResult(NamedTuple):
    """A localization run of T steps: beliefs (T, N), entropies (T,) nats, argmax state
    indices (T,), best-rotation costs (T, N), log evidence (T,)."""

    beliefs: np.ndarray
    entropy: np.ndarray
    best: np.ndarray
    costs: np.ndarray
    log_evidence: np.ndarray


@dataclass(frozen=True, eq=False)
class Localizer:
    """POMDP localization on ``topomap`` (see the module doc); beliefs are numpy vectors
    over the map's nodes in state order, passed in and returned (no hidden state)."""

    topomap: TopologicalMap
    cost: CostModel
    config: LocalizerConfig = LocalizerConfig()
    motion: NodeMotion = field(init=False)
    references: EncodedReferences = field(init=False)

    def __post_init__(self) -> None:
        c = self.config
        object.__setattr__(self, "motion", node_motion(self.topomap, c.delta_d, c.kidnap,
                                                       c.min_extent))
        object.__setattr__(self, "references", encode_references(self.topomap.means,
                                                                 self.cost))

    @property
    def num_states(self) -> int:
        return len(self.topomap)

    def uniform(self) -> np.ndarray:
        """The belief of global localization: every node equally likely."""
        return np.full(self.num_states, 1.0 / self.num_states)

    def costs(self, fingerprint: Fingerprint) -> np.ndarray:
        """GA*(o, fp_s) at the best rotation of o, for every node s (dimensionless)."""
        return best_rotation(fingerprint, self.references, self.cost)[0]

    def _observation(self) -> LogLikelihoodObservation:
        return LogLikelihoodObservation(_identity, None, self.num_states)

    def step(self, belief: np.ndarray, distance: float | None,
             fingerprint: Fingerprint | None) -> StepResult:
        """SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s) for one step; ``distance`` None is a
        step without motion, ``fingerprint`` None one without observation."""
        belief = np.asarray(belief, dtype=float)
        if belief.shape != (self.num_states,):
            raise DomainError(f"belief must have {self.num_states} entries, got {belief.shape}")
        costs = (np.full(self.num_states, np.nan) if fingerprint is None
                 else self.costs(fingerprint))
        loglik = (np.zeros(self.num_states) if fingerprint is None
                  else observation_log_likelihood(costs, self.config.sharpness))
        posterior, log_ev, status = _step(
            self.motion, self._observation(), belief,
            jnp.asarray(0.0 if distance is None else float(distance)), loglik,
            predict=distance is not None, observe=fingerprint is not None)
        if int(status) != 0:
            raise ZeroEvidenceError(
                "localization step: the fingerprint has probability zero under the belief",
                terms=("P(Fp | S)",))
        posterior = np.asarray(posterior)
        return StepResult(posterior, float(entropy(posterior)), int(np.argmax(posterior)),
                          costs, float(log_ev))

    def run(self, distances: Sequence[float], fingerprints: Sequence[Fingerprint],
            belief: np.ndarray | None = None) -> RunResult:
        """The filter over a drive: step t moves ``distances[t]`` metres, then observes
        ``fingerprints[t]``; from ``belief`` (default uniform).  Alignments first (numba),
        then one ``lax.scan`` of the belief updates."""
        if len(distances) != len(fingerprints) or not len(fingerprints):
            raise DomainError(f"run needs one distance per fingerprint, got {len(distances)} "
                              f"and {len(fingerprints)}")
        costs = np.stack([self.costs(fp) for fp in fingerprints])
        loglik = observation_log_likelihood(costs, self.config.sharpness)
        b0 = self.uniform() if belief is None else np.asarray(belief, dtype=float)
        steps = len(fingerprints)
        beliefs, log_ev, ent, _, first_bad, _ = _scan(
            self.motion, self._observation(), b0, jnp.asarray(np.asarray(distances, float)),
            np.ones(steps, bool), loglik, np.ones(steps, bool),
            observe_any=True, keep_beliefs=True)
        if int(first_bad) >= 0:
            raise ZeroEvidenceError(f"localization step {int(first_bad)}: the fingerprint has "
                                    "probability zero under the belief", terms=("P(Fp | S)",))
        beliefs = np.asarray(beliefs)
        return RunResult(beliefs, np.asarray(ent), beliefs.argmax(axis=1), costs,
                         np.asarray(log_ev))


def truth_nodes(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
                true_xy: np.ndarray) -> np.ndarray:
    """The true node of each position (x, y metres): the node owning the member fingerprint
    taken nearest to it while mapping (state indices).  ``member_xy`` (M, 2) and
    ``member_node`` (M,) give every member's true position and node id."""
    member_xy = np.asarray(member_xy, dtype=float)
    index = np.array([topomap.index(int(i)) for i in member_node])
    out = np.empty(len(true_xy), dtype=np.int64)
    for k, p in enumerate(np.asarray(true_xy, dtype=float)):
        out[k] = index[np.argmin(np.hypot(*(member_xy - p[:2]).T))]
    return out
