"""POMDP localization against the stability mode and route consistency (papers 003, 004).

The same drives (split at their kidnappings) are localized by the POMDP with the place
model, by the POMDP on the map's long-term-memory features (the stability mode of paper
004, for place models that keep feature stability) and by route consistency (paper 003),
under the test conditions of paper 004 (noise: 2° bearing jitter and 3 spurious features;
occlusion: a random sector of the circle hidden), and scored at the places the route
localizer detects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from tqdm.auto import tqdm

from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.mission.evaluation import truth_nodes, truth_sets
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.sim.drive import Drive
from fingerprint_slam.slam.localizer import Localizer, LocalizerConfig
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.route import ael, observed_nodes, route_localize
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["CONDITIONS", "compare_localizers", "perturb"]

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


#: (name, noise, occluded fraction of the circle) of paper 004's test conditions
CONDITIONS = (("original", False, 0.0), ("noise", True, 0.0),
              ("noise + 25% occlusion", True, 0.25), ("noise + 50% occlusion", True, 0.5))


def compare_localizers(topomap: TopologicalMap, parts: Sequence[Drive], model: PlaceModel,
                       localizer: LocalizerConfig, mapping: MappingConfig,
                       member_xy: np.ndarray, member_node: np.ndarray,
                       rng: np.random.Generator, progress: bool = False) -> dict:
    """POMDP, the stability mode and the route-consistency localizer on the same drives
    under the conditions of paper 004 (fingerprint descriptors; other descriptors are
    compared in the original condition only): success and AEL at the observed places of
    each drive (where the route localizer gives its estimates), for each condition.
    ``success`` is strict (the estimate is the node whose region holds the robot),
    ``success_lenient`` against :func:`~fingerprint_slam.mission.evaluation.truth_sets`."""
    fingerprints = all(isinstance(d, Fingerprint) for p in parts for d in p.descriptors)
    conditions = CONDITIONS if fingerprints else CONDITIONS[:1]
    methods = {"pomdp": Localizer(topomap, model, localizer)}
    long_term = getattr(model, "long_term", None)
    if long_term is not None:
        methods["stability"] = Localizer(long_term(topomap), model, localizer)
    out = {}
    with tqdm(total=len(conditions) * len(parts), desc="comparing", leave=False,
              disable=not progress) as bar:
        for name, noise, occlusion in conditions:
            scores = {m: {"correct": 0, "correct_lenient": 0, "total": 0, "ael": 0.0}
                      for m in (*methods, "route")}
            for part in parts:
                bar.update(1)
                descriptors = [perturb(d, rng, noise, occlusion) if (noise or occlusion)
                               else d for d in part.descriptors]
                places = observed_nodes(descriptors, part.odometry, model, mapping)
                if len(places) < 2:
                    continue
                at = np.array([p.middle for p in places[1:]])
                xy = part.true_poses[at, :2]
                truth = truth_nodes(topomap, member_xy, member_node, xy)
                right = truth_sets(topomap, member_xy, member_node, xy)
                route = route_localize(topomap, descriptors, part.odometry, model,
                                       mapping=mapping)
                results = {"route": (route.estimate, route.end_weights)}
                for method, loc in methods.items():
                    run = loc.run(part.steps, descriptors)
                    results[method] = (run.best[at], run.beliefs[at])
                for method, (estimate, weights) in results.items():
                    estimate = np.asarray(estimate)
                    scores[method]["correct"] += int((estimate == truth).sum())
                    scores[method]["correct_lenient"] += int(
                        right[np.arange(len(at)), estimate].sum())
                    scores[method]["total"] += len(truth)
                    scores[method]["ael"] += ael(weights, truth)
            for method in scores.values():
                method["success"] = method["correct"] / max(1, method["total"])
                method["success_lenient"] = method["correct_lenient"] / max(1, method["total"])
            out[name] = scores
    return out
