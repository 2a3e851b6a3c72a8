"""The pure math of Bayes filters: one step, a scan over a sequence, the smoother.

The filter of ``P(S_0) Π_t P(S_t | S_{t-1} A_t) P(O_t | S_t)`` updates a belief with

    b'(s') ∝ P(o | s', a) Σ_s P(s' | s, a) b(s)

Transitions and observation models are JAX pytrees (:mod:`bayesprog.transitions`,
:mod:`bayesprog.observations`, or any pytree with the same methods); these functions are
``jit``-compiled at the boundary by :class:`~bayesprog.dynamic.BayesFilter`.

Sensor resetting (:class:`Resetting`) is the transition mixed with a reset distribution a,

    P(s' | s, a, r) = (1 − r) T(s, a, s') + r a(s'),

where the reset mass r of a step is chosen from that step's evidence: r = 0 while the
predicted belief explains the observation, and when the best state explains it more than
e^threshold times better than the prediction does (the robot is lost: a kidnapping),
r = mix · E_pred / (mix · E_pred + (1 − mix) · E_a), with E_pred = Σ pred · lik and
E_a = Σ a · lik, which makes the posterior (1 − mix) · P(S | prediction, o) + mix ·
P(S | a, o): the belief after the step is mixed with what the observation alone says.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "Resetting",
    "entropy",
    "filter_scan",
    "filter_step",
    "reset_mass",
    "smoother_scan",
]

# Step status codes carried through a scan.
OK, ZERO, NOT_FINITE = 0, 1, 2


class Resetting(NamedTuple):
    """Sensor resetting of a filter (a pytree): ``threshold`` in nats, ``mix`` in (0, 1],
    ``arrival`` the reset distribution a over the states (S,)."""

    threshold: jax.Array
    mix: jax.Array
    arrival: jax.Array


def entropy(belief: jax.Array | np.ndarray) -> jax.Array | np.ndarray:
    """``H(b) = -Σ_s b(s) log b(s)`` in nats (with ``0 log 0 = 0``); over the last axis.

    A JAX array (or a tracer) is reduced by JAX; any other array by numpy: a host loop
    whose belief grows by a state per step (loop closing) would otherwise compile every
    operation anew for every length."""
    if not isinstance(belief, jax.Array):
        b = np.asarray(belief, dtype=float)
        return -np.sum(np.where(b > 0, b * np.log(np.where(b > 0, b, 1.0)), 0.0), axis=-1)
    safe = jnp.where(belief > 0, belief, 1)
    return -jnp.sum(jnp.where(belief > 0, belief * jnp.log(safe), 0), axis=-1)


def reset_mass(predicted: jax.Array, lik: jax.Array, reset: Resetting) -> jax.Array:
    """The reset mass r of a step (module docstring): 0 unless
    ``log max_s lik(s) − log Σ_s predicted(s) lik(s) > threshold``.

    ``predicted`` (S,) is the belief after the move, ``lik`` (S,) the observation's
    likelihood up to a constant factor.
    """
    e_pred = jnp.sum(predicted * lik)
    e_arrival = jnp.sum(reset.arrival * lik)
    top = jnp.max(lik)
    lost = jnp.log(top) - jnp.log(e_pred) > reset.threshold
    mixed = reset.mix * e_pred
    denominator = mixed + (1.0 - reset.mix) * e_arrival
    r = jnp.where(denominator > 0, mixed / jnp.where(denominator > 0, denominator, 1.0), 0.0)
    return jnp.where(lost, r, 0.0)


def _reset_prior(predicted: jax.Array, lik: jax.Array, reset: Resetting | None) -> jax.Array:
    """``(1 − r) predicted + r · Σ predicted · a``: the prediction under the reset mass r."""
    if reset is None:
        return predicted
    r = reset_mass(predicted, lik, reset)
    return (1.0 - r) * predicted + r * jnp.sum(predicted) * reset.arrival


def condition(prior: jax.Array, lik: jax.Array, log_scale: jax.Array):
    """``prior · lik`` normalised, ``log Σ prior · lik + log_scale``, and a status code.

    On zero or non-finite evidence the prior is returned unchanged (flagged), so nothing
    downstream of a failed step becomes NaN.
    """
    joint = prior * lik
    total = jnp.sum(joint)
    status = jnp.where(jnp.isfinite(total), jnp.where(total > 0, OK, ZERO), NOT_FINITE)
    good = status == OK
    posterior = _divide_or_keep(good, joint, total, prior)
    log_evidence = jnp.where(good, jnp.log(jnp.where(good, total, 1)) + log_scale, -jnp.inf)
    return posterior, log_evidence, status


def _divide_or_keep(good: jax.Array, v: jax.Array, total: jax.Array, fallback: jax.Array):
    """``v / total`` where the scalar ``good`` holds, else ``fallback``."""
    # a lax.cond, not jnp.where: XLA:CPU runs a vector select (or any element-wise use) of
    # a scalar computed from a reduction as a separate, slow kernel; under vmap the cond
    # becomes that select anyway
    return jax.lax.cond(good, lambda: v / total, lambda: fallback)


def filter_step(
    transition: Any,
    observation: Any,
    belief: jax.Array,
    action: Any,
    encoded: Any,
    *,
    predict: bool = True,
    observe: bool = True,
    reset: Resetting | None = None,
):
    """One filter step: ``b'(s') ∝ P(o | s', a) Σ_s P(s' | s, a) b(s)``.

    Returns ``(b', log P(o | belief, a), status)`` with status 0 (fine), 1 (the observation
    has probability zero) or 2 (the observation model gave a non-finite likelihood).
    ``predict=False`` skips the transition, ``observe=False`` the observation; ``reset``
    applies sensor resetting (module docstring) to a step with an observation.
    """
    predicted = transition.predict(belief, action) if predict else belief
    if not observe:
        return condition(predicted, jnp.ones_like(predicted), jnp.zeros((), predicted.dtype))
    lik, log_scale = observation.likelihood(action, encoded)
    return condition(_reset_prior(predicted, lik, reset), lik, log_scale)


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


def _masked_reset(predicted, lik, has_obs, reset: Resetting | None):
    """The reset prediction where the step has an observation (sensor resetting needs one)."""
    if reset is None:
        return predicted
    return jax.lax.cond(has_obs, lambda: _reset_prior(predicted, lik, reset),
                        lambda: predicted)


def filter_scan(
    transition: Any,
    observation: Any,
    belief: jax.Array,
    actions: Any,
    has_action: jax.Array,
    encoded: Any,
    has_obs: jax.Array,
    *,
    observe_any: bool = True,
    keep_beliefs: bool = True,
    reset: Resetting | None = None,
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
        predicted = _masked_reset(predicted, lik, ho, reset)
        posterior, log_ev, status = condition(predicted, lik, log_scale)
        new_bad = (first_bad < 0) & (status != OK)
        first_bad = jnp.where(new_bad, t, first_bad)
        bad_status = jnp.where(new_bad, status, bad_status)
        out = (posterior if keep_beliefs else None, log_ev, entropy(posterior))
        return (posterior, first_bad, bad_status, t + 1), out

    init = (belief, jnp.asarray(-1, jnp.int32), jnp.asarray(OK, jnp.int32),
            jnp.asarray(0, jnp.int32))
    (final, first_bad, bad_status, _), (beliefs, log_ev, ent) = jax.lax.scan(
        body, init, (actions, has_action, encoded, has_obs))
    return beliefs, log_ev, ent, final, first_bad, bad_status


def smoother_scan(
    transition: Any,
    observation: Any,
    belief: jax.Array,
    actions: Any,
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
def joint_step(transition, observation, belief, action, encoded, reset, *, predict: bool,
               observe: bool):
    """The unnormalised ``P(o | s', a) Σ_s P(s' | s, a) b(s)`` and the likelihood's scale
    (``reset``: the prediction mixed by the step's reset mass)."""
    # BayesFilter.step normalises this on the host: the scalar checks and the division of
    # condition() are more XLA:CPU kernels, which for one call on a small problem cost
    # more than the update itself
    predicted = transition.predict(belief, action) if predict else belief
    if not observe:
        return predicted, jnp.zeros((), predicted.dtype)
    lik, log_scale = observation.likelihood(action, encoded)
    return _reset_prior(predicted, lik, reset) * lik, log_scale


def condition_on_host(joint: np.ndarray, fallback) -> tuple[np.ndarray, int]:
    """:func:`condition` in numpy for one step: ``(joint / Σ joint, status)``."""
    total = joint.sum()
    if not np.isfinite(total):
        return np.asarray(fallback), NOT_FINITE
    if total <= 0:
        return np.asarray(fallback), ZERO
    return joint / total, OK


scan = jax.jit(filter_scan, static_argnames=("observe_any", "keep_beliefs"))


@partial(jax.jit, static_argnames=("observe_any", "keep_beliefs"))
def scan_batch(transition, observation, beliefs, actions, has_action, encoded, has_obs, reset,
               *, observe_any: bool, keep_beliefs: bool):
    """:func:`filter_scan` over a batch of sequences (leading axis), jitted."""
    run = partial(filter_scan, observe_any=observe_any, keep_beliefs=keep_beliefs, reset=reset)
    return jax.vmap(run, in_axes=(None, None, 0, 0, 0, 0, 0))(
        transition, observation, beliefs, actions, has_action, encoded, has_obs)


smooth = jax.jit(smoother_scan, static_argnames=("observe_any",))
