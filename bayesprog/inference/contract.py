"""Sum-product contraction of log-space factors along a path chosen once, in plain Python.

A factor is an array of log-probabilities with one axis per labelled variable.  The
contraction log Σ_{summed} Π_f exp(f) is done as a sequence of pairwise steps: broadcast
the two factors over the union of their axes, add, and log-sum-exp out the variables no
later step needs.  Each step is exact in log space (no underflow of products whose terms
are individually tiny), which matters for continuous evidence whose log-densities reach
−10³.  The order of the steps comes from ``opt_einsum.contract_path`` on the factor
shapes, so it is computed once per question.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import opt_einsum

__all__ = ["contraction_path", "largest_step", "log_contract", "logsumexp"]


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

    ``optimize`` is an ``opt_einsum`` strategy; "auto" takes dynamic programming (the
    cheapest path) up to 12 factors and the greedy heuristic beyond, where dynamic
    programming can take seconds (27-factor insurance: 1.9 s against 1 ms).
    """
    if len(labels) <= 1:
        return [tuple(range(len(labels)))] if labels else []
    eq = ",".join(labels) + "->" + out
    shapes = [tuple(sizes[c] for c in lab) for lab in labels]
    if optimize == "auto":
        optimize = "dp" if len(labels) <= 12 else "greedy"
    path, _ = opt_einsum.contract_path(eq, *shapes, shapes=True, optimize=optimize)
    return [tuple(step) for step in path]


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


def _combine(
    operands: Sequence[tuple[Any, str]], keep: set[str], xp: Any
) -> tuple[Any, str]:
    union = ""
    for _, lab in operands:
        union += "".join(c for c in lab if c not in union)
    total = None
    for x, lab in operands:
        aligned = _align(x, lab, union, xp)
        total = aligned if total is None else total + aligned
    summed = tuple(i for i, c in enumerate(union) if c not in keep)
    kept = "".join(c for c in union if c in keep)
    return logsumexp(total, summed, xp), kept


def log_contract(
    factors: Sequence[Any],
    labels: Sequence[str],
    out: str,
    path: Sequence[tuple[int, ...]],
    xp: Any = jnp,
) -> Any:
    """log Σ_{labels not in out} Π_f exp(factors[f]), with axes in the order of ``out``.

    ``xp`` is ``jax.numpy`` (inside a jitted function) or ``numpy`` (an eager answer): the
    same steps in the same order, so both agree to rounding."""
    ops = list(zip(factors, labels, strict=True))
    for step in path:
        chosen = [ops[i] for i in step]
        rest = [op for i, op in enumerate(ops) if i not in step]
        needed = set(out)
        for _, lab in rest:
            needed.update(lab)
        ops = [*rest, _combine(chosen, needed, xp)]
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
