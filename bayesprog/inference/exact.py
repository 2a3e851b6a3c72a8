"""Exact answers: every active term becomes a log-factor over its free variables given the
Known values, and the factors are contracted in log space along a path fixed at compile
time.

The function built here is pure — parameters and encoded Known values in, the
unnormalised log Σ_Unknown P(Searched Unknown Known) out — and is what a question jits
(once) and vmaps (for batches).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
import opt_einsum

from bayesprog.errors import QuestionError
from bayesprog.inference.contract import contraction_path, largest_step, log_contract
from bayesprog.inference.plan import Plan

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["diagnose", "exact_log_joint", "factor_builder"]

# Largest array (entries) an exact question may build in one contraction step: 2^26 float64
# entries are 512 MiB.  Beyond it the question is refused with a pointer to sampling.
MAX_STEP_ENTRIES = 2**26

# diagnostics per active term: 0 fine, 1 every entry is −inf (probability zero), 2 NaN.
ZERO, NAN = 1, 2


def factor_builder(program: Program, plan: Plan) -> Callable[[tuple, dict], list]:
    """A pure function (thetas of the active terms, encoded Known values) → the list of
    log-factors of the active terms, each of shape ``plan.layouts[i].shape``."""
    pieces = []
    for t, layout in zip(plan.terms, plan.layouts, strict=True):
        info = program.term_info(t)
        form = program.terms[t].form
        free_axes = [j for j, f in enumerate(layout.free) if f]
        axis_values = {}
        widths = []
        for pos, j in enumerate(free_axes):
            v = info.variables[j]
            shape = [1] * len(free_axes)
            shape[pos] = v.size
            axis_values[j] = np.reshape(v.axis_array(), shape)
            # A free left continuous variable is a density on grid cells: weigh by width.
            if j < len(info.left) and not np.all(v.log_cell_widths() == 0):
                widths.append(np.reshape(v.log_cell_widths(), shape))
        pieces.append((info, form, layout, axis_values, tuple(widths)))

    def build(thetas: tuple, known: dict) -> list:
        factors = []
        for theta, (info, form, layout, axis_values, widths) in zip(thetas, pieces, strict=True):
            values = [
                jnp.asarray(axis_values[j]) if j in axis_values else known[v.name]
                for j, v in enumerate(info.variables)
            ]
            lp = jnp.asarray(form.log_prob(theta, info, values, layout))
            if not jnp.issubdtype(lp.dtype, jnp.floating):
                lp = lp.astype(jnp.result_type(float))
            for w in widths:
                lp = lp + jnp.asarray(w, lp.dtype)
            factors.append(jnp.broadcast_to(lp, layout.shape))
        return factors

    return build


def diagnose(factors: list) -> jnp.ndarray:
    """Per factor: ZERO if it is −inf everywhere, NAN if it holds a NaN, else 0."""
    if not factors:
        return jnp.zeros((0,), jnp.int32)
    flags = [
        jnp.where(jnp.any(jnp.isnan(f)), NAN, jnp.where(jnp.all(f == -jnp.inf), ZERO, 0))
        for f in factors
    ]
    return jnp.stack(flags).astype(jnp.int32)


def exact_log_joint(program: Program, plan: Plan) -> tuple[Callable, dict]:
    """The pure function (thetas, known) → log Σ_U P(S U K) over the Searched axes, and
    facts about the contraction (path, factor labels, axis sizes)."""
    build = factor_builder(program, plan)
    symbols = {name: opt_einsum.get_symbol(i) for i, name in enumerate(plan.free)}
    sizes = {symbols[n]: program.variable(n).size for n in plan.free}
    labels, scalar = [], []
    for t, layout in zip(plan.terms, plan.layouts, strict=True):
        info = program.term_info(t)
        lab = "".join(symbols[v.name] for v, f in zip(info.variables, layout.free, strict=True)
                      if f)
        labels.append(lab)
        scalar.append(lab == "")
    out = "".join(symbols[n] for n in plan.searched)
    tensor_labels = [lab for lab, s in zip(labels, scalar, strict=True) if not s]
    path = contraction_path(tensor_labels, sizes, out)
    largest = largest_step(tensor_labels, sizes, out, path)
    if largest > MAX_STEP_ENTRIES:
        raise QuestionError(
            f"exact inference for P({' '.join(plan.searched)} | {' '.join(plan.known)}) would "
            f"build an array of {largest:,} entries (limit {MAX_STEP_ENTRIES:,}); use "
            "method='likelihood_weighting'"
        )

    def log_joint(thetas: tuple, known: dict) -> jnp.ndarray:
        factors = build(thetas, known)
        tensors = [f for f, s in zip(factors, scalar, strict=True) if not s]
        constant = sum((f for f, s in zip(factors, scalar, strict=True) if s), jnp.zeros(()))
        return log_contract(tensors, tensor_labels, out, path) + constant

    info = {"path": path, "labels": tuple(labels), "sizes": sizes, "largest": largest}
    return log_joint, info

