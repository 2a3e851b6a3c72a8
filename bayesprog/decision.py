"""Simple decisions on a belief, for active localization.

* :func:`value_iteration` — the MDP's optimal ``Q[a, s] = r[a, s] + γ Σ_{s'} T(s'|s,a) V(s')``
  with ``V(s) = max_a Q[a, s]`` (the fully observable problem behind the POMDP);
* :func:`most_likely_state_action` — ``argmax_a Q[a, argmax_s b(s)]``;
* :func:`qmdp_action` — ``argmax_a Σ_s b(s) Q[a, s]`` (QMDP);
* :func:`expected_entropy` / :func:`min_entropy_action` — for each action, the expected
  entropy (nats) of the next belief, ``E_o[H(b'_{a,o})] = Σ_o P(o | b, a) H(b'_{a,o})``,
  and the action that minimises it.

Transitions are :mod:`bayesprog.transitions` objects or dense ``T[a, s, s']`` arrays;
observation tables are ``O[a, s', o] = P(o | s', a)`` (or ``(1, S, O)``/``(S, O)`` when
the observation does not depend on the action).  Rewards are maximised: negate a cost.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError
from bayesprog.transitions import DenseTransition, SparseTransition, Transition

__all__ = [
    "expected_entropy",
    "min_entropy_action",
    "most_likely_state_action",
    "qmdp_action",
    "qmdp_values",
    "value_iteration",
]


def _transition(transition) -> Transition:
    if isinstance(transition, (DenseTransition, SparseTransition)):
        return transition
    return DenseTransition.from_array(transition, tolerance=1e-5)


# --------------------------------------------------------------------------- MDP values


@partial(jax.jit, static_argnames=("max_iterations",))
def _value_iteration(transition, rewards, discount, tol, max_iterations: int):
    actions = jnp.arange(rewards.shape[0])
    backup = jax.vmap(lambda v, a: transition.pullback(v, a), in_axes=(None, 0))

    def q_of(v):
        return rewards + discount * backup(v, actions)

    def cond(state):
        _, residual, i = state
        return (residual > tol) & (i < max_iterations)

    def body(state):
        v, _, i = state
        new = jnp.max(q_of(v), axis=0)
        return new, jnp.max(jnp.abs(new - v)), i + 1

    v0 = jnp.max(rewards, axis=0)
    v, residual, iterations = jax.lax.while_loop(
        cond, body, (v0, jnp.asarray(jnp.inf, v0.dtype), jnp.asarray(0)))
    return q_of(v), v, residual, iterations


def value_iteration(
    transition,
    rewards,
    discount: float,
    *,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
) -> tuple[np.ndarray, np.ndarray]:
    """The optimal ``(Q[a, s], V[s])`` of the MDP ``(T, r, γ)`` by value iteration.

    ``rewards[a, s]`` is the expected immediate reward of doing ``a`` in ``s`` (for a
    POMDP file, :meth:`~bayesprog.pomdp_format.Pomdp.expected_reward`).  Iterates until
    the sup-norm change of ``V`` is below ``tol`` (``V`` is then within
    ``tol·γ/(1-γ)`` of the optimum); raises :class:`DomainError` if ``γ`` is not in
    [0, 1) or the iteration does not converge in ``max_iterations``.
    """
    t = _transition(transition)
    r = jnp.asarray(rewards, dtype=jnp.result_type(float))
    if r.shape != (t.num_actions, t.num_states):
        raise DomainError(f"rewards must have shape (A, S) = ({t.num_actions}, {t.num_states}), "
                          f"got {r.shape}")
    if not np.all(np.isfinite(np.asarray(r))):
        raise DomainError("rewards must be finite")
    if not 0.0 <= discount < 1.0:
        raise DomainError(f"value iteration needs a discount in [0, 1), got {discount}")
    q, v, residual, iterations = _value_iteration(t, r, discount, tol, max_iterations)
    if float(residual) > tol:
        raise DomainError(f"value iteration did not converge in {int(iterations)} iterations "
                          f"(last change {float(residual):.3g} > tol {tol:g})")
    return np.asarray(q), np.asarray(v)


# --------------------------------------------------------------------------- choices


def _belief(belief, num_states: int) -> np.ndarray:
    b = np.asarray(belief, dtype=float)
    if b.shape != (num_states,):
        raise DomainError(f"belief must be a vector of {num_states} probabilities, got shape "
                          f"{b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b < 0) or abs(b.sum() - 1) > 1e-6:
        raise DomainError("belief must be finite, non-negative and sum to one")
    return b


def qmdp_values(belief, q_values) -> np.ndarray:
    """``Σ_s b(s) Q[a, s]`` for every action ``a``: QMDP's value of each action."""
    q = np.asarray(q_values)
    return q @ _belief(belief, q.shape[1])


def qmdp_action(belief, q_values) -> int:
    """QMDP: ``argmax_a Σ_s b(s) Q[a, s]`` (the first maximiser on ties)."""
    return int(np.argmax(qmdp_values(belief, q_values)))


def most_likely_state_action(belief, q_values) -> int:
    """``argmax_a Q[a, s*]`` at the most likely state ``s* = argmax_s b(s)``."""
    q = np.asarray(q_values)
    return int(np.argmax(q[:, int(np.argmax(_belief(belief, q.shape[1])))]))


def _xlogx(p):
    return jnp.where(p > 0, p * jnp.log(jnp.where(p > 0, p, 1)), 0)


@jax.jit
def _expected_entropy(transition, table, belief):
    def one(a):
        predicted = transition.predict(belief, a)
        joint = predicted[:, None] * table[a if table.shape[0] > 1 else 0]   # P(s', o | b, a)
        p_obs = jnp.sum(joint, axis=0)
        # Σ_o P(o) H(S' | o) = H(S', O) - H(O)
        return -jnp.sum(_xlogx(joint)) + jnp.sum(_xlogx(p_obs))

    return jax.vmap(one)(jnp.arange(transition.num_actions))


def expected_entropy(belief, transition, observation_table) -> np.ndarray:
    """``E_o[H(b'_{a,o})]`` in nats for every action ``a``, where
    ``b'_{a,o}(s') ∝ P(o | s', a) Σ_s T(s'|s,a) b(s)`` and ``o ~ P(o | b, a)``."""
    t = _transition(transition)
    table = jnp.asarray(observation_table, dtype=jnp.result_type(float))
    if table.ndim == 2:
        table = table[None]
    if table.ndim != 3 or table.shape[1] != t.num_states or table.shape[0] not in (
            1, t.num_actions):
        raise DomainError(f"the observation table must have shape (A, S, O) with S = "
                          f"{t.num_states}, got {table.shape}")
    b = _belief(belief, t.num_states)
    return np.asarray(_expected_entropy(t, table, jnp.asarray(b, table.dtype)))


def min_entropy_action(belief, transition, observation_table) -> int:
    """The action whose next belief has the least expected entropy (active localization)."""
    return int(np.argmin(expected_entropy(belief, transition, observation_table)))
