"""Topological mapping with loop closing by the localizer (paper 001 §III.D, thesis §6.3.6).

While mapping, the POMDP runs alongside the mapper over the committed nodes and one more
state, NEW: "the robot is in the place being mapped now".  Each step is the engine's filter
over this extended state space (:func:`loop_filter`: a dense transition rebuilt for the
step, the readings' scores as a vector observation), then a decision (:func:`slam_step`):
keep mapping, stop the mapper while two hypotheses are followed (the belief has *split*),
close a loop (:func:`close_loop`: the nodes mapped since the old nodes began to gain belief
are merged into them), or follow the map until NEW wins again.  The state is an immutable
:class:`LoopState` that every step returns anew; :func:`map_with_loops` runs the steps over
a drive.  :class:`LoopConfig` states the rules.

The configuration, the events and the state are in :mod:`fingerprint_slam.slam.loop_state`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

import bayesprog as bp
from bayesprog.errors import DomainError
from bayesprog.filtering import entropy
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.localizer import LocalizerConfig
from fingerprint_slam.slam.loop_state import (
    MAPPING,
    NEW,
    SPLIT,
    TRACKING,
    LoopConfig,
    LoopEvent,
    LoopInputs,
    LoopState,
    LoopTrace,
    SlamResult,
    loop_state,
)
from fingerprint_slam.slam.mapping import (
    MappingConfig,
    join_places,
    node_from_readings,
    odometric_travel,
    odometry_edge,
    segment_push,
)
from fingerprint_slam.slam.motion import node_extents
from fingerprint_slam.slam.relax import relax_map
from fingerprint_slam.slam.topomap import TopologicalMap
from fingerprint_slam.slam.update import UpdateConfig, update_map
from programs.pomdp_localization import pomdp_localization

__all__ = [
    "LoopConfig",
    "LoopEvent",
    "LoopInputs",
    "LoopState",
    "LoopTrace",
    "SlamResult",
    "loop_filter",
    "loop_program",
    "loop_state",
    "loop_transition",
    "map_with_loops",
    "slam_step",
]

# --------------------------------------------------------------------------- the filter


def loop_transition(topomap: TopologicalMap, extent: np.ndarray, distance: float,
                    kidnap: float, loop: LoopConfig, arrival: np.ndarray,
                    consistent: np.ndarray) -> np.ndarray:
    """T over [mapped nodes, NEW] for one step of ``distance`` metres (dense, (N+1, N+1)).

    A mapped node s is left with p_s = 1 − exp(−|d| / ℓ_s) (``extent`` ℓ (N,)) to a
    neighbour in proportion to the edge's traversals, or into unmapped space (NEW) with
    weight ``frontier``; NEW is left with 1 − exp(−arrive |d|) into the mapped nodes
    weighted by ``arrival`` (N,) (0 for the recent ones, the gate elsewhere; spread over
    at least one unit of weight, so less in all when none is consistent); the kidnap mass
    κ is spread by ``consistent`` (N + 1,): a robot that maps is not carried away, and a
    look-alike place across the building gains nothing from κ."""
    n = len(topomap)
    T = np.zeros((n + 1, n + 1))
    leave = 1.0 - np.exp(-abs(distance) / extent)
    weights = np.zeros((n, n))
    a, b, count = topomap.edge_index()
    np.add.at(weights, (a, b), count)
    np.add.at(weights, (b, a), count)
    total = weights.sum(axis=1) + loop.frontier
    T[:n, :n] = leave[:, None] * weights / total[:, None]
    T[np.arange(n), np.arange(n)] += 1.0 - leave
    T[:n, n] = leave * loop.frontier / total
    arrive = 1.0 - math.exp(-loop.arrive * abs(distance))
    if arrival.any():
        T[n, :n] = arrive * arrival / max(arrival.sum(), 1.0)
    T[n, n] = 1.0 - T[n, :n].sum()
    return (1.0 - kidnap) * T + kidnap * consistent / consistent.sum()


def _consistency(state: LoopState, t: int, inputs: LoopInputs) -> np.ndarray:
    """(N,) how well each node's odometric position agrees with the robot's:
    exp(−d² / 2σ²), σ = ``gate`` + ``drift`` × the travel since the node was last seen
    (the dead-reckoning error grows with it); ones without a gate."""
    loop, topomap = inputs.loop, state.map
    n = len(topomap)
    if loop.gate is None or not n:
        return np.ones(n)
    here = float(inputs.travelled[t])
    xy = np.array([node.pose[:2] for node in topomap.nodes])
    since = np.array([here - state.last_seen[node.id] for node in topomap.nodes])
    d = np.hypot(*(xy - inputs.odometry[t, :2]).T)
    return np.exp(-0.5 * (d / (loop.gate + loop.drift * since)) ** 2)


def _views(state: LoopState, inputs: LoopInputs) -> tuple[Any, tuple[int, ...]]:
    """The map's views: exemplars re-encoded when nodes come or go, the node summaries at
    every step (tracking updates them)."""
    model, topomap = inputs.model, state.map
    if state.views is None or state.views_ids != topomap.ids:
        return model.views(topomap), topomap.ids
    return model.refresh(state.views, topomap), state.views_ids


def reference_score(inputs: LoopInputs) -> float:
    """The score NEW's observation function is made of (:class:`LoopConfig`)."""
    score = inputs.loop.reference_score
    return float(inputs.model.reference_score if score is None else score)


def loop_program(topomap: TopologicalMap, transition: np.ndarray) -> bp.Program:
    """The slice of :mod:`programs.pomdp_localization` over [the map's node ids, "NEW"] with
    the step's dense ``transition`` (N + 1, N + 1) and an observation that arrives as its
    vector of log-likelihoods (one per state)."""
    return pomdp_localization([*topomap.ids, NEW],
                              bp.TransitionKernel(bp.DenseTransition.from_array(transition,
                                                                                 host=True),
                                                  name="T over [nodes, NEW]"),
                              bp.LikelihoodVector(name="log OS of the step"))


def loop_filter(state: LoopState, t: int, distance: float, inputs: LoopInputs,
                trace: list | None = None) -> LoopState:
    """The filter step over [mapped nodes, NEW] at reading ``t`` after ``distance`` metres:
    the engine's :class:`bayesprog.BayesFilter` of :func:`loop_program` (the dense
    :func:`loop_transition` of the step, the reading's log-likelihoods as a vector
    observation), NEW's the constant
    β · reference_score, a recent node's the same, an old node's β s(o, n) + log of its
    odometric consistency."""
    topomap, loop, beta = state.map, inputs.loop, inputs.model.sharpness
    n = len(topomap)
    here = float(inputs.travelled[t])
    recent = np.array([here - state.last_seen[node.id] < loop.recent
                       for node in topomap.nodes], dtype=bool)
    candidates = (~recent).astype(float)
    consistent = _consistency(state, t, inputs)
    extent = node_extents(topomap, inputs.localizer.motion.min_extent)
    T = loop_transition(topomap, extent, distance, inputs.localizer.motion.kidnap, loop,
                        candidates * consistent, np.append(consistent, 1.0))
    log_ref = beta * reference_score(inputs)
    loglik = np.full(n + 1, log_ref)
    views, ids = state.views, state.views_ids
    if n:
        views, ids = _views(state, inputs)
        scores = inputs.model.scores(views, inputs.descriptors[t])
        # the dead-reckoned position is an observation too: an old node far from it
        # is unlikely whatever its reading looks like
        seen = beta * scores + np.log(np.maximum(consistent, 1e-300))
        loglik[:n] = np.where(recent, log_ref, seen)
    engine = bp.BayesFilter.from_slice(loop_program(topomap, T))
    belief = engine.step(state.belief, 0, loglik, encoded=True, index=t)
    if trace is not None:
        trace.append(LoopTrace(topomap, distance, recent, np.append(consistent, 1.0), loglik,
                               T, state.belief, belief))
    return state._replace(belief=belief, candidates=candidates, views=views, views_ids=ids)


# --------------------------------------------------------------------------- the mapper


def _seen_at(steps: Sequence[int], inputs: LoopInputs) -> tuple[float, np.ndarray]:
    """A place as the robot saw it over the readings ``steps``: their mean travel (metres)
    and mean odometric position (x, y metres, the drive's frame)."""
    run = np.asarray(steps, dtype=np.int64)
    return float(inputs.travelled[run].mean()), inputs.odometry[run, :2].mean(axis=0)


def _last_visit(state: LoopState, node_id: int, before: int) -> list[int]:
    """The latest run of consecutive readings before reading ``before`` owned by node
    ``node_id`` (empty if none): where the robot last was in that place.  An edge measured
    from there is a local odometric move; the node's own pose may be a loop of drift
    away."""
    last = before - 1
    while last >= 0 and state.owner.get(last) != node_id:
        last -= 1
    first = last
    while first > 0 and state.owner.get(first - 1) == node_id:
        first -= 1
    return list(range(first, last + 1)) if last >= 0 else []


def _traversed_edge(topomap: TopologicalMap, a: int, seen_a: Sequence[int], b: int,
                    seen_b: Sequence[int], inputs: LoopInputs) -> TopologicalMap:
    """The map with the move from node ``a``, seen over readings ``seen_a``, to node ``b``,
    seen over ``seen_b``: an odometry edge measured between those readings (from the node
    poses where either is empty)."""
    if not (seen_a and seen_b):
        return topomap.add_edge(odometry_edge(topomap.node(a), topomap.node(b), 0.0))
    (travel_a, xy_a), (travel_b, xy_b) = _seen_at(seen_a, inputs), _seen_at(seen_b, inputs)
    return topomap.add_edge(odometry_edge(topomap.node(a), topomap.node(b),
                                          abs(travel_b - travel_a), xy_b - xy_a))


def commit(state: LoopState, inputs: LoopInputs) -> LoopState:
    """Make the open place a node joined to the previous one."""
    idx = list(state.open)
    topomap = state.map
    node_id = topomap.next_id
    node, _ = node_from_readings(
        node_id, [inputs.descriptors[i] for i in idx], inputs.odometry[idx], inputs.model,
        None if inputs.true_poses is None else inputs.true_poses[idx],
        None if inputs.labels is None else [inputs.labels[i] for i in idx])
    topomap = topomap.add_node(node)
    if state.previous is not None and state.previous in topomap:
        topomap = _traversed_edge(topomap, state.previous,
                                  _last_visit(state, state.previous, min(idx)), node_id, idx,
                                  inputs)
    # the robot is in the next place, still NEW: the committed node starts with no mass,
    # and is recent (not a loop candidate)
    belief = np.concatenate([state.belief[:-1], [0.0], state.belief[-1:]])
    return state._replace(
        map=topomap,
        last_seen={**state.last_seen, node_id: float(inputs.travelled[idx[-1]])},
        owner={**state.owner, **dict.fromkeys(idx, node_id)}, belief=belief,
        candidates=np.append(state.candidates, 0.0), previous=node_id, open=())


def push_mapper(state: LoopState, t: int, inputs: LoopInputs) -> LoopState:
    """The mapper's turn: ``t`` joins the open place or opens the next one (with the
    readings the segmenter held back while confirming the change)."""
    segmenter, opened = segment_push(state.segmenter, inputs.descriptors[t], inputs.model,
                                     inputs.mapping, inputs.odometry[t, :2])
    state = state._replace(segmenter=segmenter)
    if opened:
        cut = len(state.open) - (opened - 1)
        carried = state.open[cut:]
        state = state._replace(open=state.open[:cut])
        if state.open:
            state = commit(state, inputs)
        state = state._replace(open=carried)
    return state._replace(open=(*state.open, t))


# --------------------------------------------------------------------------- decisions


def _old_mass(state: LoopState) -> float:
    return float(state.belief[:-1] @ state.candidates) if len(state.map) else 0.0


def _old_peak(state: LoopState) -> int:
    return int(np.argmax(state.belief[:-1] * state.candidates))


def _concentrated(state: LoopState, peak: int) -> float:
    """The share of the old nodes' belief held by ``peak`` and its neighbours."""
    near = [state.map.index(n) for n in (peak, *state.map.neighbours(peak))]
    return float(state.belief[near].sum()) / max(_old_mass(state), 1e-300)


def _within_hops(topomap: TopologicalMap, node: int, hops: int) -> set[int]:
    """The node ids at most ``hops`` edges from ``node`` (itself included)."""
    reached, frontier = {node}, {node}
    for _ in range(hops):
        frontier = {m for k in frontier for m in topomap.neighbours(k)} - reached
        reached |= frontier
    return reached


def _matching_update(node, descriptor, inputs: LoopInputs):
    return inputs.model.update(node, descriptor) or node


def _merge_new_nodes(state: LoopState, into: int, start: int, inputs: LoopInputs):
    """Merge the nodes committed since ``start`` into the old nodes the belief tracked their
    readings to (``into`` when none): returns the state and the (new id, old id) pairs."""
    committed_after: dict[int, list[int]] = {}
    for i, o in state.owner.items():
        committed_after.setdefault(o, []).append(i)
    new_ids = [nid for nid, steps in committed_after.items()
               if min(steps) >= start and nid != into]
    merged = []
    for nid in new_ids:
        votes = [state.tracked[i] for i in committed_after[nid]
                 if state.tracked.get(i) is not None and state.tracked[i] not in new_ids]
        merged.append((nid, max(dict.fromkeys(votes), key=votes.count) if votes else into))
    topomap, belief, candidates = state.map, state.belief, state.candidates
    owner, previous = dict(state.owner), state.previous
    for nid, target in merged:
        mass = belief[topomap.index(nid)]
        node = topomap.node(target)
        for descriptor in topomap.node(nid).members:
            node = _matching_update(node, descriptor, inputs)
        belief = np.delete(belief, topomap.index(nid))
        candidates = np.delete(candidates, topomap.index(nid))
        topomap = topomap.merge(target, nid, node)
        belief[topomap.index(target)] += mass
        for i in committed_after[nid]:
            owner[i] = target
        if previous == nid:
            previous = target
    state = state._replace(map=topomap, belief=belief, candidates=candidates, owner=owner,
                           previous=previous)
    return state, tuple(merged)


def close_loop(state: LoopState, t: int, inputs: LoopInputs) -> LoopState:
    """The old hypothesis won: merge what was mapped since the belief began to move to the
    old nodes, and follow the map from the old node the robot is in."""
    state = state._replace(pending=(*state.pending, t))
    into = state.map.nodes[_old_peak(state)].id
    start = min(state.rise, t)
    state, merged = _merge_new_nodes(state, into, start, inputs)
    # readings from before the loop began (the open place's, and those held while the
    # belief was split, if the old nodes' mass fell back and rose again) are a place of
    # their own
    held = sorted({*state.open, *state.pending})
    before = [i for i in held if i < start]
    after = [i for i in held if i >= start]
    if before:
        state = commit(state._replace(open=tuple(before)), inputs)
    state = state._replace(open=(), pending=())
    topomap, owner, first = state.map, dict(state.owner), into
    for i in after:
        target = state.tracked.get(i)
        target = target if target is not None and target in topomap else into
        first = target if i == after[0] else first
        topomap = topomap.replace_node(
            _matching_update(topomap.node(target), inputs.descriptors[i], inputs))
        owner[i] = target
    if state.previous is not None and state.previous in topomap and state.previous != first:
        # the edge that closes the loop joins the last new place to the first old one,
        # measured to where the robot finds the old one now (the readings tracked to it
        # from its entry; the old node's own pose and medoid were passed a loop ago)
        entered = list(itertools.takewhile(lambda i: owner[i] == first, after)) or [t]
        topomap = _traversed_edge(topomap, state.previous,
                                  _last_visit(state, state.previous, t + 1), first, entered,
                                  inputs)
    belief = state.belief.copy()
    belief[topomap.index(into)] += belief[-1]
    belief[-1] = 0.0
    belief /= belief.sum()
    return state._replace(map=topomap, owner=owner, belief=belief, previous=into,
                          events=(*state.events, LoopEvent(t, start, merged, into)),
                          mode=TRACKING, old_streak=0, new_streak=0)


def _tracking(state: LoopState, t: int, peak: int | None, inputs: LoopInputs) -> LoopState:
    """In a mapped place: update the map there, or go back to mapping when NEW wins."""
    loop = inputs.loop
    if state.new_streak >= loop.confirm:
        # back into unmapped space: a new place follows the node last tracked
        previous = state.tracked.get(t - loop.confirm) or state.previous
        state = state._replace(mode=MAPPING, previous=previous,
                               segmenter=state.segmenter.restarted())
        return push_mapper(state, t, inputs)
    old_belief = state.belief[:-1] / max(state.belief[:-1].sum(), 1e-300)
    topomap = update_map(state.map, old_belief, inputs.descriptors[t], inputs.model,
                         inputs.update)[0]
    return state._replace(map=topomap, owner={**state.owner, t: peak})


def _split(state: LoopState, t: int, peak: int | None, inputs: LoopInputs) -> LoopState:
    """The mapper is off and both hypotheses are followed: close, or give the old one up."""
    loop = inputs.loop
    state = state._replace(pending=(*state.pending, t))
    if peak != state.old_path[-1]:
        # the old peak moved: a few edges along the map it moves with the robot (look-
        # alike nodes of one corridor make it skip one), else it restarts
        near = _within_hops(state.map, state.old_path[-1], loop.hops)
        state = state._replace(old_path=(*state.old_path, peak) if peak in near else (peak,))
    if (state.old_streak >= loop.confirm and len(state.old_path) > loop.moves
            and _concentrated(state, peak) >= loop.concentration):
        return close_loop(state._replace(pending=state.pending[:-1]), t, inputs)
    travelled = float(inputs.travelled[t] - inputs.travelled[state.split_at])
    if state.new_streak >= loop.confirm or travelled > loop.patience:
        # an alias (or a hypothesis that never moved): the mapper catches up
        buffered = state.pending
        state = state._replace(mode=MAPPING, pending=())
        for i in buffered:
            state = push_mapper(state, i, inputs)
    return state


def slam_step(state: LoopState, t: int, distance: float, inputs: LoopInputs,
              trace: list | None = None) -> LoopState:
    """One step of mapping with loop closing at reading ``t`` (module docstring)."""
    state = loop_filter(state, t, distance, inputs, trace)
    old, new = _old_mass(state), float(state.belief[-1])
    peak = state.map.nodes[_old_peak(state)].id if len(state.map) else None
    loop = inputs.loop
    state = state._replace(
        tracked={**state.tracked, t: peak},
        old_streak=state.old_streak + 1 if old >= loop.resolve else 0,
        new_streak=state.new_streak + 1 if new >= loop.resolve else 0,
        # the old nodes hold (almost) nothing: no loop under way
        rise=t + 1 if old < 0.5 * loop.split else state.rise)
    if state.mode == TRACKING:
        return _tracking(state, t, peak, inputs)
    if state.mode == MAPPING:
        if peak is not None and old >= loop.split:
            # the belief moved (in part) to the old nodes: the mapper is off, both
            # hypotheses are followed
            return state._replace(mode=SPLIT, split_at=t, old_path=(peak,),
                                  pending=(*state.pending, t))
        return push_mapper(state, t, inputs)
    return _split(state, t, peak, inputs)


def map_with_loops(
    descriptors: Sequence[Any],
    odometry: np.ndarray,
    model: PlaceModel,
    mapping: MappingConfig | None = None,
    localizer: LocalizerConfig | None = None,
    loop: LoopConfig | None = None,
    update: UpdateConfig | None = None,
    *,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
    name: str = "map",
    progress=None,
    snapshots: Sequence[int] = (),
    trace: bool = False,
) -> SlamResult:
    """Topological SLAM over a drive: automatic mapping (§6.3.1.2) with the POMDP running
    alongside, which closes loops (see :class:`LoopConfig`) and updates revisited nodes.

    ``descriptors[t]`` (the place model's) was taken at odometric pose ``odometry[t]``
    (x, y metres, θ radians), sampled every Δd; ground truth (``true_poses``, ``labels``)
    is only carried into the nodes for evaluation; ``snapshots`` lists steps after which
    the map is kept (committed nodes only); ``trace`` keeps every loop-filter step.
    """
    descriptors = tuple(descriptors)
    odometry = np.asarray(odometry, dtype=float)
    if not descriptors or odometry.shape != (len(descriptors), 3):
        raise DomainError(f"map_with_loops needs (T, 3) odometric poses for T > 0 "
                          f"readings, got {len(descriptors)} and {odometry.shape}")
    mapping = mapping or MappingConfig()
    loop = loop or LoopConfig()
    inputs = LoopInputs(descriptors, odometry, odometric_travel(odometry),
                        None if true_poses is None else np.asarray(true_poses, dtype=float),
                        None if labels is None else tuple(labels), model, mapping,
                        localizer or LocalizerConfig(), loop, update or UpdateConfig())
    state = loop_state(name, mapping, model)
    steps = len(descriptors)
    mode, new_mass, ent = np.zeros(steps, np.int8), np.zeros(steps), np.zeros(steps)
    keep, kept, traced = {int(k) for k in snapshots}, [], [] if trace else None
    for t in range(steps):
        distance = float(inputs.travelled[t] - inputs.travelled[t - 1]) if t else 0.0
        state = slam_step(state, t, distance, inputs, traced)
        mode[t], new_mass[t] = state.mode, state.belief[-1]
        ent[t] = float(entropy(state.belief))
        if t in keep:
            kept.append((t, state.map))
        if progress is not None:
            progress.update(1)
    state = state._replace(open=(*state.open, *state.pending))
    if state.open:
        state = commit(state, inputs)
    assignment = np.array([state.owner[t] for t in range(steps)], dtype=np.int64)
    topomap = state.map
    relax = loop.relax != "off"
    if loop.join is not None:
        topomap = join_places(topomap, assignment, odometry, loop.join, loop.drift, relax,
                              "resistance" if loop.relax == "resistance" else "travel")
    elif relax:
        topomap = relax_map(topomap)
    return SlamResult(topomap, assignment, state.events, mode, new_mass, ent, tuple(kept),
                      tuple(traced or ()))
