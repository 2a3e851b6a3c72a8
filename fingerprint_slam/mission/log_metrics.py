"""The figures of a real-log evaluation, as pure functions of arrays.

Ground truth is the logged (pose-corrected) trajectory: poses (x, y metres, θ radians).

* :func:`localizable`: a query step is localizable when a mapped reading lies within
  ``radius`` metres and ``heading`` radians of it (a 180° laser sees another place when
  driven the other way);
* :func:`node_is_right`: a step is right when its node has a mapping reading within
  ``radius`` metres of the robot;
* :func:`success_after_convergence`: the share of right steps among the localizable ones
  from the first step whose entropy is under the confidence level;
* :func:`loop_closure_curve`: all-vs-all loop-closure detection, every reading's best match
  among the readings more than ``gap`` metres of travel earlier, a true detection within
  ``radius`` and ``heading`` of it; precision and recall over the score threshold
  (recall = true detections / readings that have a true match), and
  :func:`recall_at_precision`;
* :func:`false_merges`: loop closures that put the robot, or a merged node, into a place
  whose readings lie more than ``distance`` metres away.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError

__all__ = [
    "false_merges",
    "heading_difference",
    "localizable",
    "loop_closure_curve",
    "node_is_right",
    "recall_at_precision",
    "success_after_convergence",
    "true_matches",
]


def heading_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| wrapped to [0, π] radians, elementwise (broadcasting)."""
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _poses(poses, name: str) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.all(np.isfinite(poses)):
        raise DomainError(f"{name} must be finite (T, 3) poses, got shape {poses.shape}")
    return poses


def localizable(queries: np.ndarray, mapped: np.ndarray, radius: float = 1.0,
                heading: float = np.pi / 4) -> np.ndarray:
    """(Q,) bool: a mapped pose (M, 3) lies within ``radius`` m and ``heading`` rad of
    each query pose (Q, 3)."""
    queries, mapped = _poses(queries, "queries"), _poses(mapped, "mapped")
    out = np.zeros(len(queries), dtype=bool)
    if not len(mapped):
        return out
    tree = cKDTree(mapped[:, :2])
    for q, near in enumerate(tree.query_ball_point(queries[:, :2], radius)):
        if near:
            out[q] = bool(np.any(heading_difference(mapped[near, 2], queries[q, 2])
                                 <= heading))
    return out


def node_is_right(best: np.ndarray, member_xy: Sequence[np.ndarray], true_xy: np.ndarray,
                  radius: float = 1.0) -> np.ndarray:
    """(T,) bool: node ``best[t]`` (an index into ``member_xy``, each node's (m, 2) true
    reading positions) has a reading within ``radius`` metres of ``true_xy[t]``."""
    best = np.asarray(best, dtype=np.int64)
    true_xy = np.asarray(true_xy, dtype=float)
    return np.array([bool(np.any(np.hypot(*(member_xy[b] - p).T) <= radius))
                     for b, p in zip(best, true_xy, strict=True)], dtype=bool)


def success_after_convergence(right: np.ndarray, counted: np.ndarray, entropy: np.ndarray,
                              confident: float) -> tuple[float | None, int]:
    """(share of right steps among the ``counted`` ones from the first step whose entropy
    is under ``confident`` nats, that first step); (None, T) when nothing is counted (the
    belief never converged, or no localizable step came after it)."""
    right, counted = np.asarray(right, bool), np.asarray(counted, bool)
    below = np.flatnonzero(np.asarray(entropy) < confident)
    start = int(below[0]) if below.size else len(right)
    mask = counted.copy()
    mask[:start] = False
    return (float(right[mask].mean()) if mask.any() else None), start


def true_matches(poses: np.ndarray, travelled: np.ndarray, gap: float = 10.0,
                 radius: float = 1.0, heading: float = np.pi / 4) -> list[np.ndarray]:
    """For each reading t, the earlier readings more than ``gap`` m of travel back that lie
    within ``radius`` m and ``heading`` rad of it (its true loop-closure matches)."""
    poses = _poses(poses, "poses")
    travelled = np.asarray(travelled, dtype=float)
    tree = cKDTree(poses[:, :2])
    out = []
    for t, near in enumerate(tree.query_ball_point(poses[:, :2], radius)):
        near = np.asarray(near, dtype=np.int64)
        near = near[travelled[near] < travelled[t] - gap]
        out.append(near[heading_difference(poses[near, 2], poses[t, 2]) <= heading])
    return out


def loop_closure_curve(best_score: np.ndarray, correct: np.ndarray, has_true: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision and recall of detecting each query's best match over the threshold.

    ``best_score`` (Q,) the score of each query's best candidate (−inf: none), ``correct``
    (Q,) whether that candidate is a true match, ``has_true`` (Q,) whether the query has
    any.  At threshold τ a query whose best score ≥ τ is a detection; precision = correct
    detections / detections, recall = correct detections / Σ has_true.  Returns
    (thresholds, precision, recall), thresholds in decreasing order (one per distinct
    score), precision 1 where nothing is detected yet.
    """
    score = np.asarray(best_score, dtype=float)
    correct = np.asarray(correct, dtype=bool)
    positives = max(int(np.asarray(has_true, bool).sum()), 1)
    keep = np.isfinite(score)
    score, correct = score[keep], correct[keep]
    order = np.argsort(-score, kind="stable")
    score, correct = score[order], correct[order]
    tp = np.cumsum(correct)
    detected = np.arange(1, len(score) + 1)
    last = np.r_[score[1:] != score[:-1], True] if len(score) else np.zeros(0, bool)
    return score[last], tp[last] / detected[last], tp[last] / positives


def recall_at_precision(precision: np.ndarray, recall: np.ndarray, target: float) -> float:
    """The largest recall whose precision is at least ``target`` (0 when none is)."""
    ok = np.asarray(precision) >= target - 1e-12
    return float(np.max(np.asarray(recall)[ok])) if ok.any() else 0.0


def false_merges(events, assignment: np.ndarray, true_xy: np.ndarray,
                 distance: float = 2.0) -> list[dict]:
    """Loop closures that merged readings more than ``distance`` metres apart.

    For each closure (``event.start``: the old nodes began to gain belief; ``event.step``:
    closed), every reading from ``start`` to ``step`` whose final node (``assignment`` (T,))
    already held readings before ``start`` is checked against them: the closure is false
    when one such reading lies farther than ``distance`` from all of them (``true_xy``
    (T, 2), the truth), or the robot at ``step`` from every reading of ``into``.  Returns
    one record per false closure (step, into, the largest such gap in metres)."""
    assignment = np.asarray(assignment)
    true_xy = np.asarray(true_xy, dtype=float)
    out = []
    for e in events:
        worst = 0.0
        for t in range(int(e.start), int(e.step) + 1):
            node = e.into if t == e.step else assignment[t]
            before = np.flatnonzero(assignment[: e.start] == node)
            if before.size:
                worst = max(worst, float(np.hypot(*(true_xy[before] - true_xy[t]).T).min()))
            elif t == e.step:
                worst = float("inf")
        if worst > distance:
            out.append({"step": int(e.step), "into": int(e.into), "metres": worst})
    return out
