"""The configuration, events, results and immutable state of mapping with loop closing
(:mod:`fingerprint_slam.slam.loops` holds the steps that move from one state to the next).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.localizer import LocalizerConfig
from fingerprint_slam.slam.mapping import MappingConfig, Segmenter
from fingerprint_slam.slam.topomap import TopologicalMap
from fingerprint_slam.slam.update import UpdateConfig

__all__ = [
    "MAPPING",
    "NEW",
    "SPLIT",
    "TRACKING",
    "LoopConfig",
    "LoopEvent",
    "LoopInputs",
    "LoopState",
    "LoopTrace",
    "SlamResult",
    "loop_state",
]

#: the modes of a step: mapping, the belief split (mapper off), in a mapped place
MAPPING, SPLIT, TRACKING = 0, 1, 2
#: the state of the place being mapped now
NEW = "NEW"


#: LoopConfig.relax's choices: raw positions, relaxed positions, and relaxed positions with
#: joins trusted by the effective resistance
RELAX = ("off", "positions", "resistance")


@dataclass(frozen=True)
class LoopConfig:
    """Mapping with loop closing by the localizer (paper 001 §III.D, thesis §6.3.6).

    While mapping, the belief is over the committed nodes and one more state, NEW: "the
    robot is in the place being mapped now".  NEW's observation function is the constant
    exp(β · reference_score), the match a place has with its own view (a revisited old node
    must match better than that to win; None: the place model's own ``reference_score``,
    for fingerprints −log(1 + 1.5), a GA* of 1.5; the mission calibrates it on its
    exploration, :mod:`fingerprint_slam.slam.loop_calibration`); the last committed nodes
    within ``recent`` metres of travel share NEW's
    likelihood (they are the new chain, not loop candidates).  A mapped node is left into
    unmapped space with weight ``frontier`` against one traversal of each of its edges; a
    robot in unmapped space arrives in a mapped place at ``arrive`` per metre, in one whose
    odometric position agrees with the robot's dead-reckoned one: weighted by
    exp(−d² / 2σ²), σ = ``gate`` + ``drift`` × the metres travelled since the node was last
    seen (``gate`` None: uniformly, a loop may close anywhere, as in paper 001).  The same
    weight multiplies an old node's likelihood (the dead-reckoned position is an
    observation too) and spreads the kidnap mass κ.  The gate is ours: two parallel
    corridors far apart in odometry may look alike, while the dead-reckoning error stays
    small.

    The belief *splits* when the old nodes gain at least ``split`` of it: the mapper is
    turned off and both hypotheses, NEW and the old nodes, are followed.  The old one wins
    when the old nodes hold ``resolve`` of the mass for ``confirm`` steps and its peak has
    moved ``moves`` times in a row, each time to a node at most ``hops`` edges from the
    last (two peaks that move together: one similar view is not a loop), and the peak
    with its neighbours holds ``concentration`` of the old nodes' belief (one place, not
    several look-alikes): the loop is closed, the nodes created since the old nodes began
    to gain belief are merged into the old nodes the belief tracked them to, the old nodes
    are updated with the revisit's readings, and the robot follows the map until NEW wins
    again.  NEW wins the same way, or the split lasts ``patience`` metres without the old
    peak moving: an alias, the mapper resumes on the buffered readings.

    At the end, nodes whose readings come within ``join`` metres of each other in the
    odometric frame, no further apart in travel than ``drift`` trusts the dead reckoning
    to ``join`` metres, or follow each other, are joined by an edge
    (:func:`~fingerprint_slam.slam.mapping.join_places`; None: not).  ``relax``: "off"
    keeps the raw odometric node positions; "positions" relaxes them over the map's
    measured edges and joins, which the closed loops tie together
    (:mod:`~fingerprint_slam.slam.relax`); "resistance" relaxes them first and trusts a
    join by the effective resistance between the two nodes rather than by the travel
    between their readings, measuring it between the relaxed positions (``join_places``'
    ``relax`` and ``trust``).
    """

    reference_score: float | None = None
    recent: float = 2.0
    frontier: float = 1.0
    arrive: float = 0.02
    split: float = 0.15
    resolve: float = 0.9
    confirm: int = 3
    patience: float = 6.0
    moves: int = 1
    hops: int = 3
    concentration: float = 0.9
    gate: float | None = 1.5
    drift: float = 0.03
    join: float | None = 0.75
    relax: str = "off"

    def __post_init__(self) -> None:
        if self.relax not in RELAX:
            raise DomainError(f"LoopConfig.relax = {self.relax!r}: must be one of "
                              f"{', '.join(map(repr, RELAX))}")
        if self.join is not None and not self.join >= 0:
            raise DomainError(f"LoopConfig.join = {self.join!r}: must be >= 0 metres or None")
        if self.reference_score is not None and not self.reference_score <= 0:
            raise DomainError("LoopConfig.reference_score must be <= 0 (a log match) or None")
        if not 0 < self.split < self.resolve < 1:
            raise DomainError("LoopConfig needs 0 < split < resolve < 1")
        if not 0 <= self.concentration <= 1:
            raise DomainError("LoopConfig.concentration must lie in [0, 1]")
        if self.gate is not None and not (self.gate > 0 and self.drift >= 0):
            raise DomainError("LoopConfig: gate must be > 0 metres (or None), drift >= 0")
        if self.hops < 1:
            raise DomainError("LoopConfig.hops must be at least 1")
        if self.confirm < 1 or self.moves < 0 or min(self.recent, self.frontier, self.arrive,
                                                       self.patience) < 0:
            raise DomainError("LoopConfig: confirm >= 1 and recent, frontier, arrive, "
                              "patience >= 0")


@dataclass(frozen=True)
class LoopEvent:
    """A closed loop: at ``step``; the old nodes had been gaining belief since ``start``,
    and the nodes mapped since were merged: ``merged`` lists (new id, old id) pairs; the
    robot was found in old node ``into``."""

    step: int
    start: int
    merged: tuple[tuple[int, int], ...]
    into: int


class LoopTrace(NamedTuple):
    """One step of the loop filter, for checks: the map and the distance (metres) of the
    step, the recent nodes (N,), the odometric consistency of the mapped nodes and NEW
    (N + 1,), the observation's log-likelihoods (N + 1,), the transition (N + 1, N + 1),
    and the belief before and after."""

    topomap: TopologicalMap
    distance: float
    recent: np.ndarray
    consistent: np.ndarray
    log_likelihood: np.ndarray
    transition: np.ndarray
    prior: np.ndarray
    posterior: np.ndarray


class SlamResult(NamedTuple):
    """Mapping with loop closing over a drive of T readings.

    ``topomap``: the final map; ``assignment`` (T,): the node id each reading ended in;
    ``events``: the closed loops; ``mode`` (T,): 0 mapping, 1 split (mapper off), 2 in a
    mapped place; ``new_mass`` (T,): the belief of NEW; ``entropy`` (T,) nats;
    ``snapshots``: (step, map after that step) for the steps asked for (the map as it
    grows); ``trace``: the loop filter's steps when asked for (:class:`LoopTrace`).
    """

    topomap: TopologicalMap
    assignment: np.ndarray
    events: tuple[LoopEvent, ...]
    mode: np.ndarray
    new_mass: np.ndarray
    entropy: np.ndarray
    snapshots: tuple[tuple[int, TopologicalMap], ...] = ()
    trace: tuple[LoopTrace, ...] = ()


class LoopInputs(NamedTuple):
    """What every step reads and none changes: the drive (descriptors, odometric poses
    (T, 3), travel (T,) metres, ground truth for the nodes' evaluation fields) and the
    configurations."""

    descriptors: tuple
    odometry: np.ndarray
    travelled: np.ndarray
    true_poses: np.ndarray | None
    labels: tuple | None
    model: PlaceModel
    mapping: MappingConfig
    localizer: LocalizerConfig
    loop: LoopConfig
    update: UpdateConfig


class LoopState(NamedTuple):
    """The state of mapping with loop closing after a step (immutable; dicts are copied
    when they change).

    ``open``: readings of the place being mapped; ``previous``: the committed node the open
    place follows; ``last_seen``: travel (metres) at each node's last reading; ``belief``
    over [mapped nodes..., NEW]; ``mode``; ``split_at``: the step the belief split;
    ``old_path``: old nodes the old peak moved through since; ``pending``: readings taken
    while the mapper is off; ``rise``: first step of the current rise of the old nodes'
    mass; the streaks of steps a hypothesis held ``resolve``; ``owner``: reading → node id;
    ``tracked``: reading → most probable old node; ``candidates``: 1 for the mapped nodes
    that may close a loop; ``views`` of the map's nodes for ``views_ids``."""

    map: TopologicalMap
    segmenter: Segmenter
    open: tuple[int, ...]
    previous: int | None
    last_seen: dict
    belief: np.ndarray
    mode: int
    split_at: int
    old_path: tuple[int, ...]
    pending: tuple[int, ...]
    rise: int
    old_streak: int
    new_streak: int
    owner: dict
    tracked: dict
    events: tuple[LoopEvent, ...]
    candidates: np.ndarray
    views: Any
    views_ids: tuple[int, ...]


def loop_state(name: str, mapping: MappingConfig, model: PlaceModel) -> LoopState:
    """The state before the first reading: an empty map, the belief all on NEW."""
    topomap = TopologicalMap((), (), name, {"theta": mapping.theta, "delta_d": mapping.delta_d,
                                            "place_model": model.name})
    return LoopState(topomap, Segmenter(), (), None, {}, np.ones(1), MAPPING, -1, (), (),
                     0, 0, 0, {}, {}, (), np.zeros(0), None, ())
