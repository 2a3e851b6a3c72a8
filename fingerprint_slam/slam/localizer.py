"""POMDP localization on a topological map: the engine's compilation of the program.

The POMDP of paper 001 §III.B (thesis §6.3.3): states are the map's nodes (or the motion
states of :mod:`fingerprint_slam.slam.motion`, UNMAPPED among them), the action of a step
is the odometric distance d (metres) travelled since the previous reading, the observation
is the reading's descriptor.  The belief update is

    SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s)

with OS(o, s') = exp(β s(o, node(s'))), the place model's match of the reading with the
node (:mod:`fingerprint_slam.place.model`; for fingerprints (1 / (1 + GA*))^β), and T the
motion term.  :class:`Localizer` builds :func:`programs.pomdp_localization.
pomdp_localization` from these two terms (and sensor resetting, :class:`ResetConfig`) and
runs the filter the engine compiles from it (:meth:`bayesprog.BayesFilter.from_slice`):
the program is what runs.  On a large map a step matches the reading only against the
nodes that can matter (:mod:`fingerprint_slam.slam.gating`, :class:`LocalizerConfig`'s
``gating``); the full match is ``gating.exact``.  The entropy of the belief (nats) is
reported at every step: low means confident, high means lost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

import bayesprog as bp
from bayesprog.errors import DomainError
from bayesprog.filtering import entropy
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.gating import (
    GatedMatch,
    GatingConfig,
    NodeIndex,
    gated_match,
    gated_scores,
)
from fingerprint_slam.slam.motion import MotionConfig, NodeMotion, node_extents, node_motion
from fingerprint_slam.slam.topomap import TopologicalMap
from programs.pomdp_localization import pomdp_localization

__all__ = [
    "UNMAPPED",
    "Localizer",
    "LocalizerConfig",
    "ResetConfig",
    "RunResult",
    "StepResult",
    "encoded_scores",
    "localization_program",
    "motion_state_names",
]

#: the motion state "off the map" (:class:`~fingerprint_slam.slam.motion.MotionConfig`'s
#: ``exit_rate``)
UNMAPPED = "UNMAPPED"


def encoded_scores(scores: np.ndarray, model: PlaceModel, motion: NodeMotion) -> np.ndarray:
    """The observation's vector for the filter: the place model's scores (..., N) of the
    nodes, then the UNMAPPED state's, the model's reference score (a place not mapped),
    when the motion has that state."""
    scores = np.asarray(scores, dtype=float)
    if not motion.unmapped:
        return scores
    reference = np.full((*scores.shape[:-1], 1), float(model.reference_score))
    return np.concatenate([scores, reference], axis=-1)


@dataclass(frozen=True)
class ResetConfig:
    """Sensor resetting for kidnappings (:class:`bayesprog.SensorResetting`): the robot is
    lost when the best state explains the reading e^threshold times (``threshold`` in
    nats) better than the predicted belief does; the belief is then mixed with what the
    reading alone says, ``mix`` of it."""

    threshold: float = 3.0
    mix: float = 0.5

    def __post_init__(self) -> None:
        if not self.threshold > 0:
            raise DomainError(f"ResetConfig.threshold = {self.threshold!r}: must be > 0 nats")
        if not 0.0 < self.mix <= 1.0:
            raise DomainError(f"ResetConfig.mix = {self.mix!r}: must lie in (0, 1]")


@dataclass(frozen=True)
class LocalizerConfig:
    """POMDP localization: the motion states and transition (:class:`~fingerprint_slam.
    slam.motion.MotionConfig`), sensor resetting (None: the plain POMDP of the thesis) and
    ``confident``, the entropy (nats) under which the belief is trusted (map update, loop
    closing, convergence) and ``gating``, which nodes a step matches (:class:`~fingerprint_
    slam.slam.gating.GatingConfig`).  The observation term's parameters (β, exemplars)
    belong to the place model."""

    motion: MotionConfig = field(default_factory=MotionConfig)
    reset: ResetConfig | None = None
    confident: float = 1.0
    gating: GatingConfig = field(default_factory=GatingConfig)

    def __post_init__(self) -> None:
        if not self.confident > 0:
            raise DomainError(f"LocalizerConfig.confident = {self.confident!r}: must be > 0 "
                              "nats")


class StepResult(NamedTuple):
    """One belief update: the posterior over nodes (N,), its entropy (nats), the most
    probable node's index, the place model's scores of the reading against every node
    (N,; NaN without a reading; a node the step did not match holds the gated default,
    :mod:`~fingerprint_slam.slam.gating`), the posterior over the motion states (S,),
    which the next step starts from, which nodes were matched (:class:`~fingerprint_
    slam.slam.gating.GatedMatch`; its ``nodes`` None for a full match) and P(UNMAPPED)
    (0 without that state; the node posterior then sums to one minus it, and the entropy
    counts it as one more outcome)."""

    belief: np.ndarray
    entropy: float
    best: int
    scores: np.ndarray
    state: np.ndarray
    match: GatedMatch = GatedMatch(None, False, 0.0)
    unmapped: float = 0.0


class RunResult(NamedTuple):
    """A localization run of T steps: beliefs over nodes (T, N), their entropies (T,) nats,
    argmax node indices (T,), scores (T, N), log evidence (T,), the last posterior over
    the motion states (S,) and P(UNMAPPED) (T,) (as in :class:`StepResult`)."""

    beliefs: np.ndarray
    entropy: np.ndarray
    best: np.ndarray
    scores: np.ndarray
    log_evidence: np.ndarray
    state: np.ndarray
    unmapped: np.ndarray | None = None


def motion_state_names(topomap: TopologicalMap, motion: NodeMotion) -> list[Any]:
    """The values of S: node ids for one state per node, else (node id, k) for the k-th
    motion state of a node; then :data:`UNMAPPED` when the motion has that state."""
    node = motion.map_node
    off_map = [UNMAPPED] if motion.unmapped else []
    if node.size == len(topomap):
        return [*topomap.ids, *off_map]
    ids = topomap.ids
    seen: dict[int, int] = {}
    names = []
    for s in node.tolist():
        k = seen.get(s, 0)
        seen[s] = k + 1
        names.append((ids[s], k))
    return [*names, *off_map]


def localization_program(topomap: TopologicalMap, model: PlaceModel, views: Any,
                         motion: NodeMotion, reset: ResetConfig | None = None) -> bp.Program:
    """The POMDP slice of :mod:`programs.pomdp_localization` on ``topomap``: the motion
    term T of ``motion`` (a :class:`bayesprog.TransitionKernel`, mixed with the arrival
    distribution by the reset mass R when ``reset``), the observation term
    log OS(o, s) = β s(o, node(s)) (a :class:`bayesprog.LikelihoodVector` over the place
    model's scores, which a reading is encoded into by matching it against ``views``;
    UNMAPPED's s is the model's reference score, :func:`encoded_scores`)."""
    transition = bp.TransitionKernel(
        motion, reset_to=None if reset is None else np.asarray(motion.arrival, dtype=float),
        name="T(s_prev, d, s) over the map's edges")
    observation = bp.LikelihoodVector(index=np.asarray(motion.node), scale=model.sharpness,
                                      name=f"{model.name} match")

    def encode(descriptor):
        return encoded_scores(model.scores(views, descriptor), model, motion)

    resetting = None if reset is None else bp.SensorResetting(reset.threshold, reset.mix)
    return pomdp_localization(motion_state_names(topomap, motion), transition, observation,
                              encode, resetting=resetting)


@dataclass(frozen=True, eq=False)
class Localizer:
    """POMDP localization on ``topomap`` with ``model`` (module docstring): beliefs are
    numpy vectors over the motion states (the map's nodes in order by default), passed in
    and returned (no hidden state); results give them over nodes too.  ``program`` is the
    slice program and ``filter`` the engine's compilation of it; ``index`` the key index
    of gated matching (None when the place model has no keys or gating is off: every step
    then matches every node)."""

    topomap: TopologicalMap
    model: PlaceModel
    config: LocalizerConfig = LocalizerConfig()
    motion: NodeMotion = field(init=False)
    views: Any = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "motion", node_motion(self.topomap, self.config.motion))
        object.__setattr__(self, "views", self.model.views(self.topomap))

    @cached_property
    def program(self) -> bp.Program:
        """P(SE D [R] S_prev S Fp) of :mod:`programs.pomdp_localization` on this map."""
        return localization_program(self.topomap, self.model, self.views, self.motion,
                                    self.config.reset)

    @cached_property
    def filter(self) -> bp.BayesFilter:
        """The engine's filter of :attr:`program`, from a uniform prior over the nodes."""
        return bp.BayesFilter.from_slice(self.program, prior=self.uniform())

    @cached_property
    def index(self) -> NodeIndex | None:
        """The global index over the keys of every node's views (:mod:`~fingerprint_slam.
        slam.gating`), for a place model with ``key``, ``view_keys`` and ``scores_at``."""
        gating = self.config.gating
        if not gating.gates(len(self.topomap)) or not all(
                callable(getattr(self.model, m, None))
                for m in ("key", "view_keys", "scores_at")):
            return None
        keys, owner = self.model.view_keys(self.views)
        return NodeIndex(keys, owner, len(self.topomap))

    @property
    def num_states(self) -> int:
        """Motion states of the belief (the nodes, unless ``phases`` or ``directed``)."""
        return self.motion.num_states

    def with_map(self, topomap: TopologicalMap) -> Localizer:
        """The localizer of an updated map with the same nodes, members and edges in the
        same order (after a map update): the transition's edge layout and the encoded
        exemplars are reused, the node extents and the node summaries are rebuilt."""
        if (topomap.ids != self.topomap.ids or topomap.edges != self.topomap.edges
                or any(a.members is not b.members and a.members != b.members
                       for a, b in zip(topomap.nodes, self.topomap.nodes, strict=True))):
            return Localizer(topomap, self.model, self.config)
        c = self.config.motion
        extent = node_extents(topomap, c.min_extent)[self.motion.map_node]
        extent = jnp.asarray(extent / c.phases, self.motion.extent.dtype)
        new = object.__new__(Localizer)
        for name, value in (("topomap", topomap), ("model", self.model),
                            ("config", self.config),
                            ("motion", replace(self.motion, extent=extent)),
                            ("views", self.model.refresh(self.views, topomap))):
            object.__setattr__(new, name, value)
        return new

    def uniform(self) -> np.ndarray:
        """The belief of global localization: every node equally likely (over the motion
        states, each node's share split among its states)."""
        return np.asarray(self.motion.arrival, dtype=float)

    def scores(self, descriptor: Any) -> np.ndarray:
        """(N,) the place model's s(o, n) ≤ 0 for every node n (the encoded observation)."""
        return np.asarray(self.model.scores(self.views, descriptor), dtype=float)

    def step(self, belief: np.ndarray, distance: float | None, descriptor: Any,
             index: int | None = None) -> StepResult:
        """SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s) for one step; ``distance`` None is a
        step without motion, ``descriptor`` None one without observation; ``index`` names
        the step in errors.  With a key :attr:`index` the step predicts first and matches
        the reading only against the nodes that prediction and the index gate
        (:func:`~fingerprint_slam.slam.gating.gated_match`; the others get the lowest
        matched score); ``match`` in the result says which."""
        belief = np.asarray(belief, dtype=float)
        if belief.shape != (self.num_states,):
            raise DomainError(f"belief must have {self.num_states} entries (the motion "
                              f"states), got {belief.shape}")
        n = len(self.topomap)
        distance = None if distance is None else float(distance)
        match, nodes = GatedMatch(None, False, 0.0), None
        if descriptor is None:
            scores = np.full(n, np.nan)
            state = self.filter.step(belief, distance, None, index=index)
        elif self.index is None:
            scores = self.scores(descriptor)
            state = self.filter.step(belief, distance, self._encoded(scores), encoded=True,
                                     index=index)
        else:
            # the prediction first: it says which nodes the reading must be matched against
            predicted = (belief if distance is None
                         else self.filter.step(belief, distance, None, index=index))
            nodes, matched, spread, outside = gated_match(
                self.motion.node_belief(predicted), self.model.key(descriptor), self.index,
                self.model.sharpness, self.config.gating,
                lambda at: self.model.scores_at(self.views, descriptor, at))
            scores = gated_scores(n, nodes, matched)
            state = self.filter.step(predicted, None, self._encoded(scores), encoded=True,
                                     index=index)
        node_belief = self.motion.node_belief(state)
        unmapped = float(self.motion.unmapped_belief(state))
        if nodes is not None:
            unmatched = max(0.0, float(1.0 - unmapped - node_belief[nodes].sum()))
            match = GatedMatch(nodes, spread, unmatched, outside)
        return StepResult(node_belief, float(self._entropy(node_belief, unmapped)),
                          int(np.argmax(node_belief)), scores, state, match, unmapped)

    def _encoded(self, scores: np.ndarray) -> np.ndarray:
        return encoded_scores(scores, self.model, self.motion)

    def _entropy(self, node_belief: np.ndarray, unmapped: np.ndarray | float) -> np.ndarray:
        """Entropy (nats) of the belief over the nodes and, with the state, UNMAPPED."""
        if not self.motion.unmapped:
            return np.asarray(entropy(node_belief))
        unmapped = np.asarray(unmapped, dtype=float)[..., None]
        return np.asarray(entropy(np.concatenate([node_belief, unmapped], axis=-1)))

    def run(self, distances: Sequence[float | None], descriptors: Sequence[Any],
            belief: np.ndarray | None = None) -> RunResult:
        """The filter over a drive: step t moves ``distances[t]`` metres (None: no move),
        then observes ``descriptors[t]``; from ``belief`` (default uniform).  Matching
        first (the place model's kernel, every node: this batch path is not gated, since
        gating needs each step's prediction before its match), then one compiled scan of
        the belief updates."""
        if len(distances) != len(descriptors) or not len(descriptors):
            raise DomainError(f"run needs one distance per reading, got {len(distances)} "
                              f"and {len(descriptors)}")
        scores = np.stack([self.scores(d) for d in descriptors])
        actions = [None if d is None else float(d) for d in distances]
        result = self.filter.run(actions, list(self._encoded(scores)), belief=belief,
                                 encoded=True)
        beliefs = self.motion.node_belief(result.beliefs)
        unmapped = self.motion.unmapped_belief(result.beliefs)
        return RunResult(beliefs, self._entropy(beliefs, unmapped), beliefs.argmax(axis=1),
                         scores, result.log_evidence, result.final, unmapped)
