"""Compiled questions P(Searched | Known δ π) of a description.

A :class:`Question` is planned once per (program structure, Searched, Known): pruning, free
variables, the terms an answer needs and the contraction path (plain Python, cached on the
program and shared with its identified copies).  Its answers then come one of two ways:

- *eager*: the planned contraction evaluated with numpy, without waiting for XLA — what a
  new question's first calls use (every form of the question must have a numpy
  log-density: tables, uniforms, constant Diracs, Gaussians with array parameters, angle
  mixtures, sets of continuous elements);
- *jitted*: the same steps traced with ``jax.numpy`` and compiled once with ``jax.jit``
  (``batch``: ``jax.vmap``); calling it with new Known values does not retrace as long as
  their shapes stay the same (sets are padded to power-of-two sizes).

A question switches to the jitted function once compiling pays: when the time spent in eager
answers reaches the expected compilation time (rent-or-buy), or for a batch whose eager
rows would cost more than compiling.  :meth:`Question.compile` switches at once.  Both ways
give the same numbers up to floating-point rounding (the same operations in the same order).

Length: one class, :class:`Question`, whose compiled, batched and table answers share
the same argument checks.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.distribution import Distribution
from bayesprog.errors import DomainError, FormError, QuestionError, ZeroEvidenceError
from bayesprog.inference.contract import logsumexp
from bayesprog.inference.exact import NAN, ZERO, ExactInference, diagnose
from bayesprog.inference.plan import make_plan
from bayesprog.inference.sampling import likelihood_weighting
from bayesprog.variables import Discrete

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["METHODS", "Question"]

METHODS = ("exact", "likelihood_weighting")

# Rent-or-buy: expected XLA compilation time of an exact question, in seconds per factor of
# its answer contraction, updated from the compilations seen in this process (a prior until
# the first one); never less than MIN_COMPILE_SECONDS.
_COMPILE_SECONDS_PER_FACTOR = [0.1]
MIN_COMPILE_SECONDS = 0.05
# An eager answer faster than this is not worth compiling for (a jitted call costs about
# this in dispatch and transfers).
JIT_CALL_FLOOR_SECONDS = 40e-6


class Question:
    """P(Searched | Known δ π) for one program.

    ``q(known)`` → :class:`Distribution`; ``q.batch(columns)`` → batched Distribution;
    ``q.log_joint(known)`` → log Σ_Unknown P(Searched Unknown Known), unnormalised, over
    the Searched axes; ``q.log_joint_fn(encoded)`` is the same as a pure, jittable function
    of ``q.encode_known(known)``, for embedding in other compiled code.  ``q.mode`` says
    whether answers are currently eager or jitted (see the module docstring).

    Answers P(S | K) contract only the terms connected to the Searched variables
    (``plan.relevant``), as variable elimination does: the others multiply P(S, K) by a
    constant.  ``log_joint`` contracts every active term.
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
        continuous_free = method == "likelihood_weighting"
        self.plan = program._planned(
            ("plan", tuple(searched), frozenset(known), continuous_free),
            lambda: make_plan(program, searched, known, continuous_free=continuous_free),
        )
        self.searched = tuple(program.variable(n) for n in searched)
        self.known = tuple(program.variable(n) for n in known)
        self.thetas = program.thetas(self.plan.terms)
        self.traces = 0
        self._numpy_thetas = None
        self._device = None
        self._answer = None
        self._batch = None
        self._log_joint_jit = None
        self._eager_seconds = 0.0
        self._eager_calls = 0
        self._jit = False
        if method == "exact":
            plan = self.plan
            self._inference = program._planned(
                ("exact", tuple(searched), frozenset(known)),
                lambda: ExactInference(program, plan),
            )
            self.contraction = self._inference.answer.info()
            self._eager_ok = self._inference.numpy_ready
            self._modes = self._step_modes(self._inference.answer)
            self._full_modes = None
        else:
            self._inference = None
            self._sampler = likelihood_weighting(program, self.plan, samples)
            self.contraction = None
            self._eager_ok = False

    # -- the pure functions -----------------------------------------------------------------

    def _exact_answer(self, thetas: tuple, known: dict):
        self.traces += 1  # counts traces (Python side effect runs only while tracing)
        lj = self._inference.log_joint(thetas, known, modes=self._modes)
        norm = logsumexp(lj, tuple(range(lj.ndim)))
        total = norm + self._inference.evidence_check(thetas, known)
        log_p = jnp.where(jnp.isfinite(total), lj - norm, -jnp.inf)
        # Per-term diagnostics are computed only on the (rare) error path, see _diagnose.
        return jnp.exp(log_p), total

    def _eager_answer(self, known: dict) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_exact_answer` evaluated with numpy (no tracing, no XLA)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
            lj = self._inference.log_joint(self._thetas_numpy(), known, xp=np,
                                           modes=self._modes)
            norm = logsumexp(lj, tuple(range(lj.ndim)), np)
            total = norm + self._inference.evidence_check(self._thetas_numpy(), known, np)
            log_p = np.where(np.isfinite(total), lj - norm, -np.inf)
            return np.exp(log_p), np.asarray(total)

    def _sampled_answer(self, thetas: tuple, known: dict, key):
        self.traces += 1
        log_p, se, lj, diag = self._sampler(thetas, known, key)
        total = logsumexp(lj, tuple(range(lj.ndim)))
        return jnp.exp(log_p), total, se, diag

    def log_joint_impl(self, thetas: tuple, known: dict, key: Any = None) -> jnp.ndarray:
        """log Σ_U P(S U K) from explicit parameters (the thetas of ``plan.terms``); every
        step in log space, right for any parameters."""
        if self.method == "exact":
            return self._inference.log_joint(thetas, known, full=True)
        if key is None:
            raise QuestionError("a likelihood_weighting question needs key=")
        return self._sampler(thetas, known, key)[2]

    def log_joint_fn(self, known: dict, key: Any = None) -> jnp.ndarray:
        """log Σ_Unknown P(Searched Unknown Known) as a pure, jittable function of the
        encoded Known pytree (:meth:`encode_known`); axes in the order of ``searched``."""
        if self.method == "exact":
            return self._inference.log_joint(self.thetas, known, full=True,
                                             modes=self._modes_full())
        return self.log_joint_impl(self.thetas, known, key)

    def _step_modes(self, contraction) -> tuple[str, ...]:
        """The kinds of the contraction's steps for this question's parameters."""
        cache = self.program._cache
        chosen = []
        for i in contraction.positions:
            t = self.plan.terms[i]
            key = ("log_spread", t)
            if key not in cache:
                cache[key] = self._inference.spreads_of(t, self._thetas_numpy()[i])
            chosen.append(cache[key])
        return contraction.modes(chosen, _float_dtype())

    def _modes_full(self) -> tuple[str, ...]:
        if self._full_modes is None:
            self._full_modes = self._step_modes(self._inference.full)
        return self._full_modes

    # -- eager or jitted ----------------------------------------------------------------------

    @property
    def mode(self) -> str:
        """"eager" while answers are computed with numpy, "jit" once compiled."""
        return "eager" if self._eager_ok and not self._jit else "jit"

    def compile(self, known: Mapping[str, Any] | None = None) -> Question:
        """Answer with the jitted function from now on; with ``known`` (one row of Known
        values), trace and compile it now rather than on the next call.  Returns the
        question."""
        self._jit = True
        if known is not None or not self.known:
            encoded = self.encode_known({} if known is None else known)
            if self.method == "exact":
                jax.block_until_ready(self._jitted_single()(self._thetas_device(), encoded))
        return self

    def _thetas_numpy(self) -> tuple:
        if self._numpy_thetas is None:
            self._numpy_thetas = _to_numpy(self.thetas)
        return self._numpy_thetas

    def _thetas_device(self) -> tuple:
        """The parameters as device arrays, moved once (jitted calls take them as
        arguments: numpy leaves would be copied at every call)."""
        if self._device is None:
            self._device = jax.device_put(self.thetas)
        return self._device

    def _compile_estimate(self) -> float:
        factors = max(1, len(self._inference.answer.positions))
        return max(MIN_COMPILE_SECONDS, factors * _COMPILE_SECONDS_PER_FACTOR[0])

    def _prefer_eager(self, rows: int = 1) -> bool:
        """Rent or buy: eager while the eager time spent (plus that of ``rows`` more rows)
        stays under the expected compilation time, and always when an eager answer is
        already as fast as a jitted call would be."""
        if not self._eager_ok or self._jit:
            return False
        if self._eager_calls == 0:
            return True
        per_row = self._eager_seconds / self._eager_calls
        if per_row < JIT_CALL_FLOOR_SECONDS:
            return True
        if self._eager_seconds + (rows - 1) * per_row < self._compile_estimate():
            return True
        self._jit = True
        return False

    def _jitted_single(self):
        if self._answer is None:
            self._answer = jax.jit(self._exact_answer if self.method == "exact"
                                   else self._sampled_answer)
        return self._answer

    def _jitted_batch(self):
        if self._batch is None:
            if self.method == "exact":
                self._batch = jax.jit(jax.vmap(self._exact_answer, in_axes=(None, 0)))
            else:
                self._batch = jax.jit(jax.vmap(self._sampled_answer, in_axes=(None, 0, 0)))
        return self._batch

    def _timed_first_call(self, fn, *args):
        """Call a jitted function; on its first trace, learn the compile time per factor."""
        before = self.traces
        start = time.perf_counter()
        out = jax.device_get(fn(*args))
        if self.traces != before and self.method == "exact":
            factors = max(1, len(self._inference.answer.positions))
            measured = (time.perf_counter() - start) / factors
            _COMPILE_SECONDS_PER_FACTOR[0] = 0.5 * (_COMPILE_SECONDS_PER_FACTOR[0] + measured)
        return out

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
        return self._encode_named(self._named(known))

    def _encode_named(self, known: dict) -> dict:
        out = {}
        for v in self.known:
            info, form = self._encoder(v.name)
            value = known[v.name]
            try:
                out[v.name] = form.encode_known(info, value) if form else v.encode(value)
            except DomainError as exc:
                many = isinstance(value, list | np.ndarray) and np.ndim(value) > 0
                if (many and isinstance(v, Discrete) and not (form and form.known_only)
                        and "batch" not in str(exc)):
                    raise DomainError(
                        f"{v.name}: expected one value, got a {type(value).__name__} of "
                        f"{len(value)}; use `.batch(...)` for many rows"
                    ) from None
                raise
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
        encoded = self._encode_named(known)
        k = self._key(key)
        if k is None and self._prefer_eager():
            start = time.perf_counter()
            probs, total = self._eager_answer(encoded)
            self._eager_seconds += time.perf_counter() - start
            self._eager_calls += 1
            sampled = []
        else:
            thetas = self._thetas_device()
            args = (thetas, encoded) if k is None else (thetas, encoded, k)
            probs, total, *sampled = self._timed_first_call(self._jitted_single(), *args)
        if not np.isfinite(total):
            diag = self._diagnose(encoded, sampled[1] if sampled else None, None)
            self._raise_if_bad(np.asarray(total)[None], diag, known)
        return Distribution(self.searched, self._out(probs), self.method,
                            np.asarray(sampled[0]) if sampled else None, dict(known))

    def batch(self, known: Any = None, *, key: Any = None) -> Distribution:
        """Answers for many rows of Known values at once: ``probs`` has a leading axis of
        rows.  ``known`` maps each Known variable to its column (a sequence of values; a list
        of sets for a SetOf), or is a pandas DataFrame whose columns are named after
        variables (columns of other variables of the program are ignored; a column that
        names no variable is an error)."""
        known = {} if known is None else self._columns(known)
        if not self.known:
            raise QuestionError(f"{self.label}: batch needs Known columns; call the question")
        encoded, rows = self.encode_known_many(known)
        k = self._key(key)
        if k is None and rows and self._prefer_eager(rows):
            probs, total = self._eager_rows(encoded, rows)
            sampled = []
        else:
            fn = self._jitted_batch()
            if k is None:
                out = self._timed_first_call(fn, self._thetas_device(), encoded)
            else:
                out = self._timed_first_call(fn, self._thetas_device(), encoded,
                                             jax.random.split(k, rows))
            probs, total, *sampled = out
        total = np.asarray(total)
        if not np.all(np.isfinite(total)):
            diag = self._diagnose(encoded, sampled[1] if sampled else None, total)
            self._raise_if_bad(total, diag, None)
        return Distribution(self.searched, self._out(probs), self.method,
                            np.asarray(sampled[0]) if sampled else None)

    def _eager_rows(self, encoded: dict, rows: int) -> tuple[np.ndarray, np.ndarray]:
        """Eager answers row by row, stopping (and compiling the batch) as soon as the rent
        exceeds the price."""
        probs, totals = [], []
        for i in range(rows):
            if i and not self._prefer_eager(rows - i):
                out = self._timed_first_call(self._jitted_batch(), self._thetas_device(),
                                             _rows(encoded, slice(i, rows)))
                return (np.concatenate([np.stack(probs), np.asarray(out[0])]),
                        np.concatenate([np.asarray(totals), np.asarray(out[1])]))
            start = time.perf_counter()
            p, t = self._eager_answer(_rows(encoded, i))
            self._eager_seconds += time.perf_counter() - start
            self._eager_calls += 1
            probs.append(p)
            totals.append(t)
        return np.stack(probs), np.asarray(totals)

    def log_joint(self, known: Mapping[str, Any] | None = None, *, key: Any = None) -> jnp.ndarray:
        """log Σ_Unknown P(Searched Unknown Known = known), unnormalised, over the Searched
        axes (−inf for impossible values)."""
        encoded = self.encode_known({} if known is None else known)
        k = self._key(key)
        if k is None and self._prefer_eager():
            start = time.perf_counter()
            with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
                lj = self._inference.log_joint(self._thetas_numpy(), encoded, full=True, xp=np,
                                               modes=self._modes_full())
            self._eager_seconds += time.perf_counter() - start
            self._eager_calls += 1
            return jnp.asarray(lj)
        if self._log_joint_jit is None:
            if self.method == "exact":
                modes = self._modes_full()
                inference = self._inference
                self._log_joint_jit = jax.jit(
                    lambda thetas, known, key: inference.log_joint(thetas, known, full=True,
                                                                   modes=modes))
            else:
                self._log_joint_jit = jax.jit(self.log_joint_impl)
        return self._log_joint_jit(self._thetas_device(), encoded, k)

    def _out(self, probs: Any) -> np.ndarray:
        return np.asarray(probs)

    def _columns(self, known: Any) -> Mapping:
        """Batch columns from a mapping or a pandas DataFrame (see :meth:`batch`)."""
        if isinstance(known, Mapping):
            return known
        if _is_data_frame(known):
            names = {str(c): c for c in known.columns}
            for name in names:
                if name not in self.program._by_name:
                    raise QuestionError(
                        f"{self.label}: data frame column {name!r} names no variable of the "
                        f"program (variables: {', '.join(list(self.program._by_name)[:20])})"
                    )
            missing = [v.name for v in self.known if v.name not in names]
            if missing:
                raise QuestionError(f"{self.label}: the data frame has no column for the Known "
                                    f"variable {missing[0]}")
            return {v.name: known[names[v.name]].to_numpy() for v in self.known}
        raise QuestionError(f"{self.label}: batch takes a mapping name → column or a pandas "
                            f"DataFrame, got {type(known).__name__}")

    # -- errors -----------------------------------------------------------------------------

    def _diagnose(
        self, encoded: dict, diag: np.ndarray | None, total: np.ndarray | None
    ) -> np.ndarray:
        """Per-term diagnostics (rows × terms) for the rows whose answer is not finite: the
        sampler returns them; the exact path recomputes the factors of the first bad row
        of the answer's terms outside the compiled function, so that the fast path carries
        no checks."""
        if diag is not None:
            diag = np.asarray(diag)
            return diag if total is not None else diag[None]
        rows = 1 if total is None else total.shape[0]
        out = np.zeros((rows, len(self.plan.terms)), dtype=np.int32)
        bad = 0 if total is None else int(np.flatnonzero(~np.isfinite(total))[0])
        row = encoded if total is None else _rows(encoded, bad)
        positions = self._contracted()
        if self._eager_ok:
            with np.errstate(all="ignore"):
                factors = self._inference.factors(self._thetas_numpy(), row, positions, np)
                flags = np.asarray(diagnose(factors, np))
        else:
            flags = np.asarray(diagnose(self._inference.factors(self.thetas, row, positions)))
        out[bad, list(positions)] = flags
        return out

    def _contracted(self) -> tuple[int, ...]:
        """The positions of the terms an exact answer contracts (its own and the evidence
        check's)."""
        return self._inference.answer.positions + self._inference.evidence_positions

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
            answer = self._contracted() if self._inference else range(len(self.plan.terms))
            culprits = [self.program.terms[self.plan.terms[i]].label for i in answer
                        if self._touches_known(self.plan.terms[i])]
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


def _float_dtype() -> np.dtype:
    """The float type JAX computes in (float64 with x64, float32 otherwise)."""
    return np.dtype(np.float64 if jax.config.jax_enable_x64 else np.float32)


def _to_numpy(tree: Any) -> Any:
    """A pytree of parameters with every array leaf as a numpy array."""
    if isinstance(tree, np.ndarray):
        return tree
    if isinstance(tree, dict):
        return {k: _to_numpy(v) for k, v in tree.items()}
    if isinstance(tree, tuple | list):
        return type(tree)(_to_numpy(v) for v in tree)
    if tree is None:
        return None
    return np.asarray(tree)


def _rows(tree: Any, index: Any) -> Any:
    """Row(s) ``index`` of every leaf of an encoded batch."""
    if isinstance(tree, dict):
        return {k: _rows(v, index) for k, v in tree.items()}
    if isinstance(tree, tuple | list):
        return type(tree)(_rows(v, index) for v in tree)
    return tree[index]


def _is_data_frame(obj: Any) -> bool:
    return type(obj).__name__ == "DataFrame" and hasattr(obj, "columns") and hasattr(
        obj, "to_numpy")
