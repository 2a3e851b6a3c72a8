"""Global alignment of fingerprints (thesis §4.3.2, Fig. 4.9–4.10, eq. 4.15–4.17).

GA(a, b) is the minimal total cost of an alignment of the strings a and b, every feature
aligned with a feature of the other string or with the occlusion symbol ε, under a
:class:`~fingerprint_slam.cost.CostModel` (Needleman–Wunsch with linear occlusion costs).
Because the robot's heading is unknown, an observed fingerprint is compared with a stored
one over all its rotations (Fig. 4.13): min_r GA(roll(a, r), b), where roll(a, r) is the
circular string a read from its feature r on.

Two exact implementations share the arithmetic: a JAX one (``jit``, a loop over the DP
rows, the occlusion chain of a row by a cumulative minimum, batched over references and
rotations; the path for accelerators) and a numba CPU kernel
(:mod:`fingerprint_slam._align_numba`, references in the vector lanes), which jitted code
reaches through :func:`best_rotation_host`.  ``backend=None`` picks numba when JAX's
default backend is the CPU, JAX otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam import _align_numba
from fingerprint_slam.cost import CostModel, EncodedFingerprint
from fingerprint_slam.fingerprint import Fingerprint, wrap_angle

__all__ = [
    "Alignment",
    "EncodedReferences",
    "Ranking",
    "best_rotation",
    "best_rotation_arrays",
    "best_rotation_host",
    "encode_references",
    "global_alignment",
    "heading_offset",
    "resolve_backend",
    "top_k",
]

_BACKENDS = ("numba", "jax")
#: references per vector block of the numba kernel (measured best of 16..128 for float64)
_LANES = 64


class EncodedReferences(NamedTuple):
    """Stored fingerprints as padded arrays (a pytree for JAX).

    ``codes``, ``weight``, ``gap``: shape (R, L), reference r in row r, positions past its
    length padded (with code 0, weight 0, gap 0; the kernels never read them); ``length``:
    shape (R,), int32, each reference's number of features.
    """

    codes: np.ndarray
    weight: np.ndarray
    gap: np.ndarray
    length: np.ndarray


class Ranking(NamedTuple):
    """The k best references: indices, best-rotation costs and rotations, best first."""

    index: np.ndarray
    cost: np.ndarray
    shift: np.ndarray


@dataclass(frozen=True)
class Alignment:
    """One optimal global alignment, for display.

    ``pairs``: the columns of the alignment in order, (i, j) aligns feature i of a with
    feature j of b, (i, None) and (None, j) align a feature with an occlusion.
    """

    cost: float
    a: str
    b: str
    pairs: tuple[tuple[int | None, int | None], ...]

    def __str__(self) -> str:
        top = "".join("-" if i is None else self.a[i] for i, _ in self.pairs)
        bottom = "".join("-" if j is None else self.b[j] for _, j in self.pairs)
        return f"{top}\n{bottom}\ncost {self.cost:.6g}"


# --- encoding ----------------------------------------------------------------------------


def encode_references(
    references: Sequence[Fingerprint], cost: CostModel, *, length: int | None = None
) -> EncodedReferences:
    """The references as arrays padded to ``length`` (default: the longest reference)."""
    encoded = [cost.encode(ref) for ref in references]
    if not encoded:
        raise DomainError("references: no reference fingerprint given")
    longest = max(len(e.codes) for e in encoded)
    width = longest if length is None else int(length)
    if width < longest:
        raise DomainError(f"references: length {width} is shorter than a reference ({longest})")
    codes = np.zeros((len(encoded), width), np.int32)
    weight = np.zeros((len(encoded), width))
    gap = np.zeros((len(encoded), width))
    for r, e in enumerate(encoded):
        n = len(e.codes)
        codes[r, :n], weight[r, :n], gap[r, :n] = e.codes, e.weight, e.gap
    lengths = np.array([len(e.codes) for e in encoded], np.int32)
    return EncodedReferences(codes, weight, gap, lengths)


def _as_references(references, cost: CostModel) -> EncodedReferences:
    if isinstance(references, EncodedReferences):
        return references
    if isinstance(references, Fingerprint):
        raise DomainError("references: expected a sequence of fingerprints, got one Fingerprint")
    return encode_references(list(references), cost)


def _as_observed(observed, cost: CostModel) -> EncodedFingerprint:
    if isinstance(observed, EncodedFingerprint):
        return observed
    return cost.encode(observed)


def resolve_backend(backend: str | None) -> str:
    """The kernel to run: ``backend`` if given, else numba on a CPU and JAX elsewhere."""
    if backend is None:
        return "numba" if jax.default_backend() == "cpu" else "jax"
    if backend not in _BACKENDS:
        raise DomainError(f"backend {backend!r}: must be one of {_BACKENDS} or None")
    return backend


# --- JAX ---------------------------------------------------------------------------------


def best_rotation_arrays(
    observed: EncodedFingerprint,
    references: EncodedReferences,
    matrix: jax.Array,
    n_rotations: int | None = None,
) -> tuple[jax.Array, jax.Array]:
    """min_{r < n_rotations} GA(roll(a, r), b) and the first minimising r, for every b.

    Pure JAX (jittable, vmappable over observations of one padded size): a loop over the
    DP rows, each row for all rotations and references at once, references on the last
    axis.  In row i the occlusion chain along the reference,
    V[i, j] = min(T[j], V[i, j−1] + g_b[j]), is the cumulative minimum
    V[i, j] = G[j] + min_{k ≤ j} (T[k] − G[k]) with G the prefix sums of g_b (an
    associative scan: ``lax.cummin`` is several times slower on the CPU).  An observation
    of length m padded to P positions runs m rows and its rotations r ≥ m are excluded.
    ``n_rotations`` (static) defaults to all of them; 1 gives plain GA(a, b).  Returns
    float costs of shape (R,) and int32 rotations of shape (R,).
    """
    codes, a_w, a_g, m = (jnp.asarray(x) for x in observed)
    b_code, b_w, b_g, b_len = (jnp.asarray(x) for x in references)
    dtype = jnp.result_type(float)
    a_w, a_g, b_w, b_g = (x.astype(dtype) for x in (a_w, a_g, b_w, b_g))
    matrix = jnp.asarray(matrix, dtype)
    size = codes.shape[0]
    n_rot = size if n_rotations is None else int(n_rotations)
    # sub[i, j, r] = w(a_i) · (M[a_i, b_rj] · w(b_rj)), the order of CostModel.substitution_cost
    sub = a_w[:, None, None] * (matrix[codes][:, b_code.T] * b_w.T[None])
    b_g = b_g.T
    cum_gap = jnp.concatenate([jnp.zeros_like(b_g[:1]), jnp.cumsum(b_g, axis=0)], axis=0)
    rotation = jnp.arange(n_rot)

    def row(i, v):  # v: (rotation, L + 1, R) holds DP row i of every rotation
        s = (i + rotation) % m
        ga = a_g[s][:, None, None]
        first = v[:, :1] + ga
        inner = jnp.minimum(v[:, :-1] + sub[s], v[:, 1:] + ga)
        t = jnp.concatenate([first, inner], axis=1) - cum_gap
        return jax.lax.associative_scan(jnp.minimum, t, axis=1) + cum_gap

    # a loop to the traced length m: padding rows are never run (under vmap, masked)
    v = jax.lax.fori_loop(0, m, row, jnp.broadcast_to(cum_gap, (n_rot, *cum_gap.shape)))
    index = jnp.broadcast_to(b_len.astype(jnp.int32)[None, None, :], (n_rot, 1, b_len.shape[0]))
    final = jnp.take_along_axis(v, index, axis=1)[:, 0]  # (rotation, R)
    final = jnp.where((rotation < m)[:, None], final, jnp.inf)
    return final.min(axis=0), jnp.argmin(final, axis=0).astype(jnp.int32)


_best_rotation_jit = jax.jit(best_rotation_arrays, static_argnames="n_rotations")


# --- numba -------------------------------------------------------------------------------


def _numba_inputs(observed: EncodedFingerprint, references: EncodedReferences, matrix):
    m = int(observed.length)
    symbols, compact = np.unique(observed.codes[:m], return_inverse=True)
    return (
        compact.astype(np.int64),
        symbols.astype(np.int64),
        np.ascontiguousarray(observed.weight[:m], np.float64),
        np.ascontiguousarray(observed.gap[:m], np.float64),
        np.ascontiguousarray(references.codes, np.int64),
        np.ascontiguousarray(references.weight, np.float64),
        np.ascontiguousarray(references.gap, np.float64),
        np.ascontiguousarray(references.length, np.int64),
        np.ascontiguousarray(matrix, np.float64),
    )


def _lanes(n_ref: int) -> int:
    # fewer lanes than references would only compute padding; keep a multiple of 8 (AVX)
    return min(_LANES, max(8, -(-n_ref // 8) * 8))


def _best_rotation_numba(observed, references, matrix, n_rot):
    args = _numba_inputs(observed, references, matrix)
    n_ref = references.codes.shape[0]
    return _align_numba.best_rotation_kernel(*args, n_rot, _lanes(n_ref))


def best_rotation_host(
    observed: EncodedFingerprint, references: EncodedReferences, matrix: np.ndarray
) -> jax.Array:
    """min_r GA(roll(a, r), b) for every b, by the numba kernel called from JAX.

    The same costs as :func:`best_rotation_arrays` (float, shape (R,)), usable inside
    ``jit`` and ``vmap`` through ``jax.pure_callback``: on a CPU it is the fast path for
    code that must stay jittable.  ``references`` and ``matrix`` are host constants.
    """
    refs = EncodedReferences(*(np.asarray(x) for x in references))
    matrix = np.asarray(matrix, np.float64)
    dtype = jnp.result_type(float)
    n_ref = refs.codes.shape[0]

    def host(codes, weight, gap, length):
        codes, weight, gap, length = (np.asarray(x) for x in (codes, weight, gap, length))
        batch = length.shape  # leading axes added by vmap
        flat = [x.reshape(-1, codes.shape[-1]) for x in (codes, weight, gap)]
        out = np.empty((int(np.prod(batch, dtype=int)), n_ref), dtype)
        for row, n in enumerate(length.reshape(-1)):
            one = EncodedFingerprint(flat[0][row], flat[1][row], flat[2][row], n)
            out[row] = _best_rotation_numba(one, refs, matrix, int(n))[0]
        return out.reshape(*batch, n_ref)

    codes, weight, gap, length = (jnp.asarray(x) for x in observed)
    shape = jax.ShapeDtypeStruct((*length.shape, n_ref), dtype)
    return jax.pure_callback(host, shape, codes, weight, gap, length, vmap_method="broadcast_all")


# --- public API --------------------------------------------------------------------------


def _rotations(observed, references, cost, n_rot, backend):
    a = _as_observed(observed, cost)
    refs = _as_references(references, cost)
    if resolve_backend(backend) == "numba":
        costs, shifts = _best_rotation_numba(a, refs, cost.matrix(), n_rot or int(a.length))
        return costs, shifts.astype(np.int64)
    costs, shifts = _best_rotation_jit(a, refs, cost.matrix(), n_rotations=n_rot)
    return np.asarray(costs, np.float64), np.asarray(shifts, np.int64)


def global_alignment(
    a: Fingerprint,
    b: Fingerprint,
    cost: CostModel,
    *,
    return_alignment: bool = False,
    backend: str | None = None,
) -> float | Alignment:
    """GA(a, b): the minimal cost of a global alignment of a with b (eq. 4.15–4.17).

    Returns the cost (dimensionless, ≥ 0), or with ``return_alignment=True`` an optimal
    :class:`Alignment` (computed on the CPU, for display).
    """
    if return_alignment:
        return _traceback(a, b, cost)
    costs, _ = _rotations(a, [b], cost, 1, backend)
    return float(costs[0])


def best_rotation(
    observed: Fingerprint | EncodedFingerprint,
    references: Sequence[Fingerprint] | EncodedReferences,
    cost: CostModel,
    *,
    backend: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """min_r GA(roll(observed, r), ref) for every reference, and the first r reaching it.

    Returns ``(costs, shifts)``: float64 and int64 arrays, one entry per reference; rotation
    r means the observed string read from its feature r on (:meth:`Fingerprint.roll`);
    :func:`heading_offset` turns it into radians.  ``references`` may be pre-encoded with
    :func:`encode_references` to save the encoding in a loop.
    """
    return _rotations(observed, references, cost, None, backend)


def top_k(
    observed: Fingerprint | EncodedFingerprint,
    references: Sequence[Fingerprint] | EncodedReferences,
    k: int,
    cost: CostModel,
    *,
    backend: str | None = None,
    prune: bool = True,
) -> Ranking:
    """The k references with the smallest best-rotation cost, exactly, best first.

    Ties are broken by the smaller reference index.  With ``prune`` (numba backend), the
    doubled-string lower bound of every reference is computed first and the exact cost only
    for references whose bound does not exceed the k-th best exact cost found; since no
    pruned reference can cost less than its bound, the answer is the unpruned one.
    """
    a = _as_observed(observed, cost)
    refs = _as_references(references, cost)
    n_ref = refs.codes.shape[0]
    if not 1 <= int(k) <= n_ref:
        raise DomainError(f"top_k: k = {k} must be between 1 and the {n_ref} references")
    k = int(k)
    if resolve_backend(backend) == "jax" or not prune:
        costs, shifts = _rotations(a, refs, cost, None, backend)
        order = np.lexsort((np.arange(n_ref), costs))[:k]
        return Ranking(order, costs[order], shifts[order])
    return _pruned_top_k(a, refs, k, cost)


def _subset(refs: EncodedReferences, index: np.ndarray) -> EncodedReferences:
    return EncodedReferences(*(x[index] for x in refs))


def _pruned_top_k(a: EncodedFingerprint, refs: EncodedReferences, k: int, cost: CostModel):
    matrix = cost.matrix()
    args = _numba_inputs(a, refs, matrix)
    n_ref = refs.codes.shape[0]
    n_rot = int(a.length)
    bounds = _align_numba.doubled_lower_bound_kernel(*args, _lanes(n_ref))
    order = np.argsort(bounds, kind="stable")
    # the references with the smallest bounds give a first k-th best cost; every reference
    # whose bound exceeds it is out, the rest is evaluated in one more call
    first = order[: max(4 * k, 2 * _LANES)]
    costs, shifts = _best_rotation_numba(a, _subset(refs, first), matrix, n_rot)
    index = first
    if len(first) < n_ref:
        kth = np.partition(costs, k - 1)[k - 1]
        rest = order[len(first) :]
        rest = rest[bounds[rest] <= kth]
        if len(rest):
            more_costs, more_shifts = _best_rotation_numba(a, _subset(refs, rest), matrix, n_rot)
            index = np.concatenate([first, rest])
            costs = np.concatenate([costs, more_costs])
            shifts = np.concatenate([shifts, more_shifts])
    best = np.lexsort((index, costs))[:k]
    return Ranking(index[best], costs[best], shifts[best].astype(np.int64))


# --- traceback and heading -------------------------------------------------------------


def _traceback(a: Fingerprint, b: Fingerprint, cost: CostModel) -> Alignment:
    ea, eb = cost.encode(a), cost.encode(b)
    matrix = cost.matrix()
    v = _align_numba.pair_matrix_kernel(
        ea.codes.astype(np.int64), ea.weight, ea.gap,
        eb.codes.astype(np.int64), eb.weight, eb.gap, matrix,
    )  # fmt: skip
    i, j = len(a), len(b)
    pairs: list[tuple[int | None, int | None]] = []
    while i > 0 or j > 0:
        # the move that reproduces the cell best (exactly, unless the compiler fused a
        # multiply-add); diagonal first, then an occlusion in b, then one in a
        moves = []
        if i > 0 and j > 0:
            sub = ea.weight[i - 1] * (matrix[ea.codes[i - 1], eb.codes[j - 1]] * eb.weight[j - 1])
            moves.append((v[i - 1, j - 1] + sub, (i - 1, j - 1)))
        if i > 0:
            moves.append((v[i - 1, j] + ea.gap[i - 1], (i - 1, None)))
        if j > 0:
            moves.append((v[i, j - 1] + eb.gap[j - 1], (None, j - 1)))
        _, pair = min(moves, key=lambda move: abs(move[0] - v[i, j]))
        pairs.append(pair)
        i, j = (i if pair[0] is None else i - 1), (j if pair[1] is None else j - 1)
    return Alignment(float(v[len(a), len(b)]), str(a), str(b), tuple(reversed(pairs)))


def heading_offset(
    observed: Fingerprint, reference: Fingerprint, shift: int, cost: CostModel
) -> float:
    """The heading offset δ, in radians on [-π, π), such that observed.rotate(δ) ≈ reference.

    The circular mean of (reference bearing − observed bearing) over the feature pairs of an
    optimal alignment of ``observed.roll(shift)`` with ``reference``; without any aligned
    pair, the difference of the first bearings.
    """
    rolled = observed.roll(shift)
    alignment = _traceback(rolled, reference, cost)
    diffs = [
        reference.features[j].angle - rolled.features[i].angle
        for i, j in alignment.pairs
        if i is not None and j is not None
    ]
    if not diffs:
        return wrap_angle(reference.features[0].angle - rolled.features[0].angle)
    return wrap_angle(math.atan2(sum(map(math.sin, diffs)), sum(map(math.cos, diffs))))
