"""Sum-product contraction of log-space factors along a path chosen once, in plain Python.

A factor is an array of log-probabilities with one axis per labelled variable.  The
contraction log Σ_{summed} Π_f exp(f) is done as a sequence of pairwise steps, each of one
of two kinds:

- ``"log"``: broadcast the factors over the union of their axes, add, and log-sum-exp out
  the variables no later step needs.  Exact in log space whatever the values (no underflow
  of products whose terms are individually tiny), which matters for continuous evidence
  whose log-densities reach −10³.
- ``"exp"``: shift each factor by its maximum m_f, exponentiate, and contract with an
  sum the products as a batched matrix product, then take the log and add Σ m_f back.  This never
  builds the union of the axes and costs no exponential per union entry; it is exact
  (no entry underflows) when the factors' spreads — max minus min over their finite
  entries — add up to less than what the float type can hold (:func:`exp_budget`).

Which kind each step is comes from bounds on the factors' spreads known before any
evidence is seen (:func:`step_modes`; a table's spread bounds that of any of its slices,
and a step's result spreads at most by the sum of its operands' spreads plus the log of the
number of summed entries); without bounds every step is ``"log"``.

The order of the steps is a greedy variable-elimination order (:func:`elimination_path`):
eliminate next the variable whose factors' union is smallest, combining its factors
pairwise, smallest first.  It is computed once per question, in time about linear in the
number of factors.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np
import opt_einsum

__all__ = [
    "contraction_path",
    "elimination_path",
    "exp_budget",
    "largest_step",
    "log_contract",
    "logsumexp",
    "step_modes",
]

def logsumexp(x: Any, axes: tuple[int, ...], xp: Any = jnp) -> Any:
    """log Σ exp(x) over ``axes``; −inf (not NaN) where every summed entry is −inf.  ``xp``
    is the array module: ``jax.numpy`` (traced, jitted) or ``numpy`` (eager answers), the same
    operations in the same order either way."""
    if not axes:
        return x
    m = xp.max(x, axis=axes, keepdims=True)
    m = xp.where(xp.isfinite(m), m, 0.0)
    return xp.log(xp.sum(xp.exp(x - m), axis=axes)) + xp.squeeze(m, axis=axes)


def contraction_path(
    labels: Sequence[str], sizes: dict[str, int], out: str, optimize: str = "auto"
) -> list[tuple[int, ...]]:
    """The pairwise contraction order of factors with axis ``labels`` (one string of
    single-character labels per factor) into the labels ``out``.

    ``optimize`` is "auto" (:func:`elimination_path`) or an ``opt_einsum`` strategy
    ("dp", "greedy", ...).
    """
    if len(labels) <= 1:
        return [tuple(range(len(labels)))] if labels else []
    if optimize == "auto":
        return elimination_path(labels, sizes, out)
    eq = ",".join(labels) + "->" + out
    shapes = [tuple(sizes[c] for c in lab) for lab in labels]
    path, _ = opt_einsum.contract_path(eq, *shapes, shapes=True, optimize=optimize)
    return [tuple(step) for step in path]


def elimination_path(
    labels: Sequence[str], sizes: dict[str, int], out: str
) -> list[tuple[int, ...]]:
    """A pairwise path (opt_einsum's convention: the operands at the given positions of the
    current list are removed and their product appended) that eliminates the summed
    variables one at a time, the one whose factors span the fewest entries first (ties: the
    fewest factors, then label order), combining a variable's factors pairwise, smallest
    first; what remains (factors over ``out`` only, or disconnected ones) is combined
    last, smallest first.  Ends with a single operand."""
    keep = set(out)
    factors: dict[int, frozenset[str]] = {i: frozenset(lab) for i, lab in enumerate(labels)}
    holders: dict[str, set[int]] = {}
    for i, lab in factors.items():
        for c in lab:
            holders.setdefault(c, set()).add(i)
    ops = list(range(len(labels)))  # ids in the current operand list, opt_einsum style
    path: list[tuple[int, ...]] = []
    next_id = len(labels)

    def entries(scope: frozenset[str] | set[str]) -> int:
        n = 1
        for c in scope:
            n *= sizes[c]
        return n

    def cost(c: str) -> tuple[int, int, str]:
        union: set[str] = set()
        for i in holders[c]:
            union |= factors[i]
        return (entries(union), len(holders[c]), c)

    def combine(a: int, b: int) -> int:
        nonlocal next_id
        path.append(tuple(sorted((ops.index(a), ops.index(b)))))
        ops.remove(a)
        ops.remove(b)
        scope = factors.pop(a) | factors.pop(b)
        for c in scope:
            holders[c].discard(a)
            holders[c].discard(b)
        new = next_id
        next_id += 1
        # Labels no other factor holds and not searched are summed out by this step.
        scope = frozenset(c for c in scope if c in keep or holders[c])
        factors[new] = scope
        for c in scope:
            holders[c].add(new)
        ops.append(new)
        return new

    summed = {c for c in holders if c not in keep}
    heap = [cost(c) for c in summed]
    heapq.heapify(heap)
    done: set[str] = set()
    while heap:
        entry = heapq.heappop(heap)
        c = entry[2]
        if c in done:
            continue
        if not holders[c]:  # summed out already, with the variable of an earlier step
            done.add(c)
            continue
        fresh = cost(c)
        if fresh != entry:
            heapq.heappush(heap, fresh)
            continue
        done.add(c)
        bucket = sorted(holders[c], key=lambda i: (entries(factors[i]), i))
        if len(bucket) == 1:
            # Sum the variable out of its only factor (a single-operand step).
            (a,) = bucket
            path.append((ops.index(a),))
            ops.remove(a)
            scope = factors.pop(a)
            for x in scope:
                holders[x].discard(a)
            new = next_id
            next_id += 1
            scope = frozenset(x for x in scope if x != c and (x in keep or holders[x]))
            factors[new] = scope
            for x in scope:
                holders[x].add(new)
            ops.append(new)
            neighbours = scope
        else:
            while len(bucket) > 1:
                a, b = bucket[0], bucket[1]
                new = combine(a, b)
                bucket = sorted([new, *bucket[2:]], key=lambda i: (entries(factors[i]), i))
            neighbours = factors[bucket[0]]
        for x in neighbours:
            if x not in keep and x not in done:
                heapq.heappush(heap, cost(x))
    while len(ops) > 1:
        a, b = sorted(ops, key=lambda i: (entries(factors[i]), i))[:2]
        combine(a, b)
    return path


def exp_budget(dtype: Any) -> float:
    """Largest total spread (nats) of the operands of an ``"exp"`` step: their shifted
    product stays a normal number of ``dtype`` (≈ 600 for float64, 75 for float32)."""
    return 0.85 * -math.log(float(np.finfo(np.dtype(dtype)).tiny))


def step_modes(
    labels: Sequence[str],
    sizes: dict[str, int],
    out: str,
    path: Sequence[tuple[int, ...]],
    spreads: Sequence[float],
    budget: float,
) -> tuple[str, ...]:
    """The kind of each step of ``path`` ("exp" or "log", see the module docstring) given
    upper bounds ``spreads`` on the spread of each factor (``math.inf`` where unknown)."""
    ops = [(set(lab), float(s)) for lab, s in zip(labels, spreads, strict=True)]
    modes = []
    for step in path:
        chosen = [ops[i] for i in step]
        rest = [op for i, op in enumerate(ops) if i not in step]
        needed = set(out).union(*(lab for lab, _ in rest))
        union = set().union(*(lab for lab, _ in chosen))
        total = sum(s for _, s in chosen)
        summed = union - needed
        exp_ok = total <= budget and len(step) <= 2
        modes.append("exp" if exp_ok else "log")
        spread = total + math.log(_size(summed, sizes)) if summed else total
        ops = [*rest, (union & needed, spread)]
    return tuple(modes)


def largest_step(
    labels: Sequence[str], sizes: dict[str, int], out: str, path: Sequence[tuple[int, ...]]
) -> int:
    """Entries of the largest broadcast array a :func:`log_contract` step builds (the union
    of the axes of the factors it combines), for memory checks before compiling."""
    ops = [set(lab) for lab in labels]
    largest = max((_size(op, sizes) for op in ops), default=1)
    for step in path:
        union = set().union(*(ops[i] for i in step))
        rest = [op for i, op in enumerate(ops) if i not in step]
        needed = set(out).union(*rest)
        largest = max(largest, _size(union, sizes))
        ops = [*rest, union & needed]
    if len(ops) > 1:
        largest = max(largest, _size(set().union(*ops), sizes))
    return largest


def _size(labels: set[str], sizes: dict[str, int]) -> int:
    n = 1
    for c in labels:
        n *= sizes[c]
    return n


def _align(x: Any, labels: str, union: str, xp: Any) -> Any:
    """``x`` with axes reordered and singleton axes inserted to follow ``union``."""
    order = sorted(range(len(labels)), key=lambda i: union.index(labels[i]))
    x = xp.transpose(x, order) if order != list(range(len(labels))) else x
    present = set(labels)
    shape = tuple(x.shape[[labels[i] for i in order].index(c)] if c in present else 1
                  for c in union)
    return xp.reshape(x, shape)


def _union(operands: Sequence[tuple[Any, str]]) -> str:
    union = ""
    for _, lab in operands:
        union += "".join(c for c in lab if c not in union)
    return union


def _combine(
    operands: Sequence[tuple[Any, str]], keep: set[str], xp: Any
) -> tuple[Any, str]:
    """A ``"log"`` step: broadcast-add in log space, log-sum-exp the labels not kept."""
    union = _union(operands)
    total = None
    for x, lab in operands:
        aligned = _align(x, lab, union, xp)
        total = aligned if total is None else total + aligned
    summed = tuple(i for i, c in enumerate(union) if c not in keep)
    kept = "".join(c for c in union if c in keep)
    return logsumexp(total, summed, xp), kept


def _combine_exp(
    operands: Sequence[tuple[Any, str]], keep: set[str], xp: Any
) -> tuple[Any, str]:
    """An ``"exp"`` step: log Σ exp(f − max f)·exp(g − max g) + max f + max g, the sum
    done as a batched matrix product (see the module docstring).  One or two operands."""
    union = _union(operands)
    kept = "".join(c for c in union if c in keep)
    scaled, offset = [], None
    for x, lab in operands:
        m = xp.max(x)
        m = xp.where(xp.isfinite(m), m, 0.0)
        g = xp.exp(x - m)
        others = set().union(*(set(lb) for _, lb in operands if lb is not lab))
        own = tuple(i for i, c in enumerate(lab) if c not in keep and c not in others)
        if own:  # labels summed out of this operand alone
            g = xp.sum(g, axis=own)
            lab = "".join(c for c in lab if c in keep or c in others)
        scaled.append((g, lab))
        offset = m if offset is None else offset + m
    if len(scaled) == 1:
        (g, lab), = scaled
        product = g if lab == kept else xp.transpose(g, [lab.index(c) for c in kept])
        return xp.log(product) + offset, kept
    (g, la), (h, lb) = scaled
    batch = [c for c in la if c in lb and c in keep]
    summed = [c for c in la if c in lb and c not in keep]
    left = [c for c in la if c not in lb]
    right = [c for c in lb if c not in la]
    sizes = {c: n for lab, x in ((la, g), (lb, h)) for c, n in zip(lab, x.shape, strict=True)}
    nb = math.prod(sizes[c] for c in batch)
    nl = math.prod(sizes[c] for c in left)
    ns = math.prod(sizes[c] for c in summed)
    nr = math.prod(sizes[c] for c in right)
    g = xp.reshape(_order(g, la, batch + left + summed, xp), (nb, nl, ns))
    h = xp.reshape(_order(h, lb, batch + summed + right, xp), (nb, ns, nr))
    product = xp.reshape(xp.matmul(g, h), tuple(sizes[c] for c in batch + left + right))
    done = "".join(batch + left + right)
    if done != kept:
        product = xp.transpose(product, [done.index(c) for c in kept])
    return xp.log(product) + offset, kept


def _order(x: Any, lab: str, order: list[str], xp: Any) -> Any:
    perm = [lab.index(c) for c in order]
    return x if perm == list(range(len(lab))) else xp.transpose(x, perm)


def log_contract(
    factors: Sequence[Any],
    labels: Sequence[str],
    out: str,
    path: Sequence[tuple[int, ...]],
    xp: Any = jnp,
    modes: Sequence[str] | None = None,
) -> Any:
    """log Σ_{labels not in out} Π_f exp(factors[f]), with axes in the order of ``out``.

    ``xp`` is ``jax.numpy`` (inside a jitted function) or ``numpy`` (an eager answer): the
    same steps in the same order, so both agree to rounding.  ``modes`` gives each step's
    kind (default: every step ``"log"``)."""
    ops = list(zip(factors, labels, strict=True))
    for n, step in enumerate(path):
        chosen = [ops[i] for i in step]
        rest = [op for i, op in enumerate(ops) if i not in step]
        needed = set(out)
        for _, lab in rest:
            needed.update(lab)
        kind = _combine_exp if modes is not None and modes[n] == "exp" else _combine
        ops = [*rest, kind(chosen, needed, xp)]
    if not ops:
        return xp.zeros(())
    if len(ops) > 1:
        ops = [_combine(ops, set(out), xp)]
    x, lab = ops[0]
    extra = tuple(i for i, c in enumerate(lab) if c not in out)
    if extra:
        x = logsumexp(x, extra, xp)
        lab = "".join(c for c in lab if c in out)
    if lab != out:
        x = xp.transpose(x, [lab.index(c) for c in out])
    return x
