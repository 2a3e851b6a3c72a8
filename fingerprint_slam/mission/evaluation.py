"""Scoring a mission against ground truth: the robot's true place, localization, loops.

The true place of a position is defined once, from the mapping readings: the node owning
the mapping reading nearest to it (:func:`truth_nodes`, the strict truth: a node's region
is the set of positions nearer to one of its mapping readings than to any other node's),
or, leniently, every node one of whose mapping readings lies within a tolerance of that
nearest distance (:func:`truth_sets`: the neighbour across a place boundary, a node mapped
twice over the same place).  :func:`path_scores` counts a localization drive's successes
after convergence, strict first; :func:`strict_error_causes` sorts its strict errors by
cause; :func:`strict_ceiling` is the strict success a localizer that knew the robot's
position to within a given error would reach; :func:`node_regions` labels a raster with
the node regions;
:func:`revisit_episodes` and :func:`score_loops` grade loop closing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError
from fingerprint_slam.sim.drive import Drive
from fingerprint_slam.slam.loop_state import TRACKING
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["convergence", "node_regions", "path_scores", "place_model_local", "revisit_episodes",
           "score_loops", "strict_ceiling", "strict_error_causes", "truth_nodes", "truth_sets"]


def truth_nodes(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
                true_xy: np.ndarray) -> np.ndarray:
    """The true node of each position (x, y metres): the node owning the member fingerprint
    taken nearest to it while mapping (state indices).  ``member_xy`` (M, 2) and
    ``member_node`` (M,) give every member's true position and node id."""
    return truth_sets(topomap, member_xy, member_node, true_xy, 0.0).argmax(axis=1)


def truth_sets(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
               true_xy: np.ndarray, tolerance: float = 0.75) -> np.ndarray:
    """(T, N) booleans: the nodes that are the robot's place at each true position.

    A node is when one of its mapping readings lies within ``tolerance`` metres of the
    nearest reading's distance: the nearest node always, and besides the nodes whose
    readings pass as close, give or take ``tolerance`` (the neighbour across a place
    boundary, a node mapped twice over the same place).  ``tolerance=0``: the nearest
    node only.
    """
    member_xy = np.asarray(member_xy, dtype=float)
    index = np.array([topomap.index(int(i)) for i in member_node])
    out = np.zeros((len(true_xy), len(topomap)), dtype=bool)
    for k, p in enumerate(np.asarray(true_xy, dtype=float)):
        d = np.hypot(*(member_xy - p[:2]).T)
        if tolerance > 0:
            out[k, index[d <= d.min() + tolerance]] = True
        else:
            out[k, index[np.argmin(d)]] = True
    return out


def revisit_episodes(true_xy: np.ndarray, travelled: np.ndarray, radius: float = 1.0,
                     gap: float = 8.0, min_length: float = 3.0) -> list[tuple[int, int]]:
    """The ground-truth loop closures of a drive: maximal runs of steps (start, stop) where
    the robot is within ``radius`` metres of a place it passed more than ``gap`` metres of
    travel earlier, runs closer than 1 m of travel joined, those shorter than
    ``min_length`` metres dropped: a loop is closed on a topological map by following the
    robot along old nodes (two places or more, 3 m), and a junction crossed for a metre
    holds nothing to follow."""
    true_xy = np.asarray(true_xy, dtype=float)
    flags = np.zeros(len(true_xy), dtype=bool)
    for t in range(len(true_xy)):
        earlier = travelled < travelled[t] - gap
        if earlier.any():
            flags[t] = np.hypot(*(true_xy[earlier] - true_xy[t]).T).min() < radius
    runs: list[list[int]] = []
    for t in np.flatnonzero(flags):
        if runs and travelled[t] - travelled[runs[-1][1]] < 1.0:
            runs[-1][1] = int(t)
        else:
            runs.append([int(t), int(t)])
    return [(a, b + 1) for a, b in runs if travelled[b] - travelled[a] >= min_length]


def _member_distance(topomap, assignment, true_xy, node_id, point, before: int) -> float:
    """Distance (m) from ``point`` to the nearest reading mapped into ``node_id`` before
    step ``before``."""
    idx = np.flatnonzero(assignment[:before] == node_id)
    if idx.size == 0:
        pose = topomap.node(node_id).true_pose
        return math.inf if pose is None else math.dist(pose[:2], point)
    return float(np.hypot(*(true_xy[idx] - point).T).min())


def score_loops(result, explore: Drive, episodes: list[tuple[int, int]],
                false_distance: float = 2.0) -> dict:
    """Loop closures against ground truth.

    A closure is a false merge when the old node it found the robot in (or an old node a
    new one was merged into) is more than ``false_distance`` metres from where the robot
    (or the new node's readings) truly was.  An episode is detected when a loop that is
    not a false merge closes while it lasts (``"closed"``), or when the robot follows the
    map through all of it (``"followed"``: tracking at every step, each reading in a node
    with a reading of before the episode within ``false_distance`` of it): a loop closed
    just before the episode began, and the revisit added no place to the map."""
    xy = explore.true_poses[:, :2]
    false = []
    for e in result.events:
        wrong = _member_distance(result.topomap, result.assignment, xy, e.into, xy[e.step],
                                 e.start) > false_distance
        if wrong:
            false.append({"step": e.step, "into": e.into})
    wrong_steps = {f["step"] for f in false}

    def followed(a: int, b: int) -> bool:
        return bool(np.all(np.asarray(result.mode[a:b]) == TRACKING)) and all(
            _member_distance(result.topomap, result.assignment, xy, int(result.assignment[t]),
                             xy[t], a) <= false_distance for t in range(a, b))

    how = []
    for a, b in episodes:
        if any(a <= e.step < b and e.step not in wrong_steps for e in result.events):
            how.append("closed")
        else:
            how.append("followed" if followed(a, b) else None)
    return {"episodes": [list(map(int, ep)) for ep in episodes],
            "detected": [h is not None for h in how],
            "detected_by": how,
            "events": [{"step": e.step, "start": e.start, "into": e.into,
                        "merged": [list(p) for p in e.merged]} for e in result.events],
            "false": false}


def convergence(entropy: np.ndarray, threshold: float) -> int:
    """The first step whose entropy is under ``threshold`` (len when none)."""
    below = np.flatnonzero(entropy < threshold)
    return int(below[0]) if below.size else len(entropy)


def path_scores(rec: dict, kidnapped: Sequence[int], confident: float, recovery: int) -> dict:
    """The scores of one localization drive: ``rec`` holds per step the most probable node
    (``best``), the entropy (nats), the node the scores alone pick (``ga_best``), the
    strict truth (``truth``, (T,) state indices) and the lenient one (``places``, (T, N)
    booleans); success is counted from the first step under ``confident`` nats, without
    the ``recovery`` steps after each kidnapping; a kidnapping is recovered when the true
    node is found again within them.  ``correct``, ``ga_correct``, ``final_correct`` and
    ``recovered`` are strict; the ``_lenient`` keys count against ``places``.  ``counted``
    is also returned per step (``counted_mask``, (T,) booleans) for per-region figures."""
    steps = np.arange(len(rec["best"]))
    lenient = rec["places"][steps, rec["best"]]
    strict = rec["best"] == rec["truth"]
    conv = convergence(rec["entropy"], confident)
    counted = np.zeros(len(strict), dtype=bool)
    counted[conv:] = True
    recovered, recovered_lenient = [], []
    for k in kidnapped:
        counted[k : k + recovery] = False
        window = slice(k, k + recovery)
        recovered.append(bool(strict[window].any()))
        recovered_lenient.append(bool(lenient[window].any()))
    return {
        "steps": len(strict),
        "converged_at": conv,
        "counted": int(counted.sum()),
        "correct": int((strict & counted).sum()),
        "correct_lenient": int((lenient & counted).sum()),
        "ga_correct": int((rec["ga_best"] == rec["truth"]).sum()),
        "ga_correct_lenient": int(rec["places"][steps, rec["ga_best"]].sum()),
        "final_correct": bool(strict[-1]),
        "final_correct_lenient": bool(lenient[-1]),
        "recovered": recovered,
        "recovered_lenient": recovered_lenient,
        "updates": int(rec["updates"]),
        "counted_mask": counted,
    }


def strict_error_causes(rec: dict, topomap: TopologicalMap, member_xy: np.ndarray,
                        member_node: np.ndarray, counted: np.ndarray,
                        member_travel: np.ndarray | None = None, passes_apart: float = 5.0
                        ) -> dict:
    """Why the counted steps of one drive (``rec`` of a localization with its ``drive``)
    miss the true node: each strict error (most
    probable node ≠ true node) is counted under every cause that holds.

    Besides the errors, ``place_model_local`` counts the counted steps where the place
    model's score of the true node (``rec["scores"]``, (T, N)) is above that of every map
    neighbour of it: the observation's own resolution at a node boundary, which a filter
    that follows its observations there does not exceed by much.

    ``lag``: the most probable node is the true node of one of the 3 steps before (the
    belief still in the node just left) and ``early``: of one of the 3 steps after;
    ``neighbour``: a map edge joins it to the true node; ``lenient``: right by the
    lenient truth (``rec["places"]``); ``margin_m``: per error, how much farther (metres)
    the robot is from the chosen node's nearest mapping reading than from the true node's
    (small: a node boundary, or two nodes mapped over one place); ``two_passes`` (with
    ``member_travel``, (M,) the odometric travel, metres, at which each mapping reading
    was taken): of the errors whose margin is under 0.5 m, those where the chosen node's
    nearest reading and the nearest reading of all were taken more than ``passes_apart``
    metres of travel apart: the map holds the robot's place twice, from two passes of the
    exploration (0 without ``member_travel``); ``since_boundary``: the errors 0, 1, 2 and
    3 or more steps after the true node last changed along the drive.  Returns the counts
    and the margins."""
    best, truth = np.asarray(rec["best"]), np.asarray(rec["truth"])
    xy = rec["drive"].true_poses[:, :2]
    member_xy = np.asarray(member_xy, dtype=float)
    index = np.array([topomap.index(int(i)) for i in member_node])
    ids = [n.id for n in topomap.nodes]
    wrong = np.flatnonzero(counted & (best != truth))
    out = {"errors": int(wrong.size), "lag": 0, "early": 0, "neighbour": 0, "lenient": 0,
           "two_passes": 0,
           "place_model_local": place_model_local(rec["scores"], truth, topomap, counted)}
    changed = np.concatenate([[0], np.flatnonzero(np.diff(truth) != 0) + 1])
    since = wrong - changed[np.searchsorted(changed, wrong, side="right") - 1]
    out["since_boundary"] = np.bincount(np.minimum(since, 3), minlength=4).tolist()
    margins = []
    for t in wrong:
        b = int(best[t])
        out["lag"] += int(b in truth[max(0, t - 3):t])
        out["early"] += int(b in truth[t + 1:t + 4])
        out["neighbour"] += int(topomap.edge(ids[b], ids[int(truth[t])]) is not None
                                or topomap.edge(ids[int(truth[t])], ids[b]) is not None)
        out["lenient"] += int(rec["places"][t, b])
        d = np.hypot(*(member_xy - xy[t]).T)
        mine = np.flatnonzero(index == b)
        if not mine.size:
            margins.append(math.inf)
            continue
        chosen = int(mine[np.argmin(d[mine])])
        margins.append(float(d[chosen] - d.min()))
        if member_travel is not None and margins[-1] < 0.5:
            apart = abs(member_travel[chosen] - member_travel[int(np.argmin(d))])
            out["two_passes"] += int(apart > passes_apart)
    out["margin_m"] = margins
    return out


def place_model_local(scores: np.ndarray, truth: np.ndarray, topomap: TopologicalMap,
                      counted: np.ndarray) -> int:
    """How many of the ``counted`` steps ((T,) booleans) the place model scores the true node
    (``truth`` (T,) state indices) strictly above each of its map neighbours: ``scores``
    (T, N) the model's s(o_t, n) of each step's reading against every node (a step
    without reading, NaN, counts as not above)."""
    steps = np.flatnonzero(counted)
    scores = np.asarray(scores, dtype=float)[steps]
    truth = np.asarray(truth, dtype=np.int64)[steps]
    src, dst, _ = topomap.edge_index()
    neighbour = np.zeros((len(topomap), len(topomap)), dtype=bool)
    neighbour[src, dst] = neighbour[dst, src] = True
    np.fill_diagonal(neighbour, False)
    own = scores[np.arange(steps.size), truth][:, None]
    # a NaN score fails every comparison: the step counts as not above
    above = np.isfinite(own[:, 0]) & np.all(~neighbour[truth] | (own > scores), axis=1)
    return int(above.sum())


def node_regions(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
                 points: np.ndarray) -> np.ndarray:
    """(K,) the state index of the node whose region holds each of the (K, 2) ``points``
    (metres): the node of the nearest mapping reading (:func:`truth_nodes`, by a k-d
    tree)."""
    index = np.array([topomap.index(int(i)) for i in member_node])
    _, nearest = cKDTree(np.asarray(member_xy, dtype=float)).query(np.asarray(points))
    return index[nearest]


def strict_ceiling(topomap: TopologicalMap, member_xy: np.ndarray, member_node: np.ndarray,
                   true_xy: np.ndarray, sigmas: Sequence[float], rng: np.random.Generator,
                   repeats: int = 5) -> list[float]:
    """The strict success of an oracle localizer that knows the robot's position up to an
    isotropic Gaussian error of ``sigma`` metres and names the node whose region holds the
    position it believes (:func:`node_regions`): the share of the (T, 2) ``true_xy`` whose
    region is unchanged by the error, averaged over ``repeats`` draws from ``rng``.

    The strict truth changes at every boundary between two nodes' mapping readings, and
    a path retracing the mapping drive passes within centimetres of them; this is the
    figure no localizer of that accuracy can beat on these positions, metric or
    topological.  Returns one share per sigma (an empty ``true_xy``: 1.0 each)."""
    true_xy = np.asarray(true_xy, dtype=float).reshape(-1, 2)
    if not len(true_xy):
        return [1.0 for _ in sigmas]
    truth = node_regions(topomap, member_xy, member_node, true_xy)
    out = []
    for sigma in sigmas:
        if not sigma >= 0:
            raise DomainError(f"strict_ceiling: sigma = {sigma!r} must be >= 0 metres")
        same = [np.mean(node_regions(topomap, member_xy, member_node,
                                     true_xy + rng.normal(0.0, sigma, true_xy.shape))
                        == truth) for _ in range(repeats)]
        out.append(float(np.mean(same)))
    return out
