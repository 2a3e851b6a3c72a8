"""Exact answers: every active term becomes a log-factor over its free variables given the
Known values, and the factors are contracted in log space along a path fixed at planning
time.

:class:`ExactInference` holds what is planned once per (program structure, Searched,
Known): per term, the axes its form is called with; three contractions — the *answer*
contraction over the terms an answer needs (``plan.relevant``), the *evidence* one of the
other active terms into a scalar (zero when the Known values are impossible there), and
the *full* one over every active term (for the unnormalised ``log_joint``), built on first
use — each with its einsum-style labels, pairwise path and largest intermediate.  It holds
no parameters, so a program and its identified copies share it.

The same steps run two ways: traced with ``jax.numpy`` (what a question jits and vmaps), or
eagerly with ``numpy`` (a question's first answers, which thus never wait for XLA), the
latter available when every form involved has a numpy log-density
(:meth:`~bayesprog.forms.base.Form.supports_numpy`).  Both give the same numbers up to
floating-point rounding.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import jax.numpy as jnp
import numpy as np
import opt_einsum

from bayesprog.errors import QuestionError
from bayesprog.inference.contract import (
    ProbPlan,
    exp_budget,
    log_contract,
    plan_elimination,
    step_modes,
)
from bayesprog.inference.plan import Plan
from bayesprog.variables import Discrete

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["Contraction", "ExactInference", "diagnose", "exact_log_joint"]

# Largest array (entries) an exact question may build in one contraction step: 2^26 float64
# entries are 512 MiB.  Beyond it the question is refused with a pointer to sampling.
MAX_STEP_ENTRIES = 2**26

# The evidence check of at most this many joint assignments is one plain einsum (eager
# answers): cheaper than planning an elimination order for it.
DIRECT_CHECK_ENTRIES = 4096

# diagnostics per active term: 0 fine, 1 every entry is −inf (probability zero), 2 NaN.
ZERO, NAN = 1, 2


@dataclass(frozen=True, eq=False)
class Contraction:
    """The contraction of the log-factors of some active terms into the Searched axes.

    ``positions``: the terms (positions in ``plan.terms``) it multiplies; ``tensors`` /
    ``scalars``: which of those have free axes / none; ``labels``: one label string per
    tensor factor; ``out``: the Searched labels; ``path``: the pairwise steps;
    ``largest``: entries of the largest array a step builds; ``prob_plan``: the array
    operations of the contraction done in probability space.
    """

    positions: tuple[int, ...]
    tensors: tuple[int, ...]
    scalars: tuple[int, ...]
    labels: tuple[str, ...]
    out: str
    path: tuple[tuple[int, ...], ...]
    sizes: dict
    largest: int
    prob_plan: ProbPlan

    def info(self) -> dict:
        """Facts about the contraction (path, factor labels, axis sizes, largest step)."""
        return {"path": list(self.path), "labels": self.labels, "sizes": self.sizes,
                "largest": self.largest, "terms": len(self.positions)}

    def modes(self, spreads: Sequence[float], dtype: Any) -> tuple[str, ...]:
        """The kind of each step ("exp" or "log") given bounds on the spreads of the factors
        (in ``positions`` order), see :func:`~bayesprog.inference.contract.step_modes`."""
        return step_modes(self.labels, self.sizes, self.out, self.path,
                          [spreads[i] for i in self.tensors], exp_budget(dtype))

    def run(self, factors: Sequence[Any], xp: Any, modes: Sequence[str] | str | None = None
            ) -> Any:
        """log Σ_U Π exp(factors) over the Searched axes; ``factors`` in ``positions``
        order, ``xp`` the array module, ``modes`` the kinds of the steps (default: log)."""
        tensors = [factors[i] for i in self.tensors]
        plan = self.prob_plan if modes == "prob" else None
        result = log_contract(tensors, self.labels, self.out, self.path, xp, modes, plan)
        for i in self.scalars:
            result = result + factors[i]
        return result


def _labels(program: Program, plan: Plan, positions: Sequence[int]
            ) -> tuple[list[str], list[int], list[int], dict[str, str], dict[str, int]]:
    """The einsum labels of the terms at ``positions`` (those with free variables), which
    of them have free variables (``tensors``) or none (``scalars``), every free variable's
    label and every label's size."""
    symbols = {name: opt_einsum.get_symbol(i) for i, name in enumerate(plan.free)}
    sizes = {symbols[n]: program.variable(n).size for n in plan.free}
    labels, tensors, scalars = [], [], []
    for k, pos in enumerate(positions):
        info = program.term_info(plan.terms[pos])
        layout = plan.layouts[pos]
        lab = "".join(symbols[v.name] for v, f in zip(info.variables, layout.free, strict=True)
                      if f)
        if lab:
            labels.append(lab)
            tensors.append(k)
        else:
            scalars.append(k)
    return labels, tensors, scalars, symbols, sizes


def _contraction(program: Program, plan: Plan, positions: Sequence[int], what: str,
                 searched: Sequence[str] | None = None) -> Contraction:
    labels, tensors, scalars, symbols, sizes = _labels(program, plan, positions)
    out = "".join(symbols[n] for n in (plan.searched if searched is None else searched))
    planned = plan_elimination(labels, sizes, out)
    path, largest = planned.path, planned.largest
    if largest > MAX_STEP_ENTRIES:
        raise QuestionError(
            f"exact inference for {what} P({' '.join(plan.searched)} | {' '.join(plan.known)}) "
            f"would build an array of {largest:,} entries (limit {MAX_STEP_ENTRIES:,}); use "
            "method='likelihood_weighting'"
        )
    used = {c for lab in labels for c in lab} | set(out)
    return Contraction(tuple(positions), tuple(tensors), tuple(scalars), tuple(labels), out,
                       tuple(tuple(s) for s in path), {c: sizes[c] for c in sorted(used)},
                       largest, planned.prob)


class ExactInference:
    """The planned, parameter-free part of an exact question (see the module docstring)."""

    def __init__(self, program: Program, plan: Plan) -> None:
        self.plan = plan
        self._program = program
        self.pieces = _Pieces(program, plan)
        self.answer = _contraction(program, plan, plan.relevant, "the answer of")
        # The terms d-separated from the Searched variables multiply P(S, K) by a constant:
        # the normalisation removes it unless it is zero (impossible evidence), so answers
        # check that scalar as well (:meth:`evidence_check`).
        relevant = set(plan.relevant)
        self.evidence_positions = tuple(i for i in range(len(plan.terms)) if i not in relevant)
        self._full: Contraction | None = None
        self.numpy_ready = all(
            program.terms[plan.terms[i]].form.supports_numpy(program.term_info(plan.terms[i]))
            for i in range(len(plan.terms)))

    @property
    def full(self) -> Contraction:
        """The contraction over every active term (the unnormalised log-joint)."""
        if self._full is None:
            everything = tuple(range(len(self.plan.terms)))
            if everything == self.answer.positions:
                self._full = self.answer
            else:
                self._full = _contraction(self._program, self.plan, everything,
                                          "the log-joint of")
        return self._full

    def factors(self, thetas: Sequence[Any], known: dict, positions: Sequence[int],
                xp: Any = jnp) -> list:
        """The log-factors of the terms at ``positions`` (of ``plan.terms``), each of shape
        ``plan.layouts[i].shape``; ``thetas`` are those of every term of ``plan.terms``."""
        out = []
        eager = xp is np
        dtype = _float_dtype() if eager else None
        for pos in positions:
            info, form, layout, axis_values, widths = self.pieces[pos]
            values = [
                axis_values[j] if j in axis_values else known[v.name]
                for j, v in enumerate(info.variables)
            ]
            if eager:
                lp = np.asarray(form.log_prob_numpy(thetas[pos], info, values, layout),
                                dtype=dtype)
                for w in widths:
                    lp = lp + w.astype(dtype)
                out.append(lp if lp.shape == layout.shape else np.broadcast_to(lp, layout.shape))
            else:
                values = [jnp.asarray(x) if j in axis_values else x
                          for j, x in enumerate(values)]
                lp = jnp.asarray(form.log_prob(thetas[pos], info, values, layout))
                if not jnp.issubdtype(lp.dtype, jnp.floating):
                    lp = lp.astype(jnp.result_type(float))
                for w in widths:
                    lp = lp + jnp.asarray(w, lp.dtype)
                out.append(jnp.broadcast_to(lp, layout.shape))
        return out

    def log_joint(self, thetas: Sequence[Any], known: dict, *, full: bool = False,
                  xp: Any = jnp, modes: Sequence[str] | None = None) -> Any:
        """log Σ_U Π_terms P(· | ·) over the Searched axes: over every active term when
        ``full`` (= log Σ_U P(S U K)), else over the answer's terms (the same up to a constant
        factor in S).  ``modes``: the steps' kinds, from :meth:`spreads` of these very
        ``thetas`` (default: every step in log space, right for any parameters)."""
        c = self.full if full else self.answer
        return c.run(self.factors(thetas, known, c.positions, xp), xp, modes)

    @functools.cached_property
    def evidence(self) -> Contraction | None:
        """The contraction of the terms left out of the answer into a scalar, planned on
        first use; None when there are none, or when it is too large to build (answers then
        go without the check, right whenever the evidence is possible, rather than refuse
        a question they can answer)."""
        if not self.evidence_positions:
            return None
        try:
            return _contraction(self._program, self.plan, self.evidence_positions,
                                "the evidence check of", ())
        except QuestionError:
            return None

    @functools.cached_property
    def _direct(self) -> tuple[list[str], list[int], list[int]] | None:
        """(labels, tensors, scalars) of the evidence check when it has at most
        ``DIRECT_CHECK_ENTRIES`` joint assignments (one plain einsum), else None."""
        labels, tensors, scalars, _, sizes = _labels(self._program, self.plan,
                                                     self.evidence_positions)
        joint = math.prod(sizes[c] for c in set("".join(labels)))
        return (labels, tensors, scalars) if joint <= DIRECT_CHECK_ENTRIES else None

    def evidence_check(self, thetas: Sequence[Any], known: dict, xp: Any = jnp) -> Any:
        """0 when the active terms left out of the answer give the Known values a positive
        probability (or there are none), −inf when they give it zero, NaN when one of them
        is NaN.  Only whether Σ Π is zero matters, so the factors' supports (0 or −inf) are
        contracted in probability space: a count of supported assignments, exact.  Eagerly
        (numpy), factors without a zero entry settle it at once: their product is positive
        everywhere, and the contraction is then neither planned nor run."""
        if not self.evidence_positions:
            return xp.asarray(0.0)
        factors = self.factors(thetas, known, self.evidence_positions, xp)
        if xp is np:
            if all(np.all(f > -np.inf) for f in factors):
                return np.asarray(0.0)
            direct = self._direct_support(factors)
            if direct is not None:
                return direct
        c = self.evidence
        if c is None:
            return xp.asarray(0.0)
        support = [xp.where(f == -xp.inf, -xp.inf, xp.where(xp.isnan(f), xp.nan, 0.0))
                   for f in factors]
        count = c.run(support, xp, "prob")
        return xp.where(xp.isnan(count), xp.nan, xp.where(count > -xp.inf, 0.0, -xp.inf))

    def _direct_support(self, factors: Sequence[np.ndarray]) -> np.ndarray | None:
        """:meth:`evidence_check` by one plain einsum over every free variable of the
        check at once, for a check of at most ``DIRECT_CHECK_ENTRIES`` joint assignments
        (None beyond: planning an elimination order is then worth its cost)."""
        if self._direct is None:
            return None
        labels, tensors, scalars = self._direct
        if any(np.isnan(f).any() for f in factors):
            return np.asarray(np.nan)
        if any(not np.all(factors[i] > -np.inf) for i in scalars):
            return np.asarray(-np.inf)
        support = [(factors[i] > -np.inf).astype(float) for i in tensors]
        count = np.einsum(",".join(labels) + "->", *support) if support else 1.0
        return np.asarray(0.0 if count > 0 else -np.inf)

    def spreads_of(self, term: int, theta: Any) -> float:
        """A bound on max − min of the finite entries of term ``term``'s log-factor whatever
        the Known values (``math.inf`` when its form gives none), cell widths included."""
        info, form, _, _, widths = self.pieces[self.pieces.position[term]]
        spread = form.log_spread(theta, info)
        for w in widths:
            spread += float(np.max(w) - np.min(w))
        return spread


def _float_dtype() -> np.dtype:
    """The float type JAX computes in (float64 with x64, float32 otherwise)."""
    import jax

    return np.dtype(np.float64 if jax.config.jax_enable_x64 else np.float32)


class _Pieces:
    """Per active term (by position in ``plan.terms``), built on first use: (info, form,
    layout, the axis arrays of its free variables keyed by position, the log cell widths
    of its free left continuous variables)."""

    def __init__(self, program: Program, plan: Plan) -> None:
        self._program = program
        self._plan = plan
        self._built: dict[int, tuple] = {}
        self.position = {t: i for i, t in enumerate(plan.terms)}

    def __len__(self) -> int:
        return len(self._plan.terms)

    def __getitem__(self, pos: int) -> tuple:
        piece = self._built.get(pos)
        if piece is None:
            piece = self._built[pos] = _piece(self._program, self._plan, pos)
        return piece


def _piece(program: Program, plan: Plan, pos: int) -> tuple:
    t, layout = plan.terms[pos], plan.layouts[pos]
    info = program.term_info(t)
    form = program.terms[t].form
    free_axes = [j for j, f in enumerate(layout.free) if f]
    axis_values = {}
    widths = []
    n_free = len(free_axes)
    for k, j in enumerate(free_axes):
        v = info.variables[j]
        shape = [1] * n_free
        shape[k] = v.size
        axis_values[j] = _axis(v).reshape(shape)
        # A free left continuous variable is a density on grid cells: weigh by width.
        if j < len(info.left) and not isinstance(v, Discrete):
            w = v.log_cell_widths()
            if not np.all(w == 0):
                widths.append(np.reshape(w, shape))
    return info, form, layout, axis_values, tuple(widths)


@functools.lru_cache(maxsize=4096)
def _axis(v: Any) -> np.ndarray:
    """A variable's axis array (cached: variables are frozen and hashable)."""
    a = v.axis_array()
    a.setflags(write=False)
    return a


def diagnose(factors: list, xp: Any = jnp) -> Any:
    """Per factor: ZERO if it is −inf everywhere, NAN if it holds a NaN, else 0."""
    if not factors:
        return xp.zeros((0,), xp.int32)
    flags = [
        xp.where(xp.any(xp.isnan(f)), NAN, xp.where(xp.all(f == -xp.inf), ZERO, 0))
        for f in factors
    ]
    return xp.stack(flags).astype(xp.int32)


def exact_log_joint(program: Program, plan: Plan) -> tuple[Callable, dict]:
    """The pure function (thetas, known) → log Σ_U P(S U K) over the Searched axes (every
    active term), and facts about its contraction (path, factor labels, axis sizes)."""
    inference = ExactInference(program, plan)

    def log_joint(thetas: tuple, known: dict) -> jnp.ndarray:
        return inference.log_joint(thetas, known, full=True)

    return log_joint, inference.full.info()
