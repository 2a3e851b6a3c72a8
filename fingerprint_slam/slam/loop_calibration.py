"""The reference score of loop closing, calibrated on the robot's own exploration.

While mapping with loop closing (:mod:`fingerprint_slam.slam.loops`), the state NEW, "the
robot is in a place not mapped yet", has the constant likelihood exp(β · r): an old node
gains belief over NEW when its reading's score s(o, n) beats the reference r.  A fixed r
(the place model's ``reference_score``, for fingerprints a GA* of 1.5) is right only
for sensors as clean as the ones it was set on: with people walking, clutter and lighting
that changes, two readings of one place score lower, a revisit loses to NEW at most steps,
and the loop is never closed.

So r is calibrated as β is, on the exploration itself and without ground truth, from two
samples of scores:

* *same place*: each reading against the reading before it (one step of travel apart, the
  offset a revisit has from the nearest old reading);
* *elsewhere*: each reading against the best node of the exploration's off-line map that
  lies elsewhere: a node with readings within ``window_m`` metres of travel of it (where
  dead reckoning has not drifted yet), none of which lies within ``apart_m`` metres of it
  in the odometric frame.

r is the score at which the two samples are misclassified equally often (the equal-error
threshold): a revisit beats NEW as often as an alias elsewhere loses to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap

__all__ = ["calibrate_reference", "consecutive_scores", "elsewhere_scores",
           "equal_error_threshold"]


def equal_error_threshold(same_place: np.ndarray, elsewhere: np.ndarray) -> float:
    """The score r at which P(same-place score < r) = P(elsewhere score ≥ r), by the
    empirical distributions (the sample value where the two shares are nearest).

    Args:
        same_place: (A,) log-match scores of readings with their own place.
        elsewhere: (B,) log-match scores of readings with other places.

    Returns:
        r, one of the samples' values.
    """
    same = np.sort(np.asarray(same_place, dtype=float).ravel())
    other = np.sort(np.asarray(elsewhere, dtype=float).ravel())
    if not same.size or not other.size:
        raise DomainError(f"equal_error_threshold: needs scores of both kinds, got "
                          f"{same.size} same-place and {other.size} elsewhere")
    if not (np.all(np.isfinite(same)) and np.all(np.isfinite(other))):
        raise DomainError("equal_error_threshold: the scores must be finite")
    grid = np.concatenate([same, other])
    missed = np.searchsorted(same, grid, side="left") / same.size
    accepted = 1.0 - np.searchsorted(other, grid, side="left") / other.size
    return float(grid[np.argmin(np.abs(missed - accepted))])


def consecutive_scores(descriptors: Sequence[Any], model: PlaceModel) -> np.ndarray:
    """(T − 1,) s(o_t, o_{t−1}): each reading's score against the reading before it alone
    (a one-reading place, its summary only)."""
    out = np.empty(max(len(descriptors) - 1, 0))
    for t in range(1, len(descriptors)):
        previous = descriptors[t - 1]
        views = model.views(TopologicalMap((MapNode(0, previous, (previous,)),), (), "pair"), 0)
        out[t - 1] = float(np.asarray(model.scores(views, descriptors[t]))[0])
    return out


def elsewhere_scores(scores: np.ndarray, assignment: np.ndarray, node_ids: Sequence[int],
                     odometry: np.ndarray, travelled: np.ndarray, window_m: float,
                     apart_m: float) -> np.ndarray:
    """Each reading's best score among the nodes elsewhere (module docstring).

    Args:
        scores: (T, N) s(o_t, n) of the T readings against the map's N nodes.
        assignment: (T,) the node id each reading belongs to.
        node_ids: (N,) the node id of each column of ``scores``.
        odometry: (T, 3) odometric poses (x, y metres, θ radians).
        travelled: (T,) metres of odometric travel at each reading (non-decreasing).
        window_m: a node elsewhere has readings within this much travel of o_t ...
        apart_m: ... none of which lies within this distance of o_t (odometric frame).

    Returns:
        (K,) the best score of each of the K readings that have a node elsewhere.
    """
    scores = np.asarray(scores, dtype=float)
    assignment = np.asarray(assignment, dtype=np.int64)
    xy = np.asarray(odometry, dtype=float)[:, :2]
    travelled = np.asarray(travelled, dtype=float)
    if scores.shape != (len(assignment), len(node_ids)) or xy.shape[0] != len(assignment):
        raise DomainError(f"elsewhere_scores: scores {scores.shape} for {len(assignment)} "
                          f"readings and {len(node_ids)} nodes")
    column = {int(n): k for k, n in enumerate(node_ids)}
    owner = np.array([column[int(a)] for a in assignment])
    lo = np.searchsorted(travelled, travelled - window_m, side="left")
    hi = np.searchsorted(travelled, travelled + window_m, side="right")
    best = []
    for t in range(len(assignment)):
        near = np.arange(lo[t], hi[t])
        close = np.hypot(*(xy[near] - xy[t]).T) <= apart_m
        candidate = np.zeros(len(node_ids), dtype=bool)
        candidate[owner[near]] = True
        candidate[owner[near[close]]] = False
        if candidate.any():
            best.append(scores[t, candidate].max())
    return np.asarray(best, dtype=float)


def calibrate_reference(descriptors: Sequence[Any], odometry: np.ndarray,
                        travelled: np.ndarray, model: PlaceModel, scores: np.ndarray,
                        assignment: np.ndarray, node_ids: Sequence[int],
                        window_m: float = 30.0, apart_m: float = 3.0) -> float:
    """The calibrated reference score r of loop closing (module docstring).

    Args:
        descriptors: the T readings of the exploration, in order.
        odometry: (T, 3) their odometric poses (x, y metres, θ radians).
        travelled: (T,) metres of odometric travel at each (non-decreasing).
        model: the place model that scored them.
        scores: (T, N) s(o_t, n) against the N nodes of the exploration's off-line map.
        assignment: (T,) the node id of each reading on that map.
        node_ids: (N,) the node id of each column of ``scores``.
        window_m, apart_m: what a node elsewhere is (:func:`elsewhere_scores`).

    Returns:
        r ≤ 0: the equal-error threshold between :func:`consecutive_scores` and
        :func:`elsewhere_scores`; the place model's own ``reference_score`` when the drive
        has no node elsewhere.
    """
    if len(descriptors) < 2:
        return float(model.reference_score)
    other = elsewhere_scores(scores, assignment, node_ids, odometry, travelled, window_m,
                             apart_m)
    if not other.size:
        return float(model.reference_score)
    return min(0.0, equal_error_threshold(consecutive_scores(descriptors, model), other))
