"""Checking and encoding what a :class:`~bayesprog.dynamic.BayesFilter` is given: actions,
observations, beliefs and whole sequences, with the step named in every error.

Each function takes the filter first and reads only its fixed structure (its transition,
observation model, action names and action space).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from bayesprog.errors import BayesProgError, DomainError, ZeroEvidenceError
from bayesprog.filtering import NOT_FINITE

__all__ = [
    "EncodedSequence",
    "action_argument",
    "check_belief",
    "checked_action",
    "encode_sequence",
    "encoded_observation",
    "padded_length",
    "raise_bad_step",
    "require_action_free_observation",
]

# A belief given by the user must sum to one this closely (the pomdp.org files round their
# start beliefs to 6 decimals).
BELIEF_TOLERANCE = 1e-5


def action_argument(f, action):
    """The action as the transition takes it: an index, or a float array of values."""
    if f.action_space == "value":
        try:
            value = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise DomainError(f"action {action!r} is not a number or tuple of numbers"
                              ) from None
        if isinstance(action, (bool, np.bool_)) or not np.all(np.isfinite(value)):
            raise DomainError(f"action {action!r} must be finite numbers")
        return value
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        if not 0 <= action < f.transition.num_actions:
            raise DomainError(f"action index {action} is out of range (there are "
                              f"{f.transition.num_actions})")
        return int(action)
    index = f._action_index.get(action)  # type: ignore[attr-defined]
    if index is None:
        shown = ", ".join(map(repr, f.actions[:8]))
        raise DomainError(f"unknown action {action!r} (known: {shown})")
    return index

def checked_action(f, action, where: str):
    """:func:`action_argument` with the step named in the error; a placeholder for None."""
    if action is None:
        return np.float64(0.0) if f.action_space == "value" else np.int32(0)
    try:
        a = action_argument(f, action)
    except DomainError as exc:
        raise DomainError(f"{where}: {exc}") from None
    return a if f.action_space == "value" else np.int32(a)

def encoded_observation(f, observation, encoded: bool, where: str):
    """The observation encoded for the compiled step, the step named in any error."""
    try:
        if encoded:
            return jax.tree_util.tree_map(np.asarray, observation)
        return f.observation.encode(observation)
    except BayesProgError as exc:
        raise DomainError(f"{where}: {exc}") from None

def require_action_free_observation(f) -> None:
    table = getattr(f.observation, "table", None)
    if table is not None and table.shape[0] > 1:
        raise DomainError("this filter's observation table P(o | s', a) depends on the "
                          "action, so a step with an observation needs its action")

def check_belief(belief, name: str, n: int):
    """The validated belief: a numpy vector, or the caller's JAX array itself (checked
    through a host view), so that a belief already on the device is not copied."""
    b = np.asarray(belief, dtype=float)
    if b.shape != (n,):
        raise DomainError(f"{name} must be a vector of {n} probabilities, got shape "
                          f"{b.shape}")
    total = b.sum()  # non-finite if any entry is: one pass checks both
    if not np.isfinite(total) or b.min() < 0:
        raise DomainError(f"{name} must be finite and non-negative")
    if abs(total - 1.0) > BELIEF_TOLERANCE:
        raise DomainError(f"{name} sums to {total:.9g}, expected 1 (tolerance "
                          f"{BELIEF_TOLERANCE:g})")
    if isinstance(belief, jax.Array) and belief.dtype == np.result_type(float):
        return belief
    return b

def encode_sequence(f, actions, observations, encoded: bool, offset: int) -> EncodedSequence:
    actions = list(actions)
    steps = len(actions)
    observations = [None] * steps if observations is None else list(observations)
    if len(observations) != steps:
        raise DomainError(f"{steps} actions but {len(observations)} observations; give "
                          "one of each per step (None where there is none)")
    if steps == 0:
        raise DomainError("a sequence needs at least one step")
    index = [checked_action(f, a, f"step {offset + t}") for t, a in enumerate(actions)]
    index = np.stack(index) if f.action_space == "value" else np.asarray(index, np.int32)
    has_action = np.array([a is not None for a in actions])
    has_obs = np.array([o is not None for o in observations])
    if np.any(has_obs & ~has_action):
        require_action_free_observation(f)
    encoded = [None if o is None else encoded_observation(f, o, encoded, f"step {offset + t}")
               for t, o in enumerate(observations)]
    observe_any = bool(has_obs.any())
    if observe_any:
        filler = encoded[int(np.argmax(has_obs))]
        encoded = [filler if e is None else e for e in encoded]
        try:
            stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *encoded)
        except ValueError as exc:
            raise DomainError(f"the encoded observations differ in shape ({exc})") from None
    else:
        stacked = np.zeros(steps, np.int32)
    # Pad with steps that do nothing (no move, no observation) to a bucketed length, so
    # that sequences of nearby lengths share one compiled scan.
    pad = padded_length(steps) - steps

    def padded(x):
        return np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])

    arrays = (padded(index), np.concatenate([has_action, np.zeros(pad, bool)]),
              jax.tree_util.tree_map(padded, stacked),
              np.concatenate([has_obs, np.zeros(pad, bool)]))
    return EncodedSequence(arrays, observe_any, actions, observations)

def raise_bad_step(f, status: int, where: str, action, observation, encoded: bool):
    if action is None:
        a = "none"
    elif f.action_space == "value":
        a = repr(action)
    else:
        a = repr(f.actions[action_argument(f, action)])
    if observation is None:
        o = "none"
    elif encoded:
        o = "given encoded"
    else:
        o = f.observation.describe(observation)
    if status == NOT_FINITE:
        raise DomainError(f"{where} (action {a}, observation {o}): the observation model "
                          "gave a non-finite likelihood")
    raise ZeroEvidenceError(
        f"{where} (action {a}, observation {o}): the observation has probability zero "
        "given the belief and the action, P(o | a, belief) = 0",
        terms=(where, f"action {a}", f"observation {o}"))


def padded_length(steps: int) -> int:
    """The next power of two (at least 8) up to 1024 steps, then the next multiple of 1024."""
    if steps <= 1024:
        return max(8, 1 << (steps - 1).bit_length())
    return -(-steps // 1024) * 1024


class EncodedSequence(NamedTuple):
    """A sequence of steps as the compiled scan takes it, and the steps as given."""

    arrays: tuple  # (action indices, has_action, encoded observations, has_obs), padded
    observe_any: bool
    actions: list
    observations: list
