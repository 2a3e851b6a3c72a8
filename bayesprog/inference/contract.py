"""Sum-product contraction of log-space factors along a path chosen once, in plain Python.

A factor is an array of log-probabilities with one axis per labelled variable.  The
contraction log Σ_{summed} Π_f exp(f) is done as a sequence of pairwise steps, each of one
of two kinds:

- ``"log"``: broadcast the factors over the union of their axes, add, and log-sum-exp out
  the variables no later step needs.  Exact in log space whatever the values (no underflow
  of products whose terms are individually tiny), which matters for continuous evidence
  whose log-densities reach −10³.
- ``"exp"``: shift each factor by its maximum m_f, exponentiate, sum the products as a
  batched matrix product, then take the log and add Σ m_f back.  This never builds the
  union of the axes and costs no exponential per union entry; it is exact (no entry
  underflows) when the factors' spreads — max minus min over their finite entries — add
  up to less than what the float type can hold (:func:`exp_budget`).

When the spreads of all the factors together fit, the whole contraction is done in
probability space (``"prob"``): each factor is shifted and exponentiated once, and one log
is taken at the end.  Which kind each step is comes from bounds on the factors' spreads
known before any evidence is seen (:func:`step_modes`; a table's spread bounds that of any
of its slices, and a step's result spreads at most by the sum of its operands' spreads
plus the log of the number of summed entries); without bounds every step is ``"log"``.

The order of the steps is a greedy variable-elimination order (:func:`elimination_path`):
eliminate next the variable whose factors' union is smallest, combining its factors
pairwise, smallest first.  It is computed once per question, in time about linear in the
number of factors.

Length: the elimination planner and the two contractions (log space and probability
space) share the product-planning helpers and are read together.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
import opt_einsum

__all__ = [
    "Elimination",
    "ProbPlan",
    "contraction_path",
    "elimination_path",
    "exp_budget",
    "largest_step",
    "log_contract",
    "logsumexp",
    "plan_elimination",
    "plan_prob",
    "prob_contract",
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
    return plan_elimination(labels, sizes, out).path


class Elimination(NamedTuple):
    """:func:`plan_elimination`'s result: the path, the entries of the largest union a
    step spans (:func:`largest_step`), and the probability-space program of the path
    (:func:`plan_prob`)."""

    path: list[tuple[int, ...]]
    largest: int
    prob: ProbPlan


def plan_elimination(labels: Sequence[str], sizes: dict[str, int], out: str) -> Elimination:
    """The path of :func:`elimination_path` with, planned in the same pass, its largest
    step and its probability-space program."""
    keep = set(out)
    scopes: dict[int, str] = dict(enumerate(labels))  # operand id → its labels, in order
    holders: dict[str, set[int]] = {}
    for i, lab in scopes.items():
        for c in lab:
            holders.setdefault(c, set()).add(i)
    ops = list(range(len(labels)))  # ids in the current operand list, opt_einsum style
    path: list[tuple[int, ...]] = []
    steps: list[tuple[tuple[int, ...], _ProductSpec]] = []
    largest = max((math.prod(sizes[c] for c in lab) for lab in labels), default=1)
    next_id = len(labels)

    def entries(lab: str) -> int:
        n = 1
        for c in lab:
            n *= sizes[c]
        return n

    def cost(c: str) -> tuple[int, int, str]:
        union: set[str] = set()
        for i in holders[c]:
            union.update(scopes[i])
        n = 1
        for x in union:
            n *= sizes[x]
        return (n, len(holders[c]), c)

    def run(chosen: list[int]) -> int:
        nonlocal next_id, largest
        pairs = sorted((ops.index(i), i) for i in chosen)
        positions = tuple(p for p, _ in pairs)
        ordered = [i for _, i in pairs]
        labs = [scopes.pop(i) for i in ordered]
        for i in ordered:
            ops.remove(i)
        for lab, i in zip(labs, ordered, strict=True):
            for c in lab:
                holders[c].discard(i)
        # Labels no other operand holds and not searched are summed out by this step.
        needed = {c for lab in labs for c in lab if c in keep or holders[c]}
        spec, result = _plan_product(labs, needed, sizes)
        largest = max(largest, math.prod(sizes[c] for c in set("".join(labs))))
        path.append(positions)
        steps.append((positions, spec))
        new = next_id
        next_id += 1
        scopes[new] = result
        for c in result:
            holders[c].add(new)
        ops.append(new)
        return new

    heap = [cost(c) for c in holders if c not in keep]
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
        bucket = sorted(holders[c], key=lambda i: (entries(scopes[i]), i))
        if len(bucket) == 1:
            new = run(bucket)  # sum the variable out of its only factor
        else:
            while len(bucket) > 1:
                new = run(bucket[:2])
                bucket = sorted([new, *bucket[2:]], key=lambda i: (entries(scopes[i]), i))
            new = bucket[0]
        for x in scopes[new]:
            if x not in keep and x not in done:
                heapq.heappush(heap, cost(x))
    while len(ops) > 1:
        run(sorted(ops, key=lambda i: (entries(scopes[i]), i))[:2])
    if ops:
        # The last operand holds the Searched labels only: put them in the order of out.
        steps.append(((0,), _plan_product([scopes[ops[0]]], keep, sizes, out)[0]))
    return Elimination(path, largest, ProbPlan(tuple(steps)))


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
) -> tuple[str, ...] | str:
    """The kind of each step of ``path`` ("exp" or "log", see the module docstring) given
    upper bounds ``spreads`` on the spread of each factor (``math.inf`` where unknown); or
    "prob" when the whole contraction can be done in probability space
    (:func:`prob_contract`): the spreads add up to less than ``budget``, and so do the logs of
    the sizes of the summed labels (the most the shifted products can grow)."""
    summed_all = set().union(*(set(lab) for lab in labels)) - set(out)
    growth = sum(math.log(sizes[c]) for c in summed_all)
    if sum(float(s) for s in spreads) <= budget and growth <= budget:
        return "prob"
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
    count: dict[str, int] = {}
    for op in ops:
        for c in op:
            count[c] = count.get(c, 0) + 1
    outs = set(out)
    for step in path:
        chosen = [ops[i] for i in step]
        union = set().union(*chosen)
        largest = max(largest, _size(union, sizes))
        inside: dict[str, int] = {}
        for op in chosen:
            for c in op:
                inside[c] = inside.get(c, 0) + 1
        result = {c for c in union if c in outs or count[c] > inside[c]}
        for c, k in inside.items():
            count[c] -= k
        for c in result:
            count[c] += 1
        ops = [op for i, op in enumerate(ops) if i not in step]
        ops.append(result)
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


def _product(
    operands: Sequence[tuple[Any, str]], keep: set[str], xp: Any
) -> tuple[Any, str]:
    """Σ over the labels not kept of the product of one or two non-negative arrays, as a
    batched matrix product (labels summed out of one operand alone are summed first)."""
    union = _union(operands)
    kept = "".join(c for c in union if c in keep)
    reduced = []
    for i, (g, lab) in enumerate(operands):
        others = set().union(*(set(lb) for j, (_, lb) in enumerate(operands) if j != i))
        own = tuple(n for n, c in enumerate(lab) if c not in keep and c not in others)
        if own:
            g = xp.sum(g, axis=own)
            lab = "".join(c for c in lab if c in keep or c in others)
        reduced.append((g, lab))
    if len(reduced) == 1:
        (g, lab), = reduced
        return (g if lab == kept else xp.transpose(g, [lab.index(c) for c in kept])), kept
    (g, la), (h, lb) = reduced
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
    return product, kept


def _shifted(x: Any, xp: Any) -> tuple[Any, Any]:
    """exp(x − max x) and max x (0 where x is −inf everywhere)."""
    if xp is np:  # the same numbers, without array operations on a scalar
        m = float(np.max(x)) if x.size else 0.0
        m = m if math.isfinite(m) else 0.0
        return np.exp(x - m), m
    m = xp.max(x)
    m = xp.where(xp.isfinite(m), m, 0.0)
    return xp.exp(x - m), m


def _combine_exp(
    operands: Sequence[tuple[Any, str]], keep: set[str], xp: Any
) -> tuple[Any, str]:
    """An ``"exp"`` step: log Σ exp(f − max f)·exp(g − max g) + max f + max g, the sum
    done as a batched matrix product (see the module docstring).  One or two operands."""
    scaled, offset = [], None
    for x, lab in operands:
        g, m = _shifted(x, xp)
        scaled.append((g, lab))
        offset = m if offset is None else offset + m
    product, kept = _product(scaled, keep, xp)
    return xp.log(product) + offset, kept


def _order(x: Any, lab: str, order: list[str], xp: Any) -> Any:
    perm = [lab.index(c) for c in order]
    return x if perm == list(range(len(lab))) else xp.transpose(x, perm)


class _ProductSpec(NamedTuple):
    """The array operations of one :func:`_product`, planned from labels and sizes."""

    sums: tuple[tuple[int, ...], ...]  # per operand: axes summed out of it alone
    perms: tuple[tuple[int, ...] | None, ...]  # per operand: transpose before reshaping
    shapes: tuple[tuple[int, ...], ...]  # per operand: (batch, rows, inner) / (batch, inner, cols)
    out_shape: tuple[int, ...]
    out_perm: tuple[int, ...] | None


def _plan_product(labels: Sequence[str], keep: set[str], sizes: dict[str, int],
                  target: str | None = None) -> tuple[_ProductSpec, str]:
    """:func:`_product` planned once (one or two operands): its operations and the labels
    of its result (in the order ``target`` when given)."""
    if len(labels) == 1:
        (lab,) = labels
        own = tuple(n for n, c in enumerate(lab) if c not in keep)
        reduced = "".join(c for c in lab if c in keep) if own else lab
        kept = reduced if target is None else target
        perm = None if reduced == kept else tuple(reduced.index(c) for c in kept)
        return _ProductSpec((own,), (None,), ((),), (), perm), kept
    la, lb = labels
    in_a, in_b = set(la), set(lb)
    own_a = tuple(n for n, c in enumerate(la) if c not in keep and c not in in_b)
    own_b = tuple(n for n, c in enumerate(lb) if c not in keep and c not in in_a)
    if own_a:
        la = "".join(c for c in la if c in keep or c in in_b)
    if own_b:
        lb = "".join(c for c in lb if c in keep or c in in_a)
    batch, summed, left = [], [], []
    nb = ns = nl = nr = 1
    for c in la:
        if c in in_b:
            if c in keep:
                batch.append(c)
                nb *= sizes[c]
            else:
                summed.append(c)
                ns *= sizes[c]
        else:
            left.append(c)
            nl *= sizes[c]
    right = []
    for c in lb:
        if c not in in_a:
            right.append(c)
            nr *= sizes[c]
    order_a = batch + left + summed
    order_b = batch + summed + right
    perm_a = tuple(la.index(c) for c in order_a)
    perm_b = tuple(lb.index(c) for c in order_b)
    done = "".join(batch + left + right)
    if target is None:
        union = la + "".join(c for c in lb if c not in in_a)
        kept = "".join(c for c in union if c in keep)
    else:
        kept = target
    spec = _ProductSpec(
        (own_a, own_b),
        (None if perm_a == tuple(range(len(la))) else perm_a,
         None if perm_b == tuple(range(len(lb))) else perm_b),
        ((nb, nl, ns), (nb, ns, nr)),
        tuple(sizes[c] for c in done),
        None if done == kept else tuple(done.index(c) for c in kept),
    )
    return spec, kept


def _apply_product(arrays: Sequence[Any], spec: _ProductSpec, xp: Any = None) -> Any:
    """The operations of ``spec`` on one or two arrays (numpy or JAX: array methods only)."""
    ops = []
    for x, axes, perm in zip(arrays, spec.sums, spec.perms, strict=True):
        if axes:
            x = x.sum(axis=axes)
        if perm is not None:
            x = x.transpose(perm)
        ops.append(x)
    if len(ops) == 1:
        return ops[0] if spec.out_perm is None else ops[0].transpose(spec.out_perm)
    product = (ops[0].reshape(spec.shapes[0]) @ ops[1].reshape(spec.shapes[1])).reshape(
        spec.out_shape)
    return product if spec.out_perm is None else product.transpose(spec.out_perm)


class ProbPlan(NamedTuple):
    """:func:`prob_contract` planned once: per step, the positions it takes and the
    operations of its product; the final steps combine what is left."""

    steps: tuple[tuple[tuple[int, ...], _ProductSpec], ...]


def plan_prob(labels: Sequence[str], sizes: dict[str, int], out: str,
              path: Sequence[tuple[int, ...]]) -> ProbPlan:
    """The operations of :func:`prob_contract` along ``path`` (pairs or single operands);
    what is left after the path is combined pairwise, then summed to ``out``."""
    ops = list(labels)
    steps = []
    count: dict[str, int] = {}  # how many current operands hold each label
    for lab in ops:
        for c in lab:
            count[c] = count.get(c, 0) + 1
    outs = set(out)

    def add(step: tuple[int, ...], target: str | None = None) -> None:
        nonlocal ops
        chosen = [ops[i] for i in step]
        inside: dict[str, int] = {}
        for lab in chosen:
            for c in lab:
                inside[c] = inside.get(c, 0) + 1
        needed = {c for c, k in inside.items() if c in outs or count[c] > k}
        spec, result = _plan_product(chosen, needed, sizes, target)
        for c, k in inside.items():
            count[c] -= k
        for c in result:
            count[c] += 1
        steps.append((tuple(step), spec))
        ops = [lab for i, lab in enumerate(ops) if i not in step]
        ops.append(result)

    for step in path:
        add(tuple(step))
    while len(ops) > 1:
        add((0, 1))
    if ops:
        add((0,), out)
    return ProbPlan(tuple(steps))


def prob_contract(
    factors: Sequence[Any],
    labels: Sequence[str],
    out: str,
    path: Sequence[tuple[int, ...]],
    xp: Any = jnp,
    plan: ProbPlan | None = None,
    sizes: dict[str, int] | None = None,
) -> Any:
    """:func:`log_contract` done in probability space from start to end: every factor shifted
    by its maximum and exponentiated once, the path's products and sums on the shifted
    probabilities (as batched matrix products planned once, :func:`plan_prob`), one log at
    the end.  Exact (no entry under- or overflows) when the factors' spreads and the log of
    the number of summed entries each add up to less than :func:`exp_budget` (``"prob"``
    in :func:`step_modes`)."""
    if not factors:
        return xp.zeros(())
    if plan is None:
        if sizes is None:
            sizes = {c: n for x, lab in zip(factors, labels, strict=True)
                     for c, n in zip(lab, x.shape, strict=True)}
        plan = plan_prob(labels, sizes, out, path)
    ops, offset = [], None
    for x in factors:
        g, m = _shifted(x, xp)
        ops.append(g)
        offset = m if offset is None else offset + m
    for step, spec in plan.steps:
        chosen = [ops[i] for i in step]
        ops = [x for i, x in enumerate(ops) if i not in step]
        ops.append(_apply_product(chosen, spec, xp))
    return xp.log(ops[0]) + offset


def log_contract(
    factors: Sequence[Any],
    labels: Sequence[str],
    out: str,
    path: Sequence[tuple[int, ...]],
    xp: Any = jnp,
    modes: Sequence[str] | str | None = None,
    plan: ProbPlan | None = None,
) -> Any:
    """log Σ_{labels not in out} Π_f exp(factors[f]), with axes in the order of ``out``.

    ``xp`` is ``jax.numpy`` (inside a jitted function) or ``numpy`` (an eager answer): the
    same steps in the same order, so both agree to rounding.  ``modes`` gives each step's
    kind (default: every step ``"log"``), or is ``"prob"`` for :func:`prob_contract`."""
    if isinstance(modes, str) and modes == "prob":
        return prob_contract(factors, labels, out, path, xp, plan)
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
