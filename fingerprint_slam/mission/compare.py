"""POMDP localization against the stability mode and route consistency (papers 003, 004).

The same drives (split at their kidnappings) are localized by the POMDP with the place
model, by the POMDP on the map's long-term-memory features (the stability mode of paper
004, for place models that keep feature stability) and by route consistency (paper 003),
under the test conditions of paper 004 (noise: 2° bearing jitter and 3 spurious features;
occlusion: a random sector of the circle hidden), and scored at the places the route
localizer detects: success strict (the nearest mapped node) and lenient
(:func:`~fingerprint_slam.mission.evaluation.truth_sets`), AEL against the strict truth.
Route consistency runs with its hyperparameters fitted on a validation drive (paper 003,
§4.2) when one is given, and its AEL is reported for the orders 1, 2, 3 (W'_1, W'_12, W'_123).
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace

import jax
import numpy as np
from tqdm.auto import tqdm

import bayesprog as bp
from bayesprog.errors import DomainError
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.mission.evaluation import truth_nodes, truth_sets
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.sim.drive import Drive
from fingerprint_slam.slam.localizer import Localizer, LocalizerConfig
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.route import (
    RouteConfig,
    ael,
    route_evidence,
    route_from_evidence,
    shortfalls,
)
from fingerprint_slam.slam.route_fit import RouteFitConfig, ael_by_order, fit_route
from fingerprint_slam.slam.topomap import TopologicalMap
from fingerprint_slam.threads import worker_threads

__all__ = ["CONDITIONS", "compare_localizers", "fit_route_on", "perturb"]

def perturb(fp: Fingerprint, rng: np.random.Generator, noise: bool, occlusion: float
            ) -> Fingerprint:
    """A harder view of a place, after the test conditions of paper 004 (Tables 1–2).

    ``noise``: bearings jittered by 2° and 3 spurious features (``v`` or a random hue,
    certainty 0.6–0.9) added at random bearings; ``occlusion``: the fraction of the circle
    (0.25, 0.5) hidden behind a random obstacle, whose features are removed.
    """
    features = list(fp.features)
    if occlusion > 0:
        centre = rng.uniform(-math.pi, math.pi)
        half = math.pi * occlusion
        kept = [f for f in features if abs(wrap_angle(f.angle - centre)) > half]
        features = kept or features[:1]
    if noise:
        features = [Feature(f.symbol, f.angle + rng.normal(0.0, math.radians(2.0)),
                            f.uncertainty, f.sensor) for f in features]
        for _ in range(3):
            symbol = str(rng.choice(["v", "A", "E", "I", "M"]))
            features.append(Feature(symbol, rng.uniform(-math.pi, math.pi),
                                    rng.uniform(0.6, 0.9), "camera"))
    return Fingerprint(tuple(sorted(features, key=lambda f: f.angle)))


#: the route orders reported (W'_1, W'_12, W'_123), by the names report.json gives them
ORDERS = {"first": 1, "second": 2, "third": 3}

#: (name, noise, occluded fraction of the circle) of paper 004's test conditions
CONDITIONS = (("original", False, 0.0), ("noise", True, 0.0),
              ("noise + 25% occlusion", True, 0.25), ("noise + 50% occlusion", True, 0.5))


def fit_route_on(topomap: TopologicalMap, validation: Sequence[Drive], model: PlaceModel,
                 mapping: MappingConfig, member_xy: np.ndarray, member_node: np.ndarray,
                 route: RouteConfig, grid: RouteFitConfig) -> dict:
    """Route consistency's hyperparameters fitted on the validation drives (strict truth
    at the observed places); returns ``{"config", "ael", "edges"}`` (``config`` ``route``
    itself when the grid is disabled or no drive has two observed places) and
    ``"misses"`` (validation edges where the real node is not the unique heaviest)."""
    evidence, truths = [], []
    for part in validation:
        try:
            ev = route_evidence(topomap, part.descriptors, part.odometry, model, mapping,
                                route.reach)
        except DomainError:
            continue
        at = np.array([n.middle for n in ev.nodes])
        evidence.append(ev)
        truths.append(truth_nodes(topomap, member_xy, member_node, part.true_poses[at, :2]))
    if not grid.enabled or not evidence:
        return {"config": route, "ael": None, "edges": 0, "misses": None}
    fit = fit_route(evidence, truths, route, grid)
    return {"config": fit.config, "ael": fit.ael, "edges": fit.edges, "misses": fit.misses}


def _diagnose(counts: dict, evidence, truth: np.ndarray, route: RouteConfig) -> np.ndarray:
    """Count where the route model cannot follow the truth: observed edges whose true end
    nodes are more than ``route.reach`` map edges apart (the drive's segmentation does not
    match the map's nodes), true routes u → v → w that the encoders' turn rejects, the
    edges where the true route of the last k = 1, 2, 3 edges is not a route of the model
    (one of those two breaks inside it: its weight is 0), and the observed places whose
    true node the place model ranks first.  Returns (P − 1,) booleans: the edges whose true
    route of the last 3 edges is a route of the model."""
    adjacent = evidence.moves[0]
    counts["places"] += len(truth)
    counts["place_model_first"] += int((evidence.match.argmax(axis=1) == truth).sum())
    counts["edges"] += len(truth) - 1
    move_ok = adjacent[truth[:-1], truth[1:]]
    counts["true_move_not_in_map"] += int((~move_ok).sum())
    turn_ok = np.ones(max(len(truth) - 2, 0), dtype=bool)
    for i in range(len(truth) - 2):
        u, v, w = truth[i:i + 3]
        if move_ok[i] and move_ok[i + 1]:
            counts["turns"] += 1
            turn_ok[i] = bool(evidence.compatible(i, route)[u, v, w])
            counts["true_turn_rejected"] += int(not turn_ok[i])
    whole = {}
    for name, k in ORDERS.items():
        whole[k] = np.array([move_ok[max(0, i - k + 1):i + 1].all()
                             and turn_ok[max(0, i - k + 1):i].all()
                             for i in range(len(move_ok))], dtype=bool)
        counts["true_route_broken"][name] += int((~whole[k]).sum())
    return whole[3]


def _condition_scores(topomap: TopologicalMap, parts: Sequence[Drive],
                      descriptors: Sequence[Sequence], model: PlaceModel,
                      localizer: LocalizerConfig, mapping: MappingConfig,
                      member_xy: np.ndarray, member_node: np.ndarray,
                      route: RouteConfig) -> dict:
    """The scores of every method over the drives ``parts`` seen as ``descriptors`` (one
    sequence per part: one test condition); a module-level function so that a worker
    process can run it."""
    methods = {"pomdp": Localizer(topomap, model, localizer)}
    long_term = getattr(model, "long_term", None)
    if long_term is not None:
        methods["stability"] = Localizer(long_term(topomap), model, localizer)
    scores = {m: {"correct": 0, "correct_lenient": 0, "total": 0, "ael": 0.0}
              for m in (*methods, "route")}
    # AEL per order: W', W without the continuity (α = 1), and W' over the edges whose true
    # route of the last 3 edges is a route of the model ("whole") or is not ("broken")
    ael_sums = {name: dict.fromkeys(ORDERS, 0.0)
                for name in ("continuity", "no_continuity", "whole", "broken")}
    correct_by_order = dict.fromkeys(ORDERS, 0)
    # edges whose real weight falls short of another state's (AEL's terms > 0): AEL is
    # their count times their mean shortfall, and the two can move apart with the order
    errors_by_order = dict.fromkeys(ORDERS, 0)
    diagnosis = {"edges": 0, "true_move_not_in_map": 0, "true_turn_rejected": 0,
                 "turns": 0, "places": 0, "place_model_first": 0,
                 "true_route_broken": dict.fromkeys(ORDERS, 0)}
    for part, seen in zip(parts, descriptors, strict=True):
        try:
            evidence = route_evidence(topomap, seen, part.odometry, model, mapping,
                                      route.reach)
        except DomainError:
            continue
        at_all = np.array([p.middle for p in evidence.nodes])
        truth_all = truth_nodes(topomap, member_xy, member_node, part.true_poses[at_all, :2])
        at, truth = at_all[1:], truth_all[1:]
        right = truth_sets(topomap, member_xy, member_node, part.true_poses[at, :2])
        # one localization per order (the configured one among them)
        runs = {k: route_from_evidence(evidence, replace(route, order=k))
                for k in {*ORDERS.values(), route.order}}
        result = runs[route.order]
        whole = _diagnose(diagnosis, evidence, truth_all, route)
        no_continuity = ael_by_order(evidence, truth_all, replace(route, alpha=1.0),
                                     tuple(ORDERS.values()))
        for name, k in ORDERS.items():
            ends = runs[k].end_weights
            correct_by_order[name] += int((runs[k].estimate == truth).sum())
            terms = shortfalls(ends, truth)
            ael_sums["continuity"][name] += float(terms.sum())
            errors_by_order[name] += int((terms > 0).sum())
            ael_sums["no_continuity"][name] += no_continuity[k]
            for part_name, where in (("whole", whole), ("broken", ~whole)):
                if where.any():
                    ael_sums[part_name][name] += ael(ends[where], truth[where])
        results = {"route": (result.estimate, result.end_weights)}
        for method, loc in methods.items():
            run = loc.run(part.steps, seen)
            results[method] = (run.best[at], run.beliefs[at])
        for method, (estimate, weights) in results.items():
            estimate = np.asarray(estimate)
            scores[method]["correct"] += int((estimate == truth).sum())
            scores[method]["correct_lenient"] += int(right[np.arange(len(at)), estimate].sum())
            scores[method]["total"] += len(truth)
            scores[method]["ael"] += ael(weights, truth)
    for method in scores.values():
        method["success"] = method["correct"] / max(1, method["total"])
        method["success_lenient"] = method["correct_lenient"] / max(1, method["total"])
    scores["route"]["ael_by_order"] = ael_sums["continuity"]
    scores["route"]["success_by_order"] = {name: correct / max(1, scores["route"]["total"])
                                           for name, correct in correct_by_order.items()}
    scores["route"]["ael_by_order_no_continuity"] = ael_sums["no_continuity"]
    scores["route"]["errors_by_order"] = errors_by_order
    diagnosis["ael_by_order_true_route_whole"] = ael_sums["whole"]
    diagnosis["ael_by_order_true_route_broken"] = ael_sums["broken"]
    scores["route"]["diagnosis"] = diagnosis
    return scores


def compare_localizers(topomap: TopologicalMap, parts: Sequence[Drive], model: PlaceModel,
                       localizer: LocalizerConfig, mapping: MappingConfig,
                       member_xy: np.ndarray, member_node: np.ndarray,
                       rng: np.random.Generator, progress: bool = False,
                       route: RouteConfig | None = None,
                       validation: Sequence[Drive] = (),
                       fit: RouteFitConfig | None = None, workers: int = 1) -> dict:
    """POMDP, the stability mode and the route-consistency localizer on the same drives
    under the conditions of paper 004 (fingerprint descriptors; other descriptors are
    compared in the original condition only): success (strict, and ``success_lenient``) and
    AEL at the observed places of each drive (where the route localizer gives its
    estimates), for each condition; the route's entry also holds ``ael_by_order`` and
    ``success_by_order`` (strict; orders 1, 2, 3) and, under ``"fit"``, the hyperparameters
    fitted on ``validation`` (drives apart from ``parts``) and their validation AEL.

    The conditions' views are drawn from ``rng`` first, in a fixed order, and the
    conditions are then localized in up to ``workers`` processes (in this one when it is
    itself a daemonic worker, as in a sweep): the result does not depend on ``workers``.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise DomainError(f"compare_localizers: workers = {workers!r} must be an integer >= 1")
    fingerprints = all(isinstance(d, Fingerprint) for p in parts for d in p.descriptors)
    conditions = CONDITIONS if fingerprints else CONDITIONS[:1]
    fitted = fit_route_on(topomap, validation, model, mapping, member_xy, member_node,
                          route or RouteConfig(), fit or RouteFitConfig())
    route = fitted["config"]
    fit_summary = {"gamma": route.gamma, "gamma_objects": route.gamma_objects,
                   "k1": route.k1, "k2": route.k2, "order": route.order, "alpha": route.alpha,
                   "reach": route.reach,
                   "validation_ael": fitted["ael"], "validation_edges": fitted["edges"],
                   "validation_misses": fitted["misses"]}
    seen = [[[perturb(d, rng, noise, occlusion) for d in part.descriptors]
             if (noise or occlusion) else list(part.descriptors) for part in parts]
            for _, noise, occlusion in conditions]
    common = (model, localizer, mapping, member_xy, member_node, route)
    with tqdm(total=len(conditions), desc="comparing", leave=False,
              disable=not progress) as bar:
        # a daemonic process (a dask worker, a pool's worker) may not start processes: the
        # conditions then run in it, with the same figures
        if workers == 1 or len(conditions) == 1 or multiprocessing.current_process().daemon:
            results = []
            for views in seen:
                results.append(_condition_scores(topomap, parts, views, *common))
                bar.update(1)
        else:
            # spawn, not fork: the parent holds JAX's threads; the workers compute in the
            # parent's precision, with the cores split between them
            context = multiprocessing.get_context("spawn")
            count = min(workers, len(conditions))
            with worker_threads(count), ProcessPoolExecutor(
                    count, mp_context=context, initializer=bp.enable_x64,
                    initargs=(bool(jax.config.jax_enable_x64),)) as pool:
                futures = [pool.submit(_condition_scores, topomap, parts, views, *common)
                           for views in seen]
                for _ in as_completed(futures):
                    bar.update(1)
                results = [f.result() for f in futures]
    out: dict = {}
    for (name, _, _), scores in zip(conditions, results, strict=True):
        scores["route"]["fit"] = fit_summary
        out[name] = scores
    return out
