"""Transition terms P(S_t | S_{t-1} A_t) of a Bayes filter: dense tables and sparse graphs.

Both kinds are JAX pytrees (their arrays are leaves, their sizes static) with the same two
operations, written for a probability vector ``b`` over states:

* ``predict(b, a)[s'] = Σ_s b[s] P(s' | s, a)`` (the prediction step of the filter);
* ``pullback(v, a)[s] = Σ_{s'} P(s' | s, a) v[s']`` (the backward step of the smoother).

The sparse kind is what topological maps of whole buildings need: per action an edge list
``src -> dst`` with weights.  It is stored "pull" style, by destination: a padded
neighbour layout (ELL, ``K`` incoming slots per node, stored slot-major so that each slot is
one contiguous 1-D gather) plus a sorted coordinate remainder for the few nodes whose
in-degree exceeds ``K`` (summed with ``segment_sum``).  ``K`` is chosen at build time to
minimise the work of a step, ``K·N + 4·remainder`` plus a fixed cost for having a
remainder at all.  (A 2-D gather of the ELL block, ``(W * b[src]).sum(1)``, and a
scatter-add "push" layout were both slower on CPU; ``benchmarks/filter.py`` times the
update against scipy's CSR.)
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DataError, DomainError

__all__ = ["DenseTransition", "SparseTransition", "Transition", "as_transition"]

# The name of the one action of a transition built from a single graph.
GRAPH_ACTION = "move"

# Relative cost of one coordinate-remainder edge (gather + segment_sum) against one ELL
# slot (a fused 1-D gather), measured at 100,000 nodes; and the fixed cost of having a
# remainder at all (three more XLA:CPU kernels, ~5 µs each) in ELL slots (~0.4 ns each),
# which keeps small maps such as sunysb (300 nodes) in a single fused loop.
_COO_COST = 4.0
_COO_KERNELS_COST = 30_000.0


def _float_dtype() -> jnp.dtype:
    return jnp.result_type(float)


def _check_action(action: int, num_actions: int) -> None:
    if not 0 <= action < num_actions:
        raise DomainError(f"action index {action} is out of range (there are {num_actions})")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DenseTransition:
    """A dense transition table ``matrix[a, s, s'] = P(s' | s, a)``, rows summing to one."""

    matrix: jax.Array

    @classmethod
    def from_array(cls, matrix, *, tolerance: float = 1e-6,
                   host: bool = False) -> DenseTransition:
        """Check ``matrix`` (shape ``(A, S, S)``, or ``(S, S)`` for a single action).

        ``host``: keep it as a float64 numpy array (for the host step of a filter rebuilt
        at every step, whose matrix changes: no copy to the device, no float32 rounding
        when x64 is off) instead of a JAX array in the engine's precision."""
        m = np.asarray(matrix, dtype=float)
        if m.ndim == 2:
            m = m[None]
        if m.ndim != 3 or m.shape[1] != m.shape[2]:
            raise DomainError(f"a dense transition needs shape (A, S, S), got {m.shape}")
        if not np.all(np.isfinite(m)) or np.any(m < 0):
            a, s, t = np.argwhere(~np.isfinite(m) | (m < 0))[0]
            raise DataError(f"transition entry T[{a}, {s}, {t}] = {m[a, s, t]} is not a "
                            "finite non-negative probability")
        sums = m.sum(axis=2)
        bad = np.argwhere(np.abs(sums - 1.0) > tolerance)
        if bad.size:
            a, s = bad[0]
            raise DataError(f"transition row T[{a}, {s}, :] sums to {sums[a, s]:.9g}, "
                            f"expected 1 (tolerance {tolerance:g})")
        return cls(m if host else jnp.asarray(m, dtype=_float_dtype()))

    @property
    def num_actions(self) -> int:
        return self.matrix.shape[0]

    @property
    def num_states(self) -> int:
        return self.matrix.shape[1]

    def predict(self, belief: jax.Array, action: jax.Array) -> jax.Array:
        """``Σ_s belief[s] P(s' | s, action)`` for every ``s'``."""
        return belief @ self.matrix[action]

    def pullback(self, values: jax.Array, action: jax.Array) -> jax.Array:
        """``Σ_{s'} P(s' | s, action) values[s']`` for every ``s``."""
        return self.matrix[action] @ values

    def to_dense(self) -> np.ndarray:
        return np.asarray(self.matrix)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SparseTransition:
    """Per-action sparse transitions, stored by destination (see the module docstring).

    ``ell_src[a, k, s']`` is the ``k``-th source of an edge into ``s'`` under action ``a``
    (``s'`` itself, with weight 0, where there are fewer), ``ell_weight`` its probability
    ``P(s' | src, a)``; ``coo_*[a, e]`` hold the edges that did not fit in the ``K`` slots,
    sorted by destination and padded with zero-weight edges into the last node (length 0
    when every in-degree fits).
    """

    ell_src: jax.Array
    ell_weight: jax.Array
    coo_src: jax.Array
    coo_dst: jax.Array
    coo_weight: jax.Array
    num_states: int = field(metadata={"static": True})

    # ----------------------------------------------------------------- builders

    @classmethod
    def from_edges(
        cls,
        num_states: int,
        edges: Sequence[tuple],
        *,
        normalize: bool = True,
        tolerance: float = 1e-6,
        slots: int | None = None,
    ) -> SparseTransition:
        """Build from one ``(src, dst, weight)`` triple of 1-D arrays per action.

        With ``normalize`` each source's out-weights are divided by their sum, so the
        weights need only be non-negative; a node without out-edges (or whose out-weights
        are all zero) stays where it is (self-loop of probability 1).  Without
        ``normalize`` every node's out-weights must already sum to one within
        ``tolerance``; repeated ``(src, dst)`` pairs are summed.  ``slots`` fixes ``K``
        (default: the cheapest, see the module docstring).
        """
        if num_states < 1:
            raise DomainError(f"a transition needs at least one state, got {num_states}")
        if not edges:
            raise DomainError("a sparse transition needs the edges of at least one action")
        per_action = [
            _normalised_edges(num_states, a, *triple, normalize=normalize, tolerance=tolerance)
            for a, triple in enumerate(edges)
        ]
        if slots is not None and (not isinstance(slots, int) or slots < 1):
            raise DomainError(f"slots must be a positive integer, got {slots!r}")
        return cls._from_normalised(num_states, per_action, slots)

    @classmethod
    def from_scipy(cls, matrices, *, normalize: bool = True, tolerance: float = 1e-6):
        """Build from one scipy.sparse matrix ``M[s, s']`` per action (or a single one)."""
        import scipy.sparse as sp

        if sp.issparse(matrices):
            matrices = [matrices]
        edges = []
        num_states = None
        for a, m in enumerate(matrices):
            if m.shape[0] != m.shape[1] or (num_states is not None and m.shape[0] != num_states):
                raise DomainError(f"the matrix of action {a} has shape {m.shape}; all must be "
                                  "square and of the same size")
            num_states = m.shape[0]
            coo = sp.coo_matrix(m)
            edges.append((coo.row, coo.col, coo.data))
        return cls.from_edges(num_states, edges, normalize=normalize, tolerance=tolerance)

    @classmethod
    def from_dense(cls, matrix, *, tolerance: float = 1e-6,
                   slots: int | None = None) -> SparseTransition:
        """The non-zero entries of a dense ``T[a, s, s']`` (rows must sum to one)."""
        dense = DenseTransition.from_array(matrix, tolerance=tolerance)
        m = np.asarray(dense.matrix)
        edges = [(*np.nonzero(m[a]), m[a][np.nonzero(m[a])]) for a in range(m.shape[0])]
        return cls.from_edges(m.shape[1], edges, normalize=False, tolerance=tolerance,
                              slots=slots)

    @classmethod
    def from_networkx(
        cls,
        graphs,
        *,
        weight: str | None = "weight",
        nodes: Sequence[Hashable] | None = None,
    ) -> SparseTransition:
        """``P(s' | s, a) = w(s, s') / Σ_t w(s, t)`` over the edges of a networkx graph.

        ``graphs`` is one graph (a single action, named ``"move"``) or a mapping action ->
        graph (actions in the mapping's order).  States are numbered as ``nodes``
        (default: the first graph's node order, ``list(graph.nodes)``); every graph must
        have exactly these nodes.  An
        undirected edge is a move both ways; ``weight`` names the edge attribute (missing
        attributes count 1; ``None`` gives every edge weight 1).  A node without out-edges
        stays in place.
        """
        import networkx as nx

        if isinstance(graphs, nx.Graph):
            graphs = {GRAPH_ACTION: graphs}
        if not isinstance(graphs, Mapping) or not graphs:
            raise DomainError("from_networkx needs a networkx graph or a non-empty mapping "
                              "action -> graph")
        first = next(iter(graphs.values()))
        order = list(first.nodes) if nodes is None else list(nodes)
        index = {node: i for i, node in enumerate(order)}
        if len(index) != len(order):
            raise DomainError("the node list repeats a node")
        edges = []
        for action, graph in graphs.items():
            if set(graph.nodes) != set(index):
                missing = set(index) - set(graph.nodes) or set(graph.nodes) - set(index)
                raise DomainError(f"the graph of action {action!r} does not have the same "
                                  f"nodes as the state list (e.g. {next(iter(missing))!r})")
            src, dst, w = [], [], []
            for u, v, data in graph.edges(data=True):
                value = 1.0 if weight is None else data.get(weight, 1.0)
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise DataError(f"edge ({u!r}, {v!r}) of action {action!r}: weight "
                                    f"{weight!r} = {value!r} is not a number") from None
                if not math.isfinite(value) or value < 0:
                    raise DataError(f"edge ({u!r}, {v!r}) of action {action!r}: weight "
                                    f"{weight!r} = {value!r} must be finite and >= 0")
                pairs = [(u, v)] if graph.is_directed() or u == v else [(u, v), (v, u)]
                for a_, b_ in pairs:
                    src.append(index[a_])
                    dst.append(index[b_])
                    w.append(value)
            edges.append((np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64),
                          np.array(w, dtype=float)))
        return cls.from_edges(len(order), edges, normalize=True)

    @classmethod
    def _from_normalised(cls, n: int, per_action: list[tuple[np.ndarray, ...]],
                         slots: int | None):
        in_degrees = [np.bincount(dst, minlength=n) for _, dst, _ in per_action]
        k_max = max(int(d.max()) for d in in_degrees)
        # Work of the update for each slot count K: K·N gathers plus the remainder.
        # The work of a step (one action's arrays), averaged over the actions.
        costs = []
        for k in range(1, k_max + 1):
            rest = np.mean([np.maximum(d - k, 0).sum() for d in in_degrees])
            costs.append(k * n + _COO_COST * rest + (_COO_KERNELS_COST if rest else 0.0))
        k = int(np.argmin(costs)) + 1 if slots is None else min(slots, k_max)
        A = len(per_action)
        ell_src = np.broadcast_to(np.arange(n, dtype=np.int32), (A, k, n)).copy()
        ell_weight = np.zeros((A, k, n))
        rests = []
        for a, (src, dst, w) in enumerate(per_action):
            order = np.lexsort((src, dst))
            src, dst, w = src[order], dst[order], w[order]
            first = np.concatenate([[0], np.cumsum(in_degrees[a])[:-1]])
            slot = np.arange(len(dst)) - first[dst]
            fits = slot < k
            ell_src[a, slot[fits], dst[fits]] = src[fits]
            ell_weight[a, slot[fits], dst[fits]] = w[fits]
            rests.append((src[~fits], dst[~fits], w[~fits]))
        e = max(len(r[0]) for r in rests)
        coo_src = np.zeros((A, e), dtype=np.int32)
        coo_dst = np.full((A, e), n - 1, dtype=np.int32)
        coo_weight = np.zeros((A, e))
        for a, (src, dst, w) in enumerate(rests):
            coo_src[a, : len(src)] = src
            coo_dst[a, : len(src)] = dst
            coo_weight[a, : len(src)] = w
        dtype = _float_dtype()
        return cls(
            ell_src=jnp.asarray(ell_src),
            ell_weight=jnp.asarray(ell_weight, dtype=dtype),
            coo_src=jnp.asarray(coo_src),
            coo_dst=jnp.asarray(coo_dst),
            coo_weight=jnp.asarray(coo_weight, dtype=dtype),
            num_states=n,
        )

    # ----------------------------------------------------------------- operations

    @property
    def num_actions(self) -> int:
        return self.ell_src.shape[0]

    @property
    def slots(self) -> int:
        """``K``, the incoming slots per node of the padded layout."""
        return self.ell_src.shape[1]

    def predict(self, belief: jax.Array, action: jax.Array) -> jax.Array:
        """``Σ_s belief[s] P(s' | s, action)`` for every ``s'``."""
        src, w = self.ell_src[action], self.ell_weight[action]
        # One 1-D gather per slot: XLA fuses these into a single loop, where a 2-D gather
        # followed by a row sum is three times slower on CPU.
        out = w[0] * belief.at[src[0]].get(mode="promise_in_bounds")
        for k in range(1, src.shape[0]):
            out = out + w[k] * belief.at[src[k]].get(mode="promise_in_bounds")
        if self.coo_src.shape[1]:
            moved = self.coo_weight[action] * belief.at[self.coo_src[action]].get(
                mode="promise_in_bounds")
            out = out + jax.ops.segment_sum(moved, self.coo_dst[action],
                                            num_segments=self.num_states,
                                            indices_are_sorted=True)
        return out

    def pullback(self, values: jax.Array, action: jax.Array) -> jax.Array:
        """``Σ_{s'} P(s' | s, action) values[s']`` for every ``s``."""
        src, w = self.ell_src[action], self.ell_weight[action]
        out = jnp.zeros_like(values)
        for k in range(src.shape[0]):
            out = out.at[src[k]].add(w[k] * values, mode="promise_in_bounds")
        if not self.coo_src.shape[1]:
            return out
        moved = self.coo_weight[action] * values.at[self.coo_dst[action]].get(
            mode="promise_in_bounds")
        return out.at[self.coo_src[action]].add(moved, mode="promise_in_bounds")

    def to_dense(self) -> np.ndarray:
        """``T[a, s, s']`` as a dense numpy array (for checks on small problems)."""
        A, n = self.num_actions, self.num_states
        T = np.zeros((A, n, n))
        src, w = np.asarray(self.ell_src), np.asarray(self.ell_weight)
        csrc, cdst, cw = map(np.asarray, (self.coo_src, self.coo_dst, self.coo_weight))
        for a in range(A):
            for k in range(src.shape[1]):
                np.add.at(T[a], (src[a, k], np.arange(n)), w[a, k])
            np.add.at(T[a], (csrc[a], cdst[a]), cw[a])
        return T


Transition = DenseTransition | SparseTransition


def as_transition(spec, *, tolerance: float = 1e-6) -> Transition:
    """A transition from any of its accepted descriptions.

    A :class:`DenseTransition` / :class:`SparseTransition` as is; a networkx graph or a
    mapping action -> graph (:meth:`SparseTransition.from_networkx`, weight ``"weight"``);
    a scipy.sparse matrix or a list of them (:meth:`SparseTransition.from_scipy`); an
    array ``T[a, s, s']`` or ``T[s, s']`` (:meth:`DenseTransition.from_array`).
    """
    import networkx as nx
    import scipy.sparse as sp

    if isinstance(spec, (DenseTransition, SparseTransition)):
        return spec
    if isinstance(spec, nx.Graph) or (
            isinstance(spec, Mapping) and spec
            and all(isinstance(g, nx.Graph) for g in spec.values())):
        return SparseTransition.from_networkx(spec)
    if sp.issparse(spec) or (isinstance(spec, (list, tuple)) and spec
                             and all(sp.issparse(m) for m in spec)):
        return SparseTransition.from_scipy(spec, tolerance=tolerance)
    return DenseTransition.from_array(spec, tolerance=tolerance)


def _normalised_edges(
    n: int, action: int, src, dst, weight, *, normalize: bool, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated edges of one action with out-weights summing to one (self-loop if none)."""
    src = np.asarray(src)
    dst = np.asarray(dst)
    w = np.asarray(weight, dtype=float)
    if not (src.ndim == dst.ndim == w.ndim == 1 and len(src) == len(dst) == len(w)):
        raise DomainError(f"the edges of action {action} need three 1-D arrays of one length "
                          f"(src, dst, weight), got shapes {src.shape}, {dst.shape}, {w.shape}")
    for name, ix in (("src", src), ("dst", dst)):
        if ix.size and (not np.issubdtype(ix.dtype, np.integer) or ix.min() < 0 or ix.max() >= n):
            raise DomainError(f"edge {name} indices of action {action} must be integers in "
                              f"[0, {n}), got range [{ix.min()}, {ix.max()}]")
    bad = ~np.isfinite(w) | (w < 0)
    if bad.any():
        e = int(np.argmax(bad))
        raise DataError(f"edge {e} ({src[e]} -> {dst[e]}) of action {action} has weight "
                        f"{w[e]}; weights must be finite and >= 0")
    keep = w > 0
    src, dst, w = src[keep].astype(np.int64), dst[keep].astype(np.int64), w[keep]
    # Merge repeated (src, dst) pairs so that each destination slot holds one source.
    key, inverse = np.unique(src * n + dst, return_inverse=True)
    w = np.bincount(inverse, weights=w, minlength=len(key))
    src, dst = key // n, key % n
    out = np.bincount(src, weights=w, minlength=n)
    if normalize:
        w = w / out[src]
        stay = np.flatnonzero(out == 0)
    else:
        off = np.flatnonzero(np.abs(out - 1.0) > tolerance)
        if off.size:
            s = int(off[0])
            raise DataError(f"the out-weights of node {s} under action {action} sum to "
                            f"{out[s]:.9g}, expected 1 (tolerance {tolerance:g}); pass "
                            "normalize=True to normalise them")
        stay = np.empty(0, dtype=np.int64)
    src = np.concatenate([src, stay])
    dst = np.concatenate([dst, stay])
    w = np.concatenate([w, np.ones(len(stay))])
    return src, dst, w

