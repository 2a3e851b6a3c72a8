"""Feature-stability memory per node, after Bacca et al. (paper 004): FSH, LTM and STM.

Every node keeps a *feature stability histogram* (FSH): for each feature of its mean
fingerprint, the number of the node's views that re-observed it (``MapNode.counts``) out of
``MapNode.views``.  A view votes for the features it re-observes (:func:`vote`); a feature's
stability is its share of the votes, counts / views, so an occluded feature loses
stability relative to the others and regains it when it shows again, and nothing is ever
forgotten outright (the paper's modified memory model).  Features of stability at least
the threshold (0.6 in the paper) are *long-term memory* (LTM); the others are short-term
memory (STM): pedestrians, shadows, moved objects.  Matching in the stability mode uses
the LTM features only (:func:`long_term_fingerprint`, :func:`long_term_map`).

Which features of a view re-observe which features of the mean is decided by one
alignment (:func:`correspondence`): the view at its best rotation, aligned with the mean,
pairs of the same symbol are re-observations.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation, global_alignment
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Fingerprint, wrap_angle
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap

__all__ = [
    "LTM_THRESHOLD",
    "Correspondence",
    "correspondence",
    "long_term_fingerprint",
    "long_term_map",
    "vote",
]

#: the FSH value from which a feature is long-term memory (paper 004, §1)
LTM_THRESHOLD = 0.6


class Correspondence(NamedTuple):
    """How an observed fingerprint relates to a node's mean fingerprint.

    ``pairs``: (k_mean, k_observed) feature pairs that re-observe each other (same symbol);
    ``unseen``: indices of mean features not re-observed; ``new``: indices of observed
    features that re-observe nothing; ``offset``: radians to add to an observed bearing to
    bring it into the mean's frame; ``cost``: the best-rotation alignment cost.
    """

    pairs: tuple[tuple[int, int], ...]
    unseen: tuple[int, ...]
    new: tuple[int, ...]
    offset: float
    cost: float


def correspondence(mean: Fingerprint, observed: Fingerprint, cost: CostModel) -> Correspondence:
    """The re-observations of ``mean``'s features by ``observed`` (see the module doc).

    The observation is rolled to its best rotation against the mean and globally aligned
    with it; the heading offset is the circular mean of the bearing differences over the
    re-observations (over all aligned pairs, substitutions included, when there is none:
    :func:`~fingerprint_slam.alignment.heading_offset`'s rule).
    """
    costs, shifts = best_rotation(observed, [mean], cost)
    shift = int(shifts[0])
    rolled = observed.roll(shift)
    m = len(observed)
    aligned = [(a, b) for a, b in global_alignment(rolled, mean, cost,
                                                   return_alignment=True).pairs
               if a is not None and b is not None]
    same = [(a, b) for a, b in aligned if rolled.features[a].symbol == mean.features[b].symbol]
    basis = same or aligned
    if basis:
        diffs = [mean.features[b].angle - rolled.features[a].angle for a, b in basis]
        offset = wrap_angle(math.atan2(sum(map(math.sin, diffs)), sum(map(math.cos, diffs))))
    else:
        offset = wrap_angle(mean.features[0].angle - rolled.features[0].angle)
    pairs = tuple((b, (a + shift) % m) for a, b in same)
    seen_mean = {k for k, _ in pairs}
    seen_obs = {j for _, j in pairs}
    return Correspondence(
        pairs,
        tuple(k for k in range(len(mean)) if k not in seen_mean),
        tuple(j for j in range(m) if j not in seen_obs),
        offset,
        float(costs[0]),
    )


def vote(node: MapNode, found: Correspondence) -> MapNode:
    """The node after one more view voted: every re-observed feature's count + 1, views + 1
    (the mean fingerprint itself is unchanged)."""
    counts = list(node.counts)
    for k, _ in found.pairs:
        counts[k] += 1
    return replace(node, counts=tuple(counts), views=node.views + 1)


def _ltm_indices(node: MapNode, threshold: float) -> np.ndarray:
    if not 0.0 <= threshold <= 1.0:
        raise DomainError(f"LTM threshold {threshold!r} must lie in [0, 1]")
    stability = node.stability
    keep = np.flatnonzero(stability >= threshold)
    # a node with no LTM feature keeps its most stable one, so that it can still be matched
    return keep if keep.size else np.array([int(np.argmax(stability))])


def long_term_fingerprint(node: MapNode, threshold: float = LTM_THRESHOLD) -> Fingerprint:
    """The node's mean fingerprint restricted to its LTM features (stability ≥ threshold);
    a node without any keeps its most stable feature."""
    return Fingerprint(tuple(node.mean.features[k] for k in _ltm_indices(node, threshold)))


def long_term_map(topomap: TopologicalMap, threshold: float = LTM_THRESHOLD) -> TopologicalMap:
    """The same map whose mean fingerprints hold only their LTM features (their counts
    kept): what the stability mode matches against."""
    nodes = []
    for node in topomap.nodes:
        keep = _ltm_indices(node, threshold)
        mean = Fingerprint(tuple(node.mean.features[k] for k in keep))
        nodes.append(replace(node, mean=mean, counts=tuple(node.counts[k] for k in keep)))
    return TopologicalMap(tuple(nodes), topomap.edges, topomap.name,
                          {**topomap.meta, "ltm_threshold": threshold})
