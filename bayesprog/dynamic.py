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
log-space carry needs three transcendental functions per state and step, which costs the
sparse update its speed on large maps; the only states it would keep that this
representation rounds to 0 are those below ~1e-308 of the total (float32: ~1e-38).

The pure functions (:func:`~bayesprog.filtering.filter_step`, ``filter_scan``,
``smoother_scan``, in :mod:`bayesprog.filtering`) take the transition and observation
pytrees and are ``jit``-compiled at the boundary by :class:`BayesFilter`, which translates
names, validates input and raises :class:`~bayesprog.errors.ZeroEvidenceError` naming the
first impossible step.  :meth:`BayesFilter.from_slice` compiles a one-slice program (the
belief, the move, the observation and, optionally, sensor resetting, written with the forms
of :mod:`bayesprog.forms.slice`) into such a filter.

The checks and encodings of what a filter is given (actions, observations, beliefs,
sequences), with the step named in every error, are in :mod:`bayesprog.filter_inputs`.
"""


from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import numpy as np

from bayesprog.errors import DomainError
from bayesprog.filter_inputs import (
    check_belief,
    checked_action,
    encode_sequence,
    encoded_observation,
    raise_bad_step,
    require_action_free_observation,
)
from bayesprog.filtering import (
    NOT_FINITE,
    OK,
    ZERO,
    Resetting,
    condition_on_host,
    entropy,
    filter_scan,
    filter_step,
    joint_step,
    scan,
    scan_batch,
    smooth,
    smoother_scan,
)
from bayesprog.host_step import host_step_for
from bayesprog.observations import ObservationModel, TableObservation
from bayesprog.transitions import GRAPH_ACTION, DenseTransition, SparseTransition, as_transition

__all__ = [
    "BayesFilter",
    "FilterResult",
    "SmootherResult",
    "entropy",
    "filter_scan",
    "filter_step",
    "smoother_scan",
]

#: the kinds of action a filter takes: an index (or name) of a finite set, or a value
#: passed to the transition as is (a distance in metres, a tuple of numbers)
ACTION_SPACES = ("index", "value")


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

    ``transition`` is a :class:`~bayesprog.transitions.DenseTransition`,
    :class:`~bayesprog.transitions.SparseTransition` or any transition kernel pytree with
    ``num_states``, ``predict(belief, action)`` and ``pullback(values, action)``;
    ``observation`` an observation model (:mod:`bayesprog.observations`), ``prior`` the
    belief over states at time 0 (uniform when ``None``), ``states`` / ``actions`` the names
    used in messages and accepted in place of indices.  ``action_space`` ``"index"``: an
    action is an index (or name) of the transition's actions; ``"value"``: it is passed to
    the kernel as a number or tuple of numbers (a distance in metres, say).  ``reset``:
    sensor resetting (:class:`~bayesprog.filtering.Resetting`), applied at every step that
    has an observation.  Beliefs go in and come out as numpy probability vectors.
    """

    transition: Any
    observation: ObservationModel
    prior: np.ndarray | None = None
    states: tuple | None = None
    actions: tuple | None = None
    reset: Resetting | None = None
    action_space: str = "index"
    program: Any = None

    def __post_init__(self) -> None:
        n = self.transition.num_states
        if self.observation.num_states != n:
            raise DomainError(f"the observation model has {self.observation.num_states} states, "
                              f"the transition {n}")
        if self.action_space not in ACTION_SPACES:
            raise DomainError(f"action_space {self.action_space!r}: choose one of "
                              f"{', '.join(ACTION_SPACES)}")
        indexed = self.action_space == "index"
        table = getattr(self.observation, "table", None)
        if indexed and table is not None and table.shape[0] not in (
                1, self.transition.num_actions):
            raise DomainError(f"the observation table has {table.shape[0]} actions, the "
                              f"transition {self.transition.num_actions}")
        prior = (np.full(n, 1.0 / n) if self.prior is None
                 else np.array(check_belief(self.prior, "prior", n)))
        prior.setflags(write=False)
        object.__setattr__(self, "prior", prior)
        states = tuple(range(n)) if self.states is None else tuple(self.states)
        if len(states) != n:
            raise DomainError(f"{len(states)} state names for {n} states")
        if indexed:
            actions = (tuple(range(self.transition.num_actions)) if self.actions is None
                       else tuple(self.actions))
            if len(actions) != self.transition.num_actions:
                raise DomainError(f"{len(actions)} action names for "
                                  f"{self.transition.num_actions} actions")
        else:
            actions = ()
        if self.reset is not None and np.shape(self.reset.arrival) != (n,):
            raise DomainError(f"the reset distribution has shape {np.shape(self.reset.arrival)}"
                              f", the filter {n} states")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "_action_index", {a: i for i, a in enumerate(actions)})
        # host arrays for a single step from Python (None: the step stays compiled)
        host = host_step_for(self.transition, self.observation) if indexed else None
        object.__setattr__(self, "_host", host)
        # what compiled code sees of the observation model: its encoder runs on the host
        # only, and a new encoder (a map updated, say) must not trigger a new trace
        compiled = self.observation
        if getattr(compiled, "encoder", None) is not None:
            compiled = dataclasses.replace(compiled, encoder=None)
        if host is None:
            # on the device once, not at every call of the compiled step
            compiled = jax.tree_util.tree_map(jax.numpy.asarray, compiled)
        object.__setattr__(self, "_compiled", compiled)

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
        from bayesprog.description import Program
        from bayesprog.slice import observation_question

        observation = observation_question(state, list(observations), variables)
        if prior is not None and hasattr(prior, "form") and hasattr(prior, "left"):
            prior_program = Program([state], [prior])
            prior = np.asarray(prior_program.ask(searched=state)({}).probs, dtype=float)
        if actions is None:
            actions = _graph_action_names(transition)
        return cls(as_transition(transition), observation, prior=prior,
                   states=tuple(state.axis_values), actions=actions)

    @classmethod
    def from_slice(cls, program, *, prior=None) -> BayesFilter:
        """The filter of a one-slice program ``P(SE) P(A…) P(S_prev | SE) P(S | S_prev A…)
        Π_k P(O_k | S)`` (see :mod:`bayesprog.forms.slice`).

        The term with a :class:`~bayesprog.forms.PriorBelief` form says which variable is
        the previous state and which the carried belief; the term with a
        :class:`~bayesprog.forms.TransitionKernel` form gives the filter's transition (its
        kernel, sparse or dense as it is) and names the state S and the action variables;
        with its ``reset_to``, the reset mass's term must be a
        :class:`~bayesprog.forms.SensorResetting`, whose rule the filter applies at every
        step.  The observation terms P(O_k | S): a single
        :class:`~bayesprog.forms.LikelihoodVector` becomes a
        :class:`~bayesprog.observations.VectorObservation` (the observation's score vector
        is computed when it is encoded, outside the compiled update); any other forms are
        compiled into the question P(S | O…) as by :meth:`from_program`.  A step's action
        is the Known value of the action variable (a tuple for several; an index or name
        when it is a Discrete variable) and its observation the value of O (a dict of them
        for several observation variables).  ``prior``: the belief at time 0 (uniform when
        None).  The filter answers step by step what ``program.ask(S, known=[SE, A…, O…])``
        answers (with the reset mass the rule chose, where there is one).
        """
        from bayesprog.slice import compile_slice

        parts = compile_slice(program)
        return cls(parts.transition, parts.observation, prior=prior, states=parts.states,
                   actions=parts.actions, reset=parts.reset, action_space=parts.action_space,
                   program=program)

    # ----------------------------------------------------------------- one step

    @property
    def num_states(self) -> int:
        return self.transition.num_states

    def step(self, belief, action=None, observation=None, *, encoded: bool = False,
             index: int | None = None) -> np.ndarray:
        """``P(S' | o, a, b) ∝ P(o | S', a) Σ_s P(S' | s, a) b(s)`` as a numpy vector.

        ``action`` / ``observation`` are indices or names (values, for a ``"value"``
        action space); ``action=None`` is an observation-only step (no move),
        ``observation=None`` a prediction-only step; ``encoded``: the observation is given
        already encoded (what ``observation.encode`` returns); ``index``: the step's
        number, for error messages.  Raises :class:`ZeroEvidenceError` when the
        observation is impossible.

        With table or vector observations and a dense or sparse transition the step runs on
        the host (:mod:`bayesprog.host_step`): a jitted call would cost XLA:CPU's dispatch,
        tens of µs, more than a small update.  Otherwise it is the compiled step; a
        sequence is cheaper per step through :meth:`run` either way.
        """
        b = check_belief(belief, "belief", self.num_states)
        where = "this step" if index is None else f"step {index}"
        a = checked_action(self, action, where)
        if action is None and observation is not None:
            require_action_free_observation(self)
        enc = (None if observation is None
               else encoded_observation(self, observation, encoded, where))
        if self._host is not None:
            joint, total = self._host.joint(
                np.asarray(b, dtype=np.float64), a if action is not None else None, enc,
                self.reset)
            status = OK if np.isfinite(total) and total > 0 else (
                ZERO if np.isfinite(total) else NOT_FINITE)
            posterior = np.divide(joint, total, out=joint) if status == OK else np.asarray(b)
        else:
            joint, _ = joint_step(self.transition, self._compiled, b, a, enc, self.reset,
                                  predict=action is not None, observe=observation is not None)
            posterior, status = condition_on_host(np.asarray(joint), b)
        if status != OK:
            raise_bad_step(self, status, where, action, observation, encoded)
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
            chunk: int = 1000, encoded: bool = False) -> FilterResult:
        """The filter over ``T`` steps (``actions[t]`` then ``observations[t]``).

        ``None`` entries (or ``observations=None``) mark steps without action or
        observation; ``encoded``: the observations are given already encoded.  Raises
        :class:`ZeroEvidenceError` (or :class:`~bayesprog.errors.DomainError` for a bad
        action or observation) naming the first bad step.  With ``progress``, a long
        sequence runs as compiled scans of ``chunk`` steps, the belief carried from one to
        the next, under a progress bar (the same answers).
        """
        b = self.prior if belief is None else check_belief(belief, "belief",
                                                                  self.num_states)
        actions = list(actions)
        observations = [None] * len(actions) if observations is None else list(observations)
        if chunk < 1:
            raise DomainError(f"chunk must be a positive number of steps, got {chunk}")
        if not progress or len(actions) <= chunk or len(observations) != len(actions):
            return self._run(actions, observations, b, keep_beliefs, 0, encoded)
        from tqdm.auto import tqdm

        parts = []
        with tqdm(total=len(actions), desc="filter", unit="step", leave=False) as bar:
            for start in range(0, len(actions), chunk):
                stop = start + chunk
                part = self._run(actions[start:stop], observations[start:stop], b,
                                 keep_beliefs, start, encoded)
                b = part.final
                parts.append(part)
                bar.update(len(part.log_evidence))
        beliefs = np.concatenate([p.beliefs for p in parts]) if keep_beliefs else None
        return FilterResult(beliefs, np.concatenate([p.log_evidence for p in parts]),
                            np.concatenate([p.entropy for p in parts]), parts[-1].final)

    def _run(self, actions, observations, b, keep_beliefs: bool, offset: int,
             encoded: bool) -> FilterResult:
        """:meth:`run` of one compiled scan; errors name steps counted from ``offset``."""
        seq = encode_sequence(self, actions, observations, encoded, offset)
        beliefs, log_ev, ent, final, first_bad, status = scan(
            self.transition, self._compiled, b, *seq.arrays,
            observe_any=seq.observe_any, keep_beliefs=keep_beliefs, reset=self.reset)
        if int(first_bad) >= 0:
            t = int(first_bad)
            raise_bad_step(self, int(status), f"step {offset + t}", seq.actions[t],
                                 seq.observations[t], encoded)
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
        seqs = []
        for i, (a, o) in enumerate(zip(actions, observations, strict=True)):
            try:
                seqs.append(encode_sequence(self, a, o, False, 0))
            except DomainError as exc:
                raise DomainError(f"sequence {i}, {exc}") from exc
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
            b = np.stack([check_belief(x, f"beliefs[{i}]", n) for i, x in enumerate(beliefs)])
            if len(b) != len(seqs):
                raise DomainError(f"{len(b)} initial beliefs for {len(seqs)} sequences")
        out_beliefs, log_ev, ent, final, first_bad, status = scan_batch(
            self.transition, self._compiled, b, *stacked, self.reset,
            observe_any=observe_any, keep_beliefs=keep_beliefs)
        first_bad, status = np.asarray(first_bad), np.asarray(status)
        failed = np.flatnonzero(first_bad >= 0)
        if failed.size:
            i = int(failed[0])
            t = int(first_bad[i])
            raise_bad_step(self, int(status[i]), f"sequence {i}, step {t}",
                                 seqs[i].actions[t], seqs[i].observations[t], False)
        T = len(seqs[0].actions)
        if out_beliefs is not None:
            out_beliefs = np.asarray(out_beliefs)[:, :T]
            final = out_beliefs[:, -1]
        return FilterResult(out_beliefs, np.asarray(log_ev)[:, :T], np.asarray(ent)[:, :T],
                            np.asarray(final))

    def smooth(self, actions, observations=None, *, belief=None,
               encoded: bool = False) -> SmootherResult:
        """Forward-backward smoothing of a recorded sequence (same conventions as :meth:`run`).

        Not defined with sensor resetting, whose transition depends on each step's
        evidence (a :class:`~bayesprog.errors.DomainError` says so)."""
        if self.reset is not None:
            raise DomainError("smoothing is not defined with sensor resetting: the reset mass "
                              "of a step depends on its evidence; smooth a filter without it")
        b = self.prior if belief is None else check_belief(belief, "belief",
                                                                  self.num_states)
        seq = encode_sequence(self, actions, observations, encoded, 0)
        smoothed, initial, log_ev, first_bad, status = smooth(
            self.transition, self._compiled, b, *seq.arrays, observe_any=seq.observe_any)
        if int(first_bad) >= 0:
            t = int(first_bad)
            raise_bad_step(self, int(status), f"step {t}", seq.actions[t],
                                 seq.observations[t], encoded)
        T = len(seq.actions)
        return SmootherResult(np.asarray(smoothed)[:T], np.asarray(initial),
                              float(np.sum(np.asarray(log_ev)[:T])))


def _graph_action_names(transition) -> tuple | None:
    """The action names of a transition given as networkx graph(s), as from_networkx names them."""
    import networkx as nx

    if isinstance(transition, nx.Graph):
        return (GRAPH_ACTION,)
    if isinstance(transition, Mapping) and all(isinstance(g, nx.Graph)
                                               for g in transition.values()):
        return tuple(transition)
    return None
