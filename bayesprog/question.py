"""Compiled questions P(Searched | Known δ π) of a description.

A :class:`Question` is planned once (pruning, free variables, contraction path), and its
pure function is jitted once: calling it with new Known values does not retrace as long as
their shapes stay the same (sets are padded to power-of-two sizes).  ``batch`` vmaps the
same function over rows of Known values.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.distribution import Distribution
from bayesprog.errors import DomainError, FormError, QuestionError, ZeroEvidenceError
from bayesprog.inference.contract import logsumexp
from bayesprog.inference.exact import NAN, ZERO, diagnose, exact_log_joint, factor_builder
from bayesprog.inference.plan import make_plan
from bayesprog.inference.sampling import likelihood_weighting

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["METHODS", "Question"]

METHODS = ("exact", "likelihood_weighting")


class Question:
    """P(Searched | Known δ π) compiled for one program.

    ``q(known)`` → :class:`Distribution`; ``q.batch(columns)`` → batched Distribution;
    ``q.log_joint(known)`` → log Σ_Unknown P(Searched Unknown Known), unnormalised, over
    the Searched axes; ``q.log_joint_fn(encoded)`` is the same as a pure, jittable function
    of ``q.encode_known(known)``, for embedding in other compiled code.
    """

    def __init__(
        self,
        program: Program,
        searched: tuple[str, ...],
        known: tuple[str, ...],
        *,
        method: str = "exact",
        samples: int = 10_000,
    ) -> None:
        if method not in METHODS:
            raise QuestionError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        if method != "exact" and (not isinstance(samples, int) or samples < 1):
            raise QuestionError(f"samples must be a positive integer, got {samples!r}")
        self.program = program
        self.method = method
        self.samples = samples
        self.plan = make_plan(program, searched, known,
                              continuous_free=method == "likelihood_weighting")
        self.searched = tuple(program.variable(n) for n in searched)
        self.known = tuple(program.variable(n) for n in known)
        self.thetas = program.thetas(self.plan.terms)
        self.traces = 0
        if method == "exact":
            self._log_joint, self.contraction = exact_log_joint(program, self.plan)
            self._factors = factor_builder(program, self.plan)
            self._answer = jax.jit(self._exact_answer)
            self._batch = jax.jit(jax.vmap(self._exact_answer, in_axes=(None, 0)))
        else:
            self._sampler = likelihood_weighting(program, self.plan, samples)
            self.contraction = None
            self._answer = jax.jit(self._sampled_answer)
            self._batch = jax.jit(jax.vmap(self._sampled_answer, in_axes=(None, 0, 0)))
        self._log_joint_jit = None

    # -- the pure functions -----------------------------------------------------------------

    def _exact_answer(self, thetas: tuple, known: dict):
        self.traces += 1  # counts traces (Python side effect runs only while tracing)
        lj = self._log_joint(thetas, known)
        total = logsumexp(lj, tuple(range(lj.ndim)))
        log_p = jnp.where(jnp.isfinite(total), lj - total, -jnp.inf)
        # Per-term diagnostics are computed only on the (rare) error path, see _diagnose.
        return jnp.exp(log_p), total

    def _sampled_answer(self, thetas: tuple, known: dict, key):
        self.traces += 1
        log_p, se, lj, diag = self._sampler(thetas, known, key)
        total = logsumexp(lj, tuple(range(lj.ndim)))
        return jnp.exp(log_p), total, se, diag

    def log_joint_impl(self, thetas: tuple, known: dict, key: Any = None) -> jnp.ndarray:
        """log Σ_U P(S U K) from explicit parameters (the thetas of ``plan.terms``)."""
        if self.method == "exact":
            return self._log_joint(thetas, known)
        if key is None:
            raise QuestionError("a likelihood_weighting question needs key=")
        return self._sampler(thetas, known, key)[2]

    def log_joint_fn(self, known: dict, key: Any = None) -> jnp.ndarray:
        """log Σ_Unknown P(Searched Unknown Known) as a pure, jittable function of the
        encoded Known pytree (:meth:`encode_known`); axes in the order of ``searched``."""
        return self.log_joint_impl(self.thetas, known, key)

    # -- encoding ---------------------------------------------------------------------------

    @property
    def label(self) -> str:
        s = " ".join(v.name for v in self.searched)
        if not self.known:
            return f"P({s})"
        return f"P({s} | {' '.join(v.name for v in self.known)})"

    def _named(self, values: Mapping[Any, Any]) -> dict[str, Any]:
        """The Known values keyed by variable name (keys may be names or Variables), checked:
        exactly the Known variables of the question."""
        if not isinstance(values, Mapping):
            raise QuestionError(f"{self.label}: Known values must be a mapping name → value")
        values = {getattr(k, "name", k): v for k, v in values.items()}
        names = {v.name for v in self.known}
        for name in values:
            if name not in names:
                raise QuestionError(
                    f"{self.label}: {name!r} is not a Known variable of this question (Known: "
                    f"{', '.join(sorted(names)) or 'none'})"
                )
        for name in names:
            if name not in values:
                raise QuestionError(f"{self.label}: the Known value of {name} is missing")
        return values

    def _encoder(self, name: str):
        program = self.program
        t = program.defining_term(name)
        info = program.term_info(t)
        form = program.terms[t].form
        if len(info.left) == 1:
            return info, form
        return info, None

    def encode_known(self, known: Mapping[str, Any]) -> dict:
        """The Known values as the pytree the compiled function takes (DomainError naming
        the variable for a value outside its domain or of the wrong shape)."""
        known = self._named(known)
        out = {}
        for v in self.known:
            info, form = self._encoder(v.name)
            value = known[v.name]
            out[v.name] = form.encode_known(info, value) if form else v.encode(value)
        return out

    def encode_known_many(self, columns: Mapping[str, Any]) -> tuple[dict, int]:
        """Columns of Known values encoded with a leading axis of rows, and the row count."""
        columns = self._named(columns)
        out, rows = {}, None
        for v in self.known:
            info, form = self._encoder(v.name)
            col = columns[v.name]
            try:
                n = len(col)
            except TypeError:
                raise DomainError(f"{v.name}: batch column must be a sequence of rows") from None
            if rows is not None and n != rows:
                raise DomainError(f"{v.name}: batch column has {n} rows, others have {rows}")
            rows = n
            out[v.name] = form.encode_known_many(info, col) if form else v.encode_many(col)
        return out, rows

    # -- answers ----------------------------------------------------------------------------

    def _key(self, key: Any):
        if self.method == "exact":
            return None
        if key is None:
            raise QuestionError(
                f"{self.label}: likelihood weighting needs an explicit PRNG key, e.g. "
                "key=jax.random.key(0)"
            )
        return key

    def __call__(self, known: Mapping[str, Any] | None = None, *, key: Any = None) -> Distribution:
        """P(Searched | Known = known): a Distribution over the Searched variables."""
        known = self._named({} if known is None else known)
        encoded = self.encode_known(known)
        k = self._key(key)
        args = (self.thetas, encoded) if k is None else (self.thetas, encoded, k)
        probs, total, *sampled = jax.device_get(self._answer(*args))
        if not np.isfinite(total):
            diag = self._diagnose(encoded, sampled[1] if sampled else None, None)
            self._raise_if_bad(np.asarray(total)[None], diag, known)
        return Distribution(self.searched, np.asarray(probs), self.method,
                            np.asarray(sampled[0]) if sampled else None, dict(known))

    def batch(self, known: Mapping[str, Any] | None = None, *, key: Any = None) -> Distribution:
        """Answers for many rows of Known values at once (vmap): ``probs`` has a leading
        axis of rows.  Columns are sequences of values (a list of sets for a SetOf)."""
        known = {} if known is None else known
        if not self.known:
            raise QuestionError(f"{self.label}: batch needs Known columns; call the question")
        encoded, rows = self.encode_known_many(known)
        k = self._key(key)
        if k is None:
            out = self._batch(self.thetas, encoded)
        else:
            out = self._batch(self.thetas, encoded, jax.random.split(k, rows))
        probs, total, *sampled = jax.device_get(out)
        total = np.asarray(total)
        if not np.all(np.isfinite(total)):
            diag = self._diagnose(encoded, sampled[1] if sampled else None, total)
            self._raise_if_bad(total, diag, None)
        return Distribution(self.searched, np.asarray(probs), self.method,
                            np.asarray(sampled[0]) if sampled else None)

    def log_joint(self, known: Mapping[str, Any] | None = None, *, key: Any = None) -> jnp.ndarray:
        """log Σ_Unknown P(Searched Unknown Known = known), unnormalised, over the Searched
        axes (−inf for impossible values)."""
        encoded = self.encode_known({} if known is None else known)
        if self._log_joint_jit is None:
            self._log_joint_jit = jax.jit(self.log_joint_impl)
        return self._log_joint_jit(self.thetas, encoded, self._key(key))

    # -- errors -----------------------------------------------------------------------------

    def _diagnose(
        self, encoded: dict, diag: np.ndarray | None, total: np.ndarray | None
    ) -> np.ndarray:
        """Per-term diagnostics (rows × terms) for the rows whose answer is not finite: the
        sampler returns them; the exact path recomputes the factors of the first bad row
        eagerly, outside the compiled function, so that the fast path carries no checks."""
        if diag is not None:
            diag = np.asarray(diag)
            return diag if total is not None else diag[None]
        rows = 1 if total is None else total.shape[0]
        out = np.zeros((rows, len(self.plan.terms)), dtype=np.int32)
        bad = 0 if total is None else int(np.flatnonzero(~np.isfinite(total))[0])
        row = encoded if total is None else jax.tree.map(lambda a: a[bad], encoded)
        out[bad] = np.asarray(diagnose(self._factors(self.thetas, row)))
        return out

    def _raise_if_bad(self, total: np.ndarray, diag: np.ndarray, known: Any) -> None:
        """FormError for a NaN answer, ZeroEvidenceError for evidence of probability zero,
        each naming the terms at fault (those of the first row that is not finite)."""
        bad = np.flatnonzero(~np.isfinite(total))
        if not bad.size:
            return
        row = int(bad[0])
        labels = [self.program.terms[t].label for t in self.plan.terms]
        if np.isnan(total[row]):
            culprits = [labels[i] for i in np.flatnonzero(diag[row] == NAN)] or labels
            where = "" if known is not None else f" (row {row})"
            raise FormError(
                f"{self.label}{where}: the answer is NaN; NaN comes from {', '.join(culprits)}"
            )
        culprits = [labels[i] for i in np.flatnonzero(diag[row] == ZERO)]
        how = "gives probability zero"
        if not culprits:
            culprits = [self.program.terms[t].label for t in self.plan.terms
                        if self._touches_known(t)]
            how = "together give probability zero (no single term does)"
        where = (f" Known = {dict(known)}" if known is not None
                 else f" in rows {', '.join(map(str, bad[:10]))}")
        raise ZeroEvidenceError(
            f"{self.label}: the evidence{where} has probability zero; "
            f"{', '.join(culprits)} {how}",
            terms=tuple(culprits),
        )

    def _touches_known(self, t: int) -> bool:
        term = self.program.terms[t]
        known = {v.name for v in self.known}
        return any(n in known for n in term.left + term.given)

    def __repr__(self) -> str:
        extra = "" if self.method == "exact" else f", samples={self.samples}"
        return f"Question({self.label}, method={self.method}{extra})"
