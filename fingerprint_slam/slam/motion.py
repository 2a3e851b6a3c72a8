"""The transition term of POMDP localization: how the robot moves over a topological map.

The action of a step is the odometric distance d (metres) travelled since the previous
reading.  The robot leaves node s with probability p_s(d) = 1 − exp(−d / ℓ_s), ℓ_s being
the distance the robot travelled in s while mapping it (its members × Δd), to one of its
neighbours, weighted by how often the edge was travelled; with probability κ (the *kidnap
mass*) it is anywhere.  κ keeps every node possible, which is what lets the belief recover
from a kidnapping within a few steps instead of after the true node's mass has climbed
back from 10⁻³⁰⁰.  Within a step the robot may leave more than one place (a continuous
chain in the distance travelled, :class:`NodeMotion`), so a robot whose readings are far
apart (a real log's sparse scans) or that crosses a short node within one step is not
held back a step per place.

With :class:`MotionConfig`'s ``phases`` and ``directed`` a state is a node, the neighbour
it was entered from and the phase of the stay: the robot crosses a node before it leaves,
and goes on rather than back.  With ``exit_rate`` one more state, UNMAPPED, is "the robot
is somewhere the map does not hold" (a real log's query drive leaves the mapped part): it
is entered at ``exit_rate`` per metre from anywhere in the map and left at ``return_rate``
per metre into any node; the localizer gives it the place model's reference score (a place
not mapped).  Without it, all the belief of a robot off the map stays on the mapped nodes,
on the one its readings match least badly.  The defaults are the thesis's POMDP, one state
per node.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError
from bayesprog.transitions import SparseTransition
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["DEFAULT_DELTA_D", "MotionConfig", "NodeMotion", "map_delta_d", "node_extents",
           "node_motion"]

#: metres between readings when a map does not say (the thesis's 15 cm)
DEFAULT_DELTA_D = 0.15


@dataclass(frozen=True)
class MotionConfig:
    """The motion states and the transition of :func:`node_motion`.

    kidnap: the kidnap mass κ in [0, 1); min_extent: ℓ_min in metres; phases: the phases
    of a node's stay (an Erlang stay, 1: the thesis's); directed: a state also holds the
    neighbour it was entered from; u_turn: the probability of going back the way it came;
    exit_rate: per metre of travel, the rate at which the robot leaves the map into
    unmapped space (None: no UNMAPPED state); return_rate: per metre, the rate at which it
    comes back into the map.
    """

    kidnap: float = 0.01
    min_extent: float = 0.5
    phases: int = 1
    directed: bool = False
    u_turn: float = 0.05
    exit_rate: float | None = None
    return_rate: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= self.kidnap < 1.0:
            raise DomainError(f"MotionConfig.kidnap = {self.kidnap!r}: must lie in [0, 1)")
        if not self.min_extent > 0:
            raise DomainError(f"MotionConfig.min_extent = {self.min_extent!r}: must be > 0 m")
        if isinstance(self.phases, bool) or not isinstance(self.phases, int) or self.phases < 1:
            raise DomainError(f"MotionConfig.phases = {self.phases!r}: must be an integer >= 1")
        if not isinstance(self.directed, bool):
            raise DomainError(f"MotionConfig.directed = {self.directed!r}: must be true or "
                              "false")
        if not 0.0 <= self.u_turn <= 1.0:
            raise DomainError(f"MotionConfig.u_turn = {self.u_turn!r}: must lie in [0, 1]")
        if self.exit_rate is not None and not self.exit_rate > 0:
            raise DomainError(f"MotionConfig.exit_rate = {self.exit_rate!r}: must be > 0 per "
                              "metre (or None)")
        if not self.return_rate > 0:
            raise DomainError(f"MotionConfig.return_rate = {self.return_rate!r}: must be > 0 "
                              "per metre")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class NodeMotion:
    """The transition term P(X_t | X_{t−1}, D_t) over the motion states of a map (a pytree).

    A motion state x is a node (the thesis's POMDP), or with :class:`MotionConfig`'s
    ``phases`` and ``directed`` a node, the neighbour the robot entered it from and the
    phase of its stay.  ``node`` holds each state's node index; ``moves`` W(x, x'), where
    the robot goes when it leaves x (rows sum to one; a state without a way out stays);
    ``extent`` ℓ_x in metres; ``arrival`` a(x), where a kidnapped robot lands (1/N per node,
    shared by its states); ``kidnap`` κ.  States are ordered by node, then by the index of
    the neighbour entered from, then by phase.  The robot moves on as a Markov chain in
    the distance travelled: it stays in x for an exponential distance of mean ℓ_x, then
    goes to x' with W(x, x'), and on.  So it leaves x within d metres with probability
    p_x(d) = 1 − exp(−d / ℓ_x) (the thesis's term) and a step longer than the states it
    crosses (sparse readings, short nodes, a stay cut in phases) may cross several:

        T(x, d, ·) = (1 − κ) exp(d Q)[x, ·] + κ a(·),   Q = diag(1/ℓ) (W − I),

    computed by uniformisation (a Poisson sum of one-jump steps; :meth:`predict`).

    With ``unmapped`` the last state U (its ``node`` the number of nodes N, its ``arrival``
    0) is off the map: a state of the map moves as above and is left for U with
    e = 1 − exp(−ρ d); U is left with r = 1 − exp(−α d) for a state drawn from a(·)
    (ρ ``exit_rate``, α ``return_rate``, per metre):

        T(x, d, ·) = (1 − κ) [(1 − e) exp(d Q)[x, ·] + e δ_U(·)] + κ a(·)
        T(U, d, ·) = (1 − κ) [r a(·) + (1 − r) δ_U(·)] + κ a(·).
    """

    moves: SparseTransition
    extent: jax.Array
    kidnap: jax.Array
    node: jax.Array
    arrival: jax.Array
    exit_rate: jax.Array = 0.0
    return_rate: jax.Array = 0.0
    unmapped: bool = field(default=False, metadata={"static": True})

    @property
    def num_states(self) -> int:
        return self.moves.num_states + int(self.unmapped)

    @property
    def num_nodes(self) -> int:
        return int(np.asarray(self.node).max()) + 1 - int(self.unmapped)

    @property
    def map_node(self) -> np.ndarray:
        """(S_map,) the node index of each state on the map (UNMAPPED left out)."""
        return np.asarray(self.node)[: self.moves.num_states]

    def _travel(self, x: jax.Array, distance: jax.Array, event) -> jax.Array:
        """Σ_a Poisson(a; λ) Pᵃ x, λ = |d| max_x 1/ℓ_x: ``event`` applies P, one event of
        the uniformised chain (a state x jumps with probability (1/ℓ_x) / max 1/ℓ), until
        the Poisson tail is below the float precision; the tail goes to the last term."""
        rate = 1.0 / self.extent
        top = jnp.max(rate)
        lam = jnp.abs(distance) * top
        jump = rate / top
        tol = 10.0 * jnp.finfo(x.dtype).eps
        limit = lam + 12.0 * jnp.sqrt(lam) + 12.0

        def more(c):
            a, _, _, _, total = c
            return (1.0 - total > tol) & (a < limit)

        def one(c):
            a, term, acc, w, total = c
            term = event(term, jump)
            w = w * lam / (a + 1)
            return a + 1, term, acc + w * term, w, total + w

        w0 = jnp.exp(-lam)
        _, term, acc, _, total = jax.lax.while_loop(
            more, one, (jnp.asarray(0.0, x.dtype), x, w0 * x, w0, w0))
        return acc + (1.0 - total) * term

    def _off_map(self, distance: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(e, r): the probabilities of leaving the map and of coming back within
        ``distance`` metres."""
        d = jnp.abs(distance)
        return -jnp.expm1(-self.exit_rate * d), -jnp.expm1(-self.return_rate * d)

    def predict(self, belief: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_x belief[x] T(x, distance, x') for every x' (distance in metres)."""
        def event(b, jump):
            leave = jump * b
            return b - leave + self.moves.predict(leave, 0)

        if self.unmapped:
            exit_, back = self._off_map(distance)
            inside, off = belief[:-1], belief[-1]
            moved = self._travel(inside, distance, event)
            moved = jnp.append((1.0 - exit_) * moved, exit_ * jnp.sum(inside) + (1.0 - back) * off)
            moved = moved + back * off * self.arrival
        else:
            moved = self._travel(belief, distance, event)
        return (1.0 - self.kidnap) * moved + self.kidnap * jnp.sum(belief) * self.arrival

    def pullback(self, values: jax.Array, distance: jax.Array) -> jax.Array:
        """Σ_{x'} T(x, distance, x') values[x'] for every x."""
        def event(v, jump):
            return (1.0 - jump) * v + jump * self.moves.pullback(v, 0)

        arriving = jnp.sum(self.arrival * values)
        if self.unmapped:
            exit_, back = self._off_map(distance)
            off = values[-1]
            moved = (1.0 - exit_) * self._travel(values[:-1], distance, event) + exit_ * off
            moved = jnp.append(moved, back * arriving + (1.0 - back) * off)
        else:
            moved = self._travel(values, distance, event)
        return (1.0 - self.kidnap) * moved + self.kidnap * arriving

    def matrix(self, distance: float) -> np.ndarray:
        """T(x, distance, x') as a dense (S, S) array (for checks on small maps)."""
        rows = jax.jit(jax.vmap(self.predict, in_axes=(0, None)))
        return np.asarray(rows(jnp.eye(self.num_states, dtype=self.extent.dtype),
                               jnp.asarray(distance, self.extent.dtype)))

    def node_belief(self, belief: np.ndarray) -> np.ndarray:
        """P(node) from a belief over the motion states: (..., S) to (..., N); with
        ``unmapped`` these sum to 1 − P(UNMAPPED) (:meth:`unmapped_belief`)."""
        belief = np.asarray(belief, dtype=float)
        node = np.asarray(self.node)
        n = int(node.max()) + 1
        rows = belief.reshape(-1, belief.shape[-1])
        # one bincount over (row, node) bins: np.add.at is ten times slower
        bins = (node[None, :] + n * np.arange(rows.shape[0])[:, None]).reshape(-1)
        out = np.bincount(bins, weights=rows.reshape(-1), minlength=rows.shape[0] * n)
        out = out.reshape(*belief.shape[:-1], n)
        return out[..., :-1] if self.unmapped else out

    def unmapped_belief(self, belief: np.ndarray) -> np.ndarray:
        """P(UNMAPPED) from a belief over the motion states: (..., S) to (...) (zeros
        without the state)."""
        belief = np.asarray(belief, dtype=float)
        return belief[..., -1] if self.unmapped else np.zeros(belief.shape[:-1])


def map_delta_d(topomap: TopologicalMap) -> float:
    """The metres between the readings a map was built from (its ``meta``), or the default."""
    return float(topomap.meta.get("delta_d", DEFAULT_DELTA_D))


def node_extents(topomap: TopologicalMap, min_extent: float,
                 delta_d: float | None = None) -> np.ndarray:
    """ℓ_s = max(min_extent, members(s) · Δd): metres the robot travelled in each node
    while mapping it, the mean distance before it leaves (Δd: the map's, by default)."""
    delta_d = map_delta_d(topomap) if delta_d is None else delta_d
    members = np.array([max(1, len(node.members)) for node in topomap.nodes], dtype=float)
    return np.maximum(min_extent, members * delta_d)


def node_motion(topomap: TopologicalMap, config: MotionConfig = MotionConfig(),
                delta_d: float | None = None) -> NodeMotion:
    """The :class:`NodeMotion` of a map (module docstring).

    ℓ_s = max(min_extent, members(s) · Δd) metres (Δd: the map's by default); leaving s,
    the robot goes to a neighbour s' with W(s, s') ∝ the traversal counts of the edge;
    kidnap mass κ.  ``phases`` k > 1 splits a node's stay into k phases of ℓ_s / k metres
    each (an Erlang stay of mean ℓ_s): the robot leaves a node after crossing it rather
    than with the same chance at every step, which keeps the belief from lagging a place
    behind in look-alike corridors.  ``directed``: a state also holds the neighbour the
    robot came from, and it goes on to another neighbour, back only with probability
    ``u_turn`` (a dead end sends it back).  ``exit_rate``: the UNMAPPED state last (its
    node index N).
    """
    if len(topomap) == 0:
        raise DomainError(f"map {topomap.name!r} has no nodes to localize in")
    n, phases, directed = len(topomap), config.phases, config.directed
    weight = topomap.traversal_weights()
    # heads: (node, the neighbour it was entered from, −1 for any)
    heads = [(s, p) for s in range(n)
             for p in (sorted(weight[s]) if directed and weight[s] else [-1])]
    first: dict[int, dict[int, int]] = {}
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
            out = {t: config.u_turn if t == came else (1.0 - config.u_turn) * c / total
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
    extent = node_extents(topomap, config.min_extent, delta_d)[node] / phases
    arrival = 1.0 / (n * per_node[node])
    unmapped = config.exit_rate is not None
    if unmapped:
        node, arrival = np.append(node, n), np.append(arrival, 0.0)
    return NodeMotion(moves, jnp.asarray(extent, dtype), jnp.asarray(config.kidnap, dtype),
                      jnp.asarray(node), jnp.asarray(arrival, dtype),
                      jnp.asarray(config.exit_rate or 0.0, dtype),
                      jnp.asarray(config.return_rate, dtype), unmapped)
