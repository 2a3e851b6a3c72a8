"""Approximate answers by likelihood weighting, for programs whose exact contraction is
too large.

Each sample draws the free variables of the active terms in topological order, each from
its own term given the values drawn for its parents (a variable with an axis from the
normalised log-factor over that axis, a continuous one from its form's sampler), and
weighs the sample by Π P(k | parents) over the Known variables.  Then
P(Searched = s | Known) ≈ Σ_i w_i 1[s_i = s] / Σ_i w_i, with the delta-method standard
error sqrt(Σ_i w̃_i² (1[s_i = s] − p_s)²) where w̃ are the normalised weights.  The PRNG
key is explicit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import QuestionError
from bayesprog.forms.base import Layout
from bayesprog.inference.contract import logsumexp
from bayesprog.inference.exact import diagnose
from bayesprog.inference.plan import Plan
from bayesprog.variables import Discrete

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["inverse_cdf", "likelihood_weighting"]


def inverse_cdf(logits: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """The index i drawn with probability ∝ exp(logits[i]) by the uniform u ∈ (0, 1):
    the first i whose cumulative mass reaches u × total (zero-mass entries are never drawn)."""
    top = jnp.max(logits)
    weights = jnp.exp(logits - jnp.where(jnp.isfinite(top), top, 0.0))
    cdf = jnp.cumsum(weights)
    i = jnp.sum(cdf < u * cdf[-1])
    return jnp.minimum(i, logits.shape[0] - 1).astype(jnp.int32)


def likelihood_weighting(program: Program, plan: Plan, samples: int) -> Callable:
    """The pure function (thetas, known, key) → (log p over the Searched axes, standard
    error of p, estimated log P(Searched Known), per-term diagnostics)."""
    free = set(plan.free)
    steps = []
    for t in plan.terms:
        info = program.term_info(t)
        form = program.terms[t].form
        left_free = [v.name in free for v in info.left]
        if any(left_free) and not all(left_free):
            raise QuestionError(
                f"likelihood weighting cannot sample term {info.label}: some of its left "
                "variables are Known and some are not"
            )
        if not any(left_free):
            steps.append(("weigh", t, info, form, None))
            continue
        if all(v.enumerable for v in info.left):
            n_left = len(info.left)
            flags = (True,) * n_left + (False,) * len(info.right)
            shape = tuple(v.size for v in info.left)
            axes = []
            for j, v in enumerate(info.left):
                s = [1] * n_left
                s[j] = v.size
                axes.append(np.reshape(v.axis_array(), s))
            widths = sum(
                (np.reshape(v.log_cell_widths(), [v.size if i == j else 1 for i in range(n_left)])
                 for j, v in enumerate(info.left)),
                np.zeros(shape),
            )
            steps.append(("draw", t, info, form, (Layout(flags, shape), axes, widths)))
        else:
            if not form.can_sample:
                raise QuestionError(
                    f"likelihood weighting cannot draw {info.left[0].name} from "
                    f"{form.describe()}: give the variable a grid (Real) or bins (Angle)"
                )
            steps.append(("continuous", t, info, form, None))
    searched = [program.variable(n) for n in plan.searched]
    shape = tuple(v.size for v in searched)
    n_cells = int(np.prod(shape))
    weigh_terms = [i for i, s in enumerate(steps) if s[0] == "weigh"]

    def one_sample(thetas, known, uniforms):
        drawn: dict = {}
        index: dict = {}
        logw = []
        for (kind, _, info, form, extra), theta, u in zip(steps, thetas, uniforms, strict=False):
            values = [drawn[v.name] if v.name in drawn else known.get(v.name)
                      for v in info.variables]
            if kind == "weigh":
                layout = Layout((False,) * len(values), ())
                lp = jnp.asarray(form.log_prob(theta, info, values, layout))
                logw.append(lp.astype(jnp.result_type(float)))
            elif kind == "draw":
                layout, axes, widths = extra
                left_vals = [jnp.asarray(a) for a in axes]
                lp = form.log_prob(theta, info, [*left_vals, *values[len(info.left):]], layout)
                logits = (jnp.broadcast_to(lp, layout.shape) + widths).reshape(-1)
                idx = jnp.unravel_index(inverse_cdf(logits, u[0]), layout.shape)
                for v, i in zip(info.left, idx, strict=True):
                    index[v.name] = i
                    drawn[v.name] = i if isinstance(v, Discrete) else jnp.asarray(
                        v.axis_array())[i]
            else:
                drawn[info.left[0].name] = form.sample(theta, info, u, values)
        cell = jnp.ravel_multi_index(tuple(index[n] for n in plan.searched), shape, mode="clip") \
            if shape else jnp.zeros((), jnp.int32)
        w = jnp.stack(logw) if logw else jnp.zeros((0,))
        return cell, w

    def run(thetas, known, key):
        # One PRNG call for the whole run: two uniforms per sample and step, consumed by
        # inverse-CDF draws (splitting keys per step costs seconds of compilation).
        dtype = jnp.result_type(float)
        uniforms = jax.random.uniform(key, (samples, max(1, len(steps)), 2), dtype=dtype,
                                      minval=jnp.finfo(dtype).tiny, maxval=1.0)
        cells, w_terms = jax.vmap(one_sample, in_axes=(None, None, 0))(thetas, known, uniforms)
        logw = jnp.sum(w_terms, axis=1)
        total = logsumexp(logw, (0,))
        onehot = cells[:, None] == jnp.arange(n_cells)[None, :]
        per_cell = logsumexp(jnp.where(onehot, logw[:, None], -jnp.inf), (0,))
        safe = jnp.where(jnp.isfinite(total), total, 0.0)
        log_p = jnp.where(jnp.isfinite(total), per_cell - safe, -jnp.inf)
        wn = jnp.exp(logw - safe)
        p = jnp.exp(log_p)
        a = jnp.sum(jnp.where(onehot, (wn**2)[:, None], 0.0), axis=0)
        se = jnp.sqrt(jnp.maximum(a * (1.0 - 2.0 * p) + p**2 * jnp.sum(wn**2), 0.0))
        log_joint = per_cell - jnp.log(samples)
        per_term = [w_terms[:, i] for i in range(len(weigh_terms))]
        diag_weigh = diagnose(per_term)
        diag = jnp.zeros((len(steps),), jnp.int32)
        if weigh_terms:
            diag = diag.at[jnp.asarray(weigh_terms)].set(diag_weigh)
        return log_p.reshape(shape), se.reshape(shape), log_joint.reshape(shape), diag

    return run
