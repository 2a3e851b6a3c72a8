"""Dynamic Bayesian Programs: Bayes filters and POMDP belief tracking over time.

The program is ``P(S_0) Π_t P(S_t | S_{t-1} A_t) P(O_t | S_t [A_t])``; its question
``P(S_t | o_{1:t} a_{1:t})`` is answered recursively, one step per ``(a_t, o_t)``::

    b_t(s') = P(o_t | s', a_t) Σ_s P(s' | s, a_t) b_{t-1}(s) / P(o_t | o_{<t}, a_{≤t})

which is the POMDP state estimator SE' of the thesis (paper 001, section III.B).  A step
may omit the action (observation only: ``S_t = S_{t-1}``) or the observation (prediction
only).  The smoother answers ``P(S_t | o_{1:T} a_{1:T})`` by forward-backward.

Representation.  The belief is carried as a normalised probability vector and every
normaliser is accumulated in log space (the "scaled" forward algorithm): the log evidence
of 10,000 steps is exact to rounding, a log-likelihood of -10⁴ nats from an observation
program is shifted by its maximum before exponentiation, and no NaN can appear.  A fully
log-space carry was measured 8× slower at 100,000 states (XLA's float64 exp/log cost
~3-4 ns per element on this CPU, and a log-space step needs three of them per state),
which would lose the sparse update to scipy; the only states it would keep that this
representation rounds to 0 are those below ~1e-308 of the total (float32: ~1e-38).

Pure functions (:func:`filter_step`, :func:`filter_scan`, :func:`smoother_scan`) take the
transition and observation pytrees and are ``jit``-compiled at the boundary by
:class:`BayesFilter`, which translates names, validates input and raises
:class:`~bayesprog.errors.ZeroEvidenceError` after a scan, naming the first impossible step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError, ZeroEvidenceError
from bayesprog.host_step import host_step_for
from bayesprog.observations import LogLikelihoodObservation, ObservationModel, TableObservation
from bayesprog.transitions import (
    GRAPH_ACTION,
    DenseTransition,
    SparseTransition,
    Transition,
    as_transition,
)

__all__ = [
    "BayesFilter",
    "FilterResult",
    "SmootherResult",
    "entropy",
    "filter_scan",
    "filter_step",
    "smoother_scan",
]

# Step status codes carried through a scan.
_OK, _ZERO, _NOT_FINITE = 0, 1, 2
# A belief given by the user must sum to one this closely (the pomdp.org files round their
# start beliefs to 6 decimals).
_BELIEF_TOLERANCE = 1e-5


# --------------------------------------------------------------------------- pure math


def entropy(belief: jax.Array) -> jax.Array:
    """``H(b) = -Σ_s b(s) log b(s)`` in nats (with ``0 log 0 = 0``); over the last axis."""
    safe = jnp.where(belief > 0, belief, 1)
    return -jnp.sum(jnp.where(belief > 0, belief * jnp.log(safe), 0), axis=-1)


def _condition(prior: jax.Array, lik: jax.Array, log_scale: jax.Array):
    """``prior · lik`` normalised, ``log Σ prior · lik + log_scale``, and a status code.

    On zero or non-finite evidence the prior is returned unchanged (flagged), so nothing
    downstream of a failed step becomes NaN.
    """
    joint = prior * lik
    total = jnp.sum(joint)
    status = jnp.where(jnp.isfinite(total), jnp.where(total > 0, _OK, _ZERO), _NOT_FINITE)
    good = status == _OK
    posterior = _divide_or_keep(good, joint, total, prior)
    log_evidence = jnp.where(good, jnp.log(jnp.where(good, total, 1)) + log_scale, -jnp.inf)
    return posterior, log_evidence, status


def _divide_or_keep(good: jax.Array, v: jax.Array, total: jax.Array, fallback: jax.Array):
    """``v / total`` where the scalar ``good`` holds, else ``fallback``.

    A ``lax.cond``, not ``jnp.where``: XLA:CPU runs a vector select (or any element-wise
    use) of a scalar computed from a reduction as a separate, slow kernel — measured 50-90
    µs against 7 µs at 300 states; under ``vmap`` the cond becomes that select anyway.
    """
    return jax.lax.cond(good, lambda: v / total, lambda: fallback)


def filter_step(
    transition: Transition,
    observation: ObservationModel,
    belief: jax.Array,
    action: jax.Array,
    encoded: Any,
    *,
    predict: bool = True,
    observe: bool = True,
):
    """One filter step: ``b'(s') ∝ P(o | s', a) Σ_s P(s' | s, a) b(s)``.

    Returns ``(b', log P(o | belief, a), status)`` with status 0 (fine), 1 (the observation
    has probability zero) or 2 (the observation model gave a non-finite likelihood).
    ``predict=False`` skips the transition, ``observe=False`` the observation.
    """
    predicted = transition.predict(belief, action) if predict else belief
    if not observe:
        return _condition(predicted, jnp.ones_like(predicted), jnp.zeros((), predicted.dtype))
    lik, log_scale = observation.likelihood(action, encoded)
    return _condition(predicted, lik, log_scale)


def _masked_likelihood(observation, action, encoded, has_obs, observe_any: bool, like):
    """``(lik, log_scale)`` of the step's observation, or ``(1, 0)`` where it has none."""
    def none():
        return jnp.ones_like(like), jnp.zeros((), like.dtype)

    if not observe_any:
        return none()
    return jax.lax.cond(has_obs, lambda: observation.likelihood(action, encoded), none)


def _masked_predict(transition, belief, action, has_action):
    """The prediction of the step's action, or the belief itself where it has none."""
    return jax.lax.cond(has_action, lambda: transition.predict(belief, action), lambda: belief)


def filter_scan(
    transition: Transition,
    observation: ObservationModel,
    belief: jax.Array,
    actions: jax.Array,
    has_action: jax.Array,
    encoded: Any,
    has_obs: jax.Array,
    *,
    observe_any: bool = True,
    keep_beliefs: bool = True,
):
    """The filter over a sequence with ``lax.scan``.

    ``actions[t]`` / ``encoded[t]`` are the action and encoded observation of step ``t``;
    where ``has_action[t]`` (``has_obs[t]``) is false the step has no transition (no
    observation).  Returns ``(beliefs, log_evidence, entropies, final, first_bad,
    bad_status)``: ``beliefs[t] = P(S_t | o_{≤t}, a_{≤t})`` after step ``t`` (``None``
    unless ``keep_beliefs``), ``log_evidence[t] = log P(o_t | o_{<t}, a_{≤t})``, the
    entropy of each belief in nats, the last belief, and the index and status of the
    first step whose evidence was zero or non-finite (-1 and 0 when none).
    """

    def body(carry, x):
        b, first_bad, bad_status, t = carry
        a, ha, o, ho = x
        predicted = _masked_predict(transition, b, a, ha)
        lik, log_scale = _masked_likelihood(observation, a, o, ho, observe_any, b)
        posterior, log_ev, status = _condition(predicted, lik, log_scale)
        new_bad = (first_bad < 0) & (status != _OK)
        first_bad = jnp.where(new_bad, t, first_bad)
        bad_status = jnp.where(new_bad, status, bad_status)
        out = (posterior if keep_beliefs else None, log_ev, entropy(posterior))
        return (posterior, first_bad, bad_status, t + 1), out

    init = (belief, jnp.asarray(-1, jnp.int32), jnp.asarray(_OK, jnp.int32),
            jnp.asarray(0, jnp.int32))
    (final, first_bad, bad_status, _), (beliefs, log_ev, ent) = jax.lax.scan(
        body, init, (actions, has_action, encoded, has_obs))
    return beliefs, log_ev, ent, final, first_bad, bad_status


def smoother_scan(
    transition: Transition,
    observation: ObservationModel,
    belief: jax.Array,
    actions: jax.Array,
    has_action: jax.Array,
    encoded: Any,
    has_obs: jax.Array,
    *,
    observe_any: bool = True,
):
    """Forward-backward: ``P(S_t | o_{1:T}, a_{1:T})`` for ``t = 0..T``.

    Returns ``(smoothed[1..T], smoothed_0, log_evidence, first_bad, bad_status)``, with
    the same step conventions as :func:`filter_scan`.  The backward message
    ``β_{t-1}(s) = Σ_{s'} P(s' | s, a_t) P(o_t | s') β_t(s')`` is renormalised at every
    step (its scale cancels), so it neither underflows nor overflows.
    """
    filtered, log_ev, _, _, first_bad, bad_status = filter_scan(
        transition, observation, belief, actions, has_action, encoded, has_obs,
        observe_any=observe_any, keep_beliefs=True)

    def body(beta, x):
        alpha, a, ha, o, ho = x
        smoothed = _normalise(alpha * beta)
        lik, _ = _masked_likelihood(observation, a, o, ho, observe_any, alpha)
        message = lik * beta
        previous = jax.lax.cond(ha, lambda: transition.pullback(message, a), lambda: message)
        return _normalise(previous), smoothed

    beta0, smoothed = jax.lax.scan(
        body, jnp.ones_like(belief), (filtered, actions, has_action, encoded, has_obs),
        reverse=True)
    return smoothed, _normalise(belief * beta0), log_ev, first_bad, bad_status


def _normalise(v: jax.Array) -> jax.Array:
    total = jnp.sum(v)
    return _divide_or_keep(total > 0, v, total, v)


@partial(jax.jit, static_argnames=("predict", "observe"))
def _joint_step(transition, observation, belief, action, encoded, *, predict: bool,
                observe: bool):
    """The unnormalised ``P(o | s', a) Σ_s P(s' | s, a) b(s)`` and the likelihood's scale.

    :meth:`BayesFilter.step` normalises this on the host: the scalar checks and the
    division of :func:`_condition` are five more XLA:CPU kernels, which for one call at
    300 states cost more than the update itself (sunysb, measured under load: 190 µs of
    CPU per call with them, 106 µs without).
    """
    predicted = transition.predict(belief, action) if predict else belief
    if not observe:
        return predicted, jnp.zeros((), predicted.dtype)
    lik, log_scale = observation.likelihood(action, encoded)
    return predicted * lik, log_scale


def _condition_on_host(joint: np.ndarray, fallback) -> tuple[np.ndarray, int]:
    """:func:`_condition` in numpy for one step: ``(joint / Σ joint, status)``."""
    total = joint.sum()
    if not np.isfinite(total):
        return np.asarray(fallback), _NOT_FINITE
    if total <= 0:
        return np.asarray(fallback), _ZERO
    return joint / total, _OK
_scan = jax.jit(filter_scan, static_argnames=("observe_any", "keep_beliefs"))


@partial(jax.jit, static_argnames=("observe_any", "keep_beliefs"))
def _scan_batch(transition, observation, beliefs, actions, has_action, encoded, has_obs, *,
                observe_any: bool, keep_beliefs: bool):
    scan = partial(filter_scan, observe_any=observe_any, keep_beliefs=keep_beliefs)
    return jax.vmap(scan, in_axes=(None, None, 0, 0, 0, 0, 0))(
        transition, observation, beliefs, actions, has_action, encoded, has_obs)


_smooth = jax.jit(smoother_scan, static_argnames=("observe_any",))


# --------------------------------------------------------------------------- results


class FilterResult(NamedTuple):
    """The filter over a sequence of ``T`` steps (numpy arrays).

    ``beliefs[t]`` is ``P(S_t | o_{≤t}, a_{≤t})`` after step ``t`` (``T`` rows; the prior
    is not repeated; ``None`` when ``keep_beliefs=False``), ``log_evidence[t]`` is
    ``log P(o_t | o_{<t}, a_{≤t})`` (≈ 0 for a step without observation), ``entropy[t]``
    the entropy of ``beliefs[t]`` in nats, ``final`` the last belief.
    """

    beliefs: np.ndarray | None
    log_evidence: np.ndarray
    entropy: np.ndarray
    final: np.ndarray

    @property
    def log_likelihood(self) -> float:
        """``log P(o_{1:T} | a_{1:T})``, the sum of the per-step log evidence."""
        return float(np.sum(self.log_evidence, axis=-1))


class SmootherResult(NamedTuple):
    """``beliefs[t] = P(S_t | o_{1:T}, a_{1:T})`` after step ``t`` (``T`` rows, aligned
    with :class:`FilterResult`), ``initial = P(S_0 | o_{1:T}, a_{1:T})`` and the total
    ``log_likelihood = log P(o_{1:T} | a_{1:T})``."""

    beliefs: np.ndarray
    initial: np.ndarray
    log_likelihood: float


# --------------------------------------------------------------------------- the filter


@dataclass(frozen=True, eq=False)
class BayesFilter:
    """A compiled dynamic Bayesian Program over a finite state variable.

    ``transition`` is a :class:`~bayesprog.transitions.DenseTransition` or
    :class:`~bayesprog.transitions.SparseTransition`, ``observation`` an observation model
    (:mod:`bayesprog.observations`), ``prior`` the belief over states at time 0 (uniform
    when ``None``), ``states`` / ``actions`` the names used in messages and accepted in
    place of indices.  Beliefs go in and come out as numpy probability vectors.
    """

    transition: Transition
    observation: ObservationModel
    prior: np.ndarray | None = None
    states: tuple | None = None
    actions: tuple | None = None

    def __post_init__(self) -> None:
        n = self.transition.num_states
        if self.observation.num_states != n:
            raise DomainError(f"the observation model has {self.observation.num_states} states, "
                              f"the transition {n}")
        table = getattr(self.observation, "table", None)
        if table is not None and table.shape[0] not in (1, self.transition.num_actions):
            raise DomainError(f"the observation table has {table.shape[0]} actions, the "
                              f"transition {self.transition.num_actions}")
        prior = (np.full(n, 1.0 / n) if self.prior is None
                 else np.array(self._check_belief(self.prior, "prior", n)))
        prior.setflags(write=False)
        object.__setattr__(self, "prior", prior)
        states = tuple(range(n)) if self.states is None else tuple(self.states)
        actions = (tuple(range(self.transition.num_actions)) if self.actions is None
                   else tuple(self.actions))
        if len(states) != n:
            raise DomainError(f"{len(states)} state names for {n} states")
        if len(actions) != self.transition.num_actions:
            raise DomainError(f"{len(actions)} action names for "
                              f"{self.transition.num_actions} actions")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "_action_index", {a: i for i, a in enumerate(actions)})
        # host arrays for a single step from Python (None: the step stays compiled)
        object.__setattr__(self, "_host", host_step_for(self.transition, self.observation))

    # ----------------------------------------------------------------- builders

    @classmethod
    def from_pomdp(cls, pomdp, *, sparse: bool | None = None,
                   tolerance: float = 1e-5) -> BayesFilter:
        """The belief tracker of a :class:`~bayesprog.pomdp_format.Pomdp` (``read_pomdp``).

        ``T[a, s, s']`` becomes a sparse transition of its non-zero entries when
        ``sparse`` (by default: when at most 10% of the entries are non-zero, as in the
        building maps mit, cit, sunysb, pentagon and fourth, under 1%), else a dense one;
        ``O[a, s', o]`` a :class:`TableObservation` (shared by all actions when the file
        gives every action the same table, which allows observation-only steps);
        ``start`` the prior.
        """
        T = np.asarray(pomdp.T)
        if sparse is None:
            sparse = np.count_nonzero(T) <= 0.1 * T.size
        transition = (SparseTransition.from_dense(T, tolerance=tolerance) if sparse
                      else DenseTransition.from_array(T, tolerance=tolerance))
        O = np.asarray(pomdp.O)
        if np.all(O == O[:1]):
            O = O[:1]
        observation = TableObservation.from_array(O, names=pomdp.observations)
        return cls(transition, observation, prior=pomdp.start, states=pomdp.states,
                   actions=pomdp.actions)

    @classmethod
    def from_program(
        cls,
        state,
        transition,
        observations,
        *,
        prior=None,
        actions: Sequence | None = None,
        variables: Sequence = (),
    ) -> BayesFilter:
        """The filter of ``P(S_0) Π_t P(S_t | S_{t-1} A_t) Π_k P(O^k_t | S_t ...)``.

        ``state`` is the Discrete state variable; ``transition`` anything
        :func:`~bayesprog.transitions.as_transition` accepts (a dense ``T[a, s, s']``, a
        networkx graph or mapping action -> graph, scipy matrices, a transition object);
        ``observations`` the observation terms ``bp.P(O, given=state, form=...)``, written
        with any form of the engine (Table, Gaussian, Functional, a sub-program...).  They
        are compiled once into the question ``P(S | O...)`` of the program
        ``[P(S, Uniform), *observations]``, whose ``log_joint`` (minus the uniform
        ``log 1/|S|``) is ``log Π_k P(o^k | s)``; a step's observation is then the dict of
        Known values ``{"O": value, ...}``.  ``prior`` is a probability vector, a term
        ``bp.P(state, form=...)`` (answered by the engine) or ``None`` (uniform);
        ``variables`` lists variables that the terms name by string only.
        """
        from bayesprog.description import P, Program
        from bayesprog.forms import Uniform

        terms = list(observations)
        if not terms:
            raise DomainError("a dynamic program needs at least one observation term "
                              "(use a TableObservation of ones for a pure prediction model)")
        declared = {state.name: state}
        for v in (*variables, *(v for t in terms for v in getattr(t, "declared", ()))):
            declared.setdefault(v.name, v)
        program = Program(list(declared.values()), [P(state, form=Uniform()), *terms])
        observed = [n for t in terms for n in t.left]
        question = program.ask(searched=state, known=observed)
        n = state.size
        log_n = float(np.log(n))

        def log_likelihood(thetas, encoded):
            # P(S) Uniform contributes log 1/|S| to every entry: add it back.
            return question.log_joint_impl(thetas, encoded) + log_n

        observation = LogLikelihoodObservation(log_likelihood, question.thetas, n,
                                               question.encode_known)
        if prior is not None and hasattr(prior, "form") and hasattr(prior, "left"):
            prior_program = Program([state], [prior])
            prior = np.asarray(prior_program.ask(searched=state)({}).probs, dtype=float)
        if actions is None:
            actions = _graph_action_names(transition)
        return cls(as_transition(transition), observation, prior=prior,
                   states=tuple(state.axis_values), actions=actions)

    # ----------------------------------------------------------------- one step

    @property
    def num_states(self) -> int:
        return self.transition.num_states

    def step(self, belief, action=None, observation=None) -> np.ndarray:
        """``P(S' | o, a, b) ∝ P(o | S', a) Σ_s P(S' | s, a) b(s)`` as a numpy vector.

        ``action`` / ``observation`` are indices or names; ``action=None`` is an
        observation-only step (no move), ``observation=None`` a prediction-only step.
        Raises :class:`ZeroEvidenceError` when the observation is impossible.

        With table observations the step runs on the host (:mod:`bayesprog.host_step`): a
        jitted call would cost XLA:CPU's dispatch, tens of µs, more than a small update.
        With an engine program's observation term it is the compiled step; a sequence is
        cheaper per step through :meth:`run` either way.
        """
        b = self._check_belief(belief, "belief", self.num_states)
        a = self._action(action) if action is not None else 0
        if action is None and observation is not None:
            self._require_action_free_observation()
        encoded = self.observation.encode(observation) if observation is not None else None
        if self._host is not None:
            joint, total = self._host.joint(
                np.asarray(b, dtype=np.float64), a if action is not None else None,
                None if encoded is None else int(encoded))
            status = _OK if np.isfinite(total) and total > 0 else (
                _ZERO if np.isfinite(total) else _NOT_FINITE)
            posterior = np.divide(joint, total, out=joint) if status == _OK else np.asarray(b)
        else:
            joint, _ = _joint_step(self.transition, self.observation, b, np.int32(a), encoded,
                                   predict=action is not None, observe=observation is not None)
            posterior, status = _condition_on_host(np.asarray(joint), b)
        if status != _OK:
            self._raise_bad_step(status, None, 0, action, observation)
        return posterior

    def predict(self, belief, action) -> np.ndarray:
        """``Σ_s P(S' | s, a) b(s)``: a step without observation."""
        return self.step(belief, action=action)

    def observe(self, belief, observation) -> np.ndarray:
        """``P(S | o) ∝ P(o | S) b(S)``: a step without move."""
        return self.step(belief, observation=observation)

    # ----------------------------------------------------------------- sequences

    def run(self, actions, observations=None, *, belief=None,
            keep_beliefs: bool = True, progress: bool = False,
            chunk: int = 1000) -> FilterResult:
        """The filter over ``T`` steps (``actions[t]`` then ``observations[t]``).

        ``None`` entries (or ``observations=None``) mark steps without action or
        observation.  Raises :class:`ZeroEvidenceError` naming the first impossible step.
        With ``progress``, a long sequence runs as compiled scans of ``chunk`` steps, the
        belief carried from one to the next, under a progress bar (the same answers).
        """
        b = self.prior if belief is None else self._check_belief(belief, "belief",
                                                                  self.num_states)
        actions = list(actions)
        observations = [None] * len(actions) if observations is None else list(observations)
        if chunk < 1:
            raise DomainError(f"chunk must be a positive number of steps, got {chunk}")
        if not progress or len(actions) <= chunk or len(observations) != len(actions):
            return self._run(actions, observations, b, keep_beliefs, offset=0)
        from tqdm.auto import tqdm

        parts = []
        with tqdm(total=len(actions), desc="filter", unit="step", leave=False) as bar:
            for start in range(0, len(actions), chunk):
                stop = start + chunk
                part = self._run(actions[start:stop], observations[start:stop], b,
                                 keep_beliefs, offset=start)
                b = part.final
                parts.append(part)
                bar.update(len(part.log_evidence))
        beliefs = np.concatenate([p.beliefs for p in parts]) if keep_beliefs else None
        return FilterResult(beliefs, np.concatenate([p.log_evidence for p in parts]),
                            np.concatenate([p.entropy for p in parts]), parts[-1].final)

    def _run(self, actions, observations, b, keep_beliefs: bool, offset: int) -> FilterResult:
        """:meth:`run` of one compiled scan; errors name steps counted from ``offset``."""
        seq = self._encode_sequence(actions, observations)
        beliefs, log_ev, ent, final, first_bad, status = _scan(
            self.transition, self.observation, b, *seq.arrays,
            observe_any=seq.observe_any, keep_beliefs=keep_beliefs)
        if int(first_bad) >= 0:
            t = int(first_bad)
            self._raise_bad_step(int(status), None, offset + t, seq.actions[t],
                                 seq.observations[t])
        T = len(seq.actions)
        if beliefs is not None:
            beliefs = np.asarray(beliefs)[:T]
            final = beliefs[-1]
        return FilterResult(beliefs, np.asarray(log_ev)[:T], np.asarray(ent)[:T],
                            np.asarray(final))

    def run_batch(self, actions, observations=None, *, beliefs=None,
                  keep_beliefs: bool = True) -> FilterResult:
        """:meth:`run` over ``B`` sequences of equal length at once (``vmap``).

        ``actions[i]``, ``observations[i]`` are the ``i``-th sequence; ``beliefs`` a
        ``(B, S)`` array of initial beliefs (default: the prior for each).  The result's
        arrays get a leading axis of length ``B``.
        """
        if len(actions) == 0:
            raise DomainError("run_batch needs at least one sequence")
        if observations is None:
            observations = [None] * len(actions)
        if len(observations) != len(actions):
            raise DomainError(f"{len(actions)} action sequences but {len(observations)} "
                              "observation sequences")
        seqs = [self._encode_sequence(a, o) for a, o in zip(actions, observations, strict=True)]
        lengths = {len(s.actions) for s in seqs}
        if len(lengths) != 1:
            raise DomainError(f"run_batch needs sequences of one length, got {sorted(lengths)}")
        observe_any = any(s.observe_any for s in seqs)
        if observe_any:
            # Sequences without any observation borrow a filler from one that has some.
            filler = next(s for s in seqs if s.observe_any).arrays[2]
            seqs = [s if s.observe_any
                    else s._replace(arrays=(*s.arrays[:2], filler, *s.arrays[3:]))
                    for s in seqs]
        stacked = [jax.tree_util.tree_map(lambda *x: np.stack(x), *[s.arrays[i] for s in seqs])
                   for i in range(4)]
        n = self.num_states
        if beliefs is None:
            b = np.broadcast_to(self.prior, (len(seqs), n))
        else:
            b = np.stack([self._check_belief(x, f"beliefs[{i}]", n) for i, x in enumerate(beliefs)])
            if len(b) != len(seqs):
                raise DomainError(f"{len(b)} initial beliefs for {len(seqs)} sequences")
        out_beliefs, log_ev, ent, final, first_bad, status = _scan_batch(
            self.transition, self.observation, b, *stacked,
            observe_any=observe_any, keep_beliefs=keep_beliefs)
        first_bad, status = np.asarray(first_bad), np.asarray(status)
        failed = np.flatnonzero(first_bad >= 0)
        if failed.size:
            i = int(failed[0])
            t = int(first_bad[i])
            self._raise_bad_step(int(status[i]), i, t, seqs[i].actions[t],
                                 seqs[i].observations[t])
        T = len(seqs[0].actions)
        if out_beliefs is not None:
            out_beliefs = np.asarray(out_beliefs)[:, :T]
            final = out_beliefs[:, -1]
        return FilterResult(out_beliefs, np.asarray(log_ev)[:, :T], np.asarray(ent)[:, :T],
                            np.asarray(final))

    def smooth(self, actions, observations=None, *, belief=None) -> SmootherResult:
        """Forward-backward smoothing of a recorded sequence (same conventions as :meth:`run`)."""
        b = self.prior if belief is None else self._check_belief(belief, "belief",
                                                                  self.num_states)
        seq = self._encode_sequence(actions, observations)
        smoothed, initial, log_ev, first_bad, status = _smooth(
            self.transition, self.observation, b, *seq.arrays, observe_any=seq.observe_any)
        if int(first_bad) >= 0:
            t = int(first_bad)
            self._raise_bad_step(int(status), None, t, seq.actions[t], seq.observations[t])
        T = len(seq.actions)
        return SmootherResult(np.asarray(smoothed)[:T], np.asarray(initial),
                              float(np.sum(np.asarray(log_ev)[:T])))

    # ----------------------------------------------------------------- helpers

    def _action(self, action) -> int:
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
            if not 0 <= action < self.transition.num_actions:
                raise DomainError(f"action index {action} is out of range (there are "
                                  f"{self.transition.num_actions})")
            return int(action)
        index = self._action_index.get(action)  # type: ignore[attr-defined]
        if index is None:
            shown = ", ".join(map(repr, self.actions[:8]))
            raise DomainError(f"unknown action {action!r} (known: {shown})")
        return index

    def _require_action_free_observation(self) -> None:
        table = getattr(self.observation, "table", None)
        if table is not None and table.shape[0] > 1:
            raise DomainError("this filter's observation table P(o | s', a) depends on the "
                              "action, so a step with an observation needs its action")

    @staticmethod
    def _check_belief(belief, name: str, n: int):
        """The validated belief: a numpy vector, or the caller's JAX array itself (checked
        through a host view), so that a belief already on the device is not copied."""
        b = np.asarray(belief, dtype=float)
        if b.shape != (n,):
            raise DomainError(f"{name} must be a vector of {n} probabilities, got shape "
                              f"{b.shape}")
        total = b.sum()  # non-finite if any entry is: one pass checks both
        if not np.isfinite(total) or b.min() < 0:
            raise DomainError(f"{name} must be finite and non-negative")
        if abs(total - 1.0) > _BELIEF_TOLERANCE:
            raise DomainError(f"{name} sums to {total:.9g}, expected 1 (tolerance "
                              f"{_BELIEF_TOLERANCE:g})")
        if isinstance(belief, jax.Array) and belief.dtype == jnp.result_type(float):
            return belief
        return b

    def _encode_sequence(self, actions, observations) -> _Sequence:
        actions = list(actions)
        steps = len(actions)
        observations = [None] * steps if observations is None else list(observations)
        if len(observations) != steps:
            raise DomainError(f"{steps} actions but {len(observations)} observations; give "
                              "one of each per step (None where there is none)")
        if steps == 0:
            raise DomainError("a sequence needs at least one step")
        index = np.array([0 if a is None else self._action(a) for a in actions], np.int32)
        has_action = np.array([a is not None for a in actions])
        has_obs = np.array([o is not None for o in observations])
        if np.any(has_obs & ~has_action):
            self._require_action_free_observation()
        encoded = [self.observation.encode(o) if o is not None else None for o in observations]
        observe_any = bool(has_obs.any())
        if observe_any:
            filler = encoded[int(np.argmax(has_obs))]
            encoded = [filler if e is None else e for e in encoded]
            stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *encoded)
        else:
            stacked = np.zeros(steps, np.int32)
        # Pad with steps that do nothing (no move, no observation) to a bucketed length, so
        # that sequences of nearby lengths share one compiled scan.
        pad = _padded_length(steps) - steps

        def padded(x):
            return np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])

        arrays = (padded(index), np.concatenate([has_action, np.zeros(pad, bool)]),
                  jax.tree_util.tree_map(padded, stacked),
                  np.concatenate([has_obs, np.zeros(pad, bool)]))
        return _Sequence(arrays, observe_any, actions, observations)

    def _raise_bad_step(self, status: int, sequence: int | None, t: int, action, observation):
        where = f"step {t}" if sequence is None else f"sequence {sequence}, step {t}"
        a = "none" if action is None else repr(self.actions[self._action(action)])
        o = "none" if observation is None else self.observation.describe(observation)
        if status == _NOT_FINITE:
            raise DomainError(f"{where} (action {a}, observation {o}): the observation model "
                              "gave a non-finite likelihood")
        raise ZeroEvidenceError(
            f"{where} (action {a}, observation {o}): the observation has probability zero "
            "given the belief and the action, P(o | a, belief) = 0",
            terms=(where, f"action {a}", f"observation {o}"))


def _graph_action_names(transition) -> tuple | None:
    """The action names of a transition given as networkx graph(s), as from_networkx names them."""
    import networkx as nx

    if isinstance(transition, nx.Graph):
        return (GRAPH_ACTION,)
    if isinstance(transition, Mapping) and all(isinstance(g, nx.Graph)
                                               for g in transition.values()):
        return tuple(transition)
    return None


def _padded_length(steps: int) -> int:
    """The next power of two (at least 8) up to 1024 steps, then the next multiple of 1024."""
    if steps <= 1024:
        return max(8, 1 << (steps - 1).bit_length())
    return -(-steps // 1024) * 1024


class _Sequence(NamedTuple):
    arrays: tuple  # (action indices, has_action, encoded observations, has_obs), padded
    observe_any: bool
    actions: list
    observations: list

