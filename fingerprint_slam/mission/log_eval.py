"""``fpslam evaluate-log``: localization, loop closure and mapping on a real CARMEN log.

The same protocol for every log and every place model compared (:class:`LogConfig`; no
per-log setting):

1. the log is sampled every Δd metres of travel and described by the place model, with
   odometry made from the logged truth with the noise of eq. 2.2 (:func:`~fingerprint_slam.
   mission.logs.log_drive`);
2. map / query split: the first ``split`` of the readings is mapped off-line (β calibrated
   on that map), the rest is localized globally from a uniform belief; reported: coverage
   (the share of query steps a mapped reading lies within ``radius_m`` and ``heading_deg``
   of: localizable), chance (1 / nodes), success after convergence on the localizable
   steps (right: the most probable node has a mapping reading within ``radius_m`` of the
   robot), the same for the place model's scores alone, the steps and metres to converge,
   the mean step time, the localizer's mean P(UNMAPPED) on the localizable steps and on
   the others; and the success of localizing the mapped part itself (described again
   with other odometry noise);
3. all-vs-all loop closure over the whole log (:func:`~fingerprint_slam.mission.
   log_metrics.loop_closure_curve`): each reading's best match among those more than
   ``loop_gap_m`` of travel earlier whose relative heading and position agree with the
   odometry's (:func:`heading_consistent`, :func:`position_consistent`); recall at 99 %
   and 100 % precision, and the same for the match alone (appearance only, no odometry);
4. the map of the whole log with loop closing: nodes, loops closed, false merges (readings
   merged more than ``false_merge_m`` apart).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.mission.config import SlamConfig
from fingerprint_slam.mission.log_metrics import (
    false_merges,
    heading_difference,
    localizable,
    loop_closure_curve,
    node_is_right,
    recall_at_precision,
    success_after_convergence,
    true_matches,
)
from fingerprint_slam.mission.logs import LOG_SLAM, calibrated_sharpness, log_drive, log_progress
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.sensors import DeadReckoningSums, Odometry, relative_position_covariance
from fingerprint_slam.sim.drive import Drive
from fingerprint_slam.slam.localizer import Localizer
from fingerprint_slam.slam.loops import map_with_loops
from fingerprint_slam.slam.mapping import build_map
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap, relative_pose

__all__ = ["LogConfig", "LoopDetections", "evaluate_log", "evaluate_model",
           "heading_consistent", "loop_closure_scores", "position_consistent",
           "resolve_reading"]


@dataclass(frozen=True)
class LogConfig:
    """What ``fpslam evaluate-log`` does (the same for every log).

    slam: the pipeline of the primary place model; compare: other place models evaluated
    side by side, each with its real-log defaults (:data:`~fingerprint_slam.mission.logs.
    LOG_SLAM`); seed: the odometry noise; split: the share of the readings that maps;
    radius_m / heading_deg: a reading within this distance (metres) and heading (degrees)
    is the same place; loop_gap_m: loop-closure pairs closer than this (metres of travel)
    are excluded; false_merge_m: a merge of readings farther apart (metres) is false;
    loops: build the map of the whole log with loop closing; resolve_reach_m, resolve_m,
    resolve_deg: the place resolution of a loop-closure match (:func:`resolve_reading`);
    odometry: the constants of eq. 2.2 the odometry is made with (and its error predicted
    by); heading_gate: a loop-closure match whose relative heading differs from the
    odometry's by more than this many standard deviations is not a detection (None: no
    heading test), heading_floor_deg the match's own heading error (degrees) added to the
    odometry's (:func:`heading_consistent`); position_gate: nor is a match whose relative
    position lies farther than this Mahalanobis distance from the odometry's (None: no
    position test; 3.44 leaves out the 0.27 % of a 2-D Gaussian that 3 σ leaves out of a
    1-D one), position_floor_m the match's own position error (metres, standard
    deviation) added to the odometry's (:func:`position_consistent`).  With neither gate
    the detections are by appearance alone.
    """

    slam: SlamConfig = field(default_factory=lambda: LOG_SLAM["laser-submap"])
    compare: tuple[str, ...] = ("fingerprint",)
    seed: int = 0
    split: float = 0.5
    radius_m: float = 1.0
    heading_deg: float = 45.0
    loop_gap_m: float = 10.0
    false_merge_m: float = 2.0
    loops: bool = True
    resolve_reach_m: float = 3.0
    resolve_m: float = 0.9
    resolve_deg: float = 40.0
    odometry: Odometry = field(default_factory=Odometry)
    heading_gate: float | None = 3.0
    heading_floor_deg: float = 2.0
    position_gate: float | None = 3.44
    position_floor_m: float = 0.3

    def __post_init__(self) -> None:
        if not 0.0 < self.split < 1.0:
            raise DomainError(f"LogConfig.split = {self.split!r}: must lie in (0, 1)")
        if self.heading_gate is not None and not self.heading_gate > 0:
            raise DomainError(f"LogConfig.heading_gate = {self.heading_gate!r}: must be > 0 "
                              "standard deviations (or None)")
        if self.position_gate is not None and not self.position_gate > 0:
            raise DomainError(f"LogConfig.position_gate = {self.position_gate!r}: must be > "
                              "0 (a Mahalanobis distance, or None)")
        for name in ("radius_m", "heading_deg", "loop_gap_m", "false_merge_m",
                     "heading_floor_deg", "position_floor_m"):
            if not getattr(self, name) > 0:
                raise DomainError(f"LogConfig.{name} must be > 0")
        unknown = [m for m in self.compare if m not in LOG_SLAM]
        if unknown:
            raise DomainError(f"LogConfig.compare: no real-log defaults for {unknown[0]!r} "
                              f"(known: {', '.join(LOG_SLAM)})")

    @property
    def heading(self) -> float:
        return float(np.radians(self.heading_deg))


def _member_xy(topomap: TopologicalMap, assignment: np.ndarray, true_xy: np.ndarray):
    return [true_xy[assignment == node.id] for node in topomap.nodes]


def _mean(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if values.size else None


def _localize(topomap, model, slam, driven: Drive) -> tuple:
    localizer = Localizer(topomap, model, slam.localizer)
    t0 = time.perf_counter()
    run = localizer.run(list(driven.steps), driven.descriptors)
    step_ms = 1e3 * (time.perf_counter() - t0) / len(driven)
    return run, step_ms + float(np.mean(driven.extract_ms))


def resolve_reading(j: int, pose: np.ndarray, odometry: np.ndarray, travelled: np.ndarray,
                    allowed: np.ndarray, config: LogConfig) -> int:
    """The reading a match with reading ``j`` at ``pose`` (j's pose in the query's frame)
    points to: the allowed reading within ``resolve_reach_m`` of travel of j whose
    odometric pose relative to j's is nearest to the query's (within ``resolve_m`` and
    ``resolve_deg``), or −1.  Odometry and the match only: the truth is not used."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    query_in_j = np.array([-(c * pose[0] + s * pose[1]), -(-s * pose[0] + c * pose[1]),
                           -pose[2]])
    near = np.flatnonzero(allowed & (np.abs(travelled - travelled[j]) <= config.resolve_reach_m))
    if not near.size:
        return -1
    d = odometry[near, :2] - odometry[j, :2]
    cj, sj = np.cos(odometry[j, 2]), np.sin(odometry[j, 2])
    rel = np.column_stack([cj * d[:, 0] + sj * d[:, 1], -sj * d[:, 0] + cj * d[:, 1]])
    turn = heading_difference(odometry[near, 2] - odometry[j, 2], query_in_j[2])
    gap = np.hypot(*(rel - query_in_j[:2]).T)
    gap[turn > np.radians(config.resolve_deg)] = np.inf
    k = int(np.argmin(gap))
    return int(near[k]) if gap[k] <= config.resolve_m else -1


def heading_consistent(pose: np.ndarray, t: int, j: int, odometry: np.ndarray,
                       variance: np.ndarray, config: LogConfig) -> bool:
    """Whether a match of reading ``j`` at ``pose`` (j's pose (dx, dy, dθ) in reading t's
    frame) agrees with the odometry on the relative heading: |wrap(−dθ − (θ_t − θ_j))| ≤
    z σ, θ the odometric headings (T, 3 ``odometry``), σ² = floor² + |V_t − V_j| with V
    (T,) the odometric heading's error variance (rad², :meth:`~fingerprint_slam.sensors.
    Odometry.heading_variance`), floor = ``heading_floor_deg`` and z = ``heading_gate``
    (always True when it is None).

    The gate is a test of the match against dead reckoning, not a prior on where loops
    close: a place matched turned by a right angle or reversed (a corridor, the corners of
    a rectangular room) disagrees with a heading that drifts by degrees over hundreds of
    metres."""
    if config.heading_gate is None:
        return True
    sigma = math.sqrt(math.radians(config.heading_floor_deg) ** 2
                      + abs(float(variance[t]) - float(variance[j])))
    turn = heading_difference(-float(pose[2]), float(odometry[t, 2] - odometry[j, 2]))
    return bool(turn <= config.heading_gate * sigma)


def position_consistent(pose: np.ndarray, t: int, j: int, odometry: np.ndarray,
                        sums: DeadReckoningSums, config: LogConfig) -> bool:
    """Whether a match of reading ``j`` at ``pose`` (j's pose (dx, dy, dθ) in reading t's
    frame) agrees with the odometry on where reading t lies from j: rᵀ (Σ + f² I)⁻¹ r ≤ z²
    with r the match's position of t in j's frame less the odometry's (metres), Σ the
    covariance of eq. 2.4 between them (:func:`~fingerprint_slam.sensors.
    relative_position_covariance` of ``sums``, from the (T, 3) ``odometry``), f =
    ``position_floor_m`` and z = ``position_gate`` (always True when it is None).

    After a short travel dead reckoning knows well where the robot is, so a corridor or a
    row of like rooms that matches a place metres off is not the loop; after a long one
    the covariance is wide and the test lets the match decide."""
    if config.position_gate is None:
        return True
    matched = relative_pose(pose, (0.0, 0.0, 0.0))[:2]  # the query in j's frame
    residual = np.subtract(matched, relative_pose(odometry[j], odometry[t])[:2])
    cov = relative_position_covariance(sums, j, t) + config.position_floor_m ** 2 * np.eye(2)
    return bool(residual @ np.linalg.solve(cov, residual) <= config.position_gate ** 2)


class LoopDetections(NamedTuple):
    """Each reading's loop-closure detection (T,): ``score`` the best score (−inf: none)
    and ``best`` the detected earlier reading (−1: none), with the odometric gates
    (:func:`heading_consistent`, :func:`position_consistent`); ``appearance_score`` and
    ``appearance_best`` the same by the match alone."""

    score: np.ndarray
    best: np.ndarray
    appearance_score: np.ndarray
    appearance_best: np.ndarray


def loop_closure_scores(model: PlaceModel, driven: Drive, config: LogConfig,
                        progress: bool = False) -> LoopDetections:
    """Every reading's best match among the readings more than ``loop_gap_m`` of travel
    earlier.

    With a place model that gives verified matches with relative poses (``matches``), the
    detection is the best match that resolves (:func:`resolve_reading`) and, with the
    gates, agrees with the odometry's heading and position; otherwise the reading of the
    best score (no pose to gate: the appearance and gated detections are the same)."""
    nodes = tuple(MapNode(t, d, (d,)) for t, d in enumerate(driven.descriptors))
    views = model.views(TopologicalMap(nodes, (), "readings"), 0)
    travelled, odometry = driven.travelled, driven.odometry
    variance = config.odometry.heading_variance(odometry)
    sums = config.odometry.dead_reckoning(odometry)
    score, appearance_score = np.full(len(driven), -np.inf), np.full(len(driven), -np.inf)
    best, appearance_best = (np.full(len(driven), -1, dtype=np.int64) for _ in range(2))
    matches = getattr(model, "matches", None)
    with log_progress(progress, len(driven), "loop closure") as bar:
        for t, d in enumerate(driven.descriptors):
            bar.update(1)
            allowed = travelled < travelled[t] - config.loop_gap_m
            if not allowed.any():
                continue
            if matches is None:
                scores = np.where(allowed, np.asarray(model.scores(views, d), dtype=float),
                                  -np.inf)
                k = int(np.argmax(scores))
                score[t] = appearance_score[t] = scores[k]
                best[t] = appearance_best[t] = k
                continue
            for j, s, pose in matches(views, d, allowed):
                k = resolve_reading(j, pose, odometry, travelled, allowed, config)
                if k < 0:
                    continue
                if appearance_best[t] < 0:
                    appearance_score[t], appearance_best[t] = s, k
                if (heading_consistent(pose, t, j, odometry, variance, config)
                        and position_consistent(pose, t, j, odometry, sums, config)):
                    score[t], best[t] = s, k
                    break
    return LoopDetections(score, best, appearance_score, appearance_best)


def evaluate_model(path: str | Path, slam: SlamConfig, config: LogConfig,
                   progress: bool = False) -> dict:
    """The figures of one place model on one log (module docstring); the arrays the
    pictures need are under the key ``"arrays"``."""
    model = slam.place.build()
    mapping = slam.mapping
    whole = log_drive(path, model, delta_d=mapping.delta_d, seed=config.seed,
                      odometry=config.odometry, progress=progress)
    if len(whole) < 10:
        raise DomainError(f"{path}: {len(whole)} readings are too few to evaluate")
    k = max(2, min(len(whole) - 2, int(config.split * len(whole))))
    mapped, queries = whole.part(0, k), whole.part(k, len(whole))
    beta = calibrated_sharpness(mapped, model, mapping)
    model = model.with_sharpness(beta)
    topomap, assignment = build_map(mapped.descriptors, mapped.odometry, model, mapping,
                                    true_poses=mapped.true_poses, name=Path(path).name)
    members = _member_xy(topomap, assignment, mapped.true_poses[:, :2])
    confident = slam.localizer.confident

    run, step_ms = _localize(topomap, model, slam, queries)
    counted = localizable(queries.true_poses, mapped.true_poses, config.radius_m, config.heading)
    right = node_is_right(run.best, members, queries.true_poses[:, :2], config.radius_m)
    success, converged = success_after_convergence(right, counted, run.entropy, confident)
    alone = node_is_right(run.scores.argmax(axis=1), members, queries.true_poses[:, :2],
                          config.radius_m)

    # the same readings (sampled on the truth) with other odometry noise
    again = log_drive(path, model, delta_d=mapping.delta_d, seed=config.seed + 1,
                      odometry=config.odometry).part(0, k)
    same_run, _ = _localize(topomap, model, slam, again)
    same_right = node_is_right(same_run.best, members, again.true_poses[:, :2],
                               config.radius_m)
    same, _ = success_after_convergence(same_right, np.ones(len(again), bool),
                                        same_run.entropy, confident)

    detected = loop_closure_scores(model, whole, config, progress)
    matches = true_matches(whole.true_poses, whole.travelled, config.loop_gap_m,
                           config.radius_m, config.heading)
    has_true = np.array([m.size > 0 for m in matches])

    def curve(score, best):
        correct = [b >= 0 and b in m for b, m in zip(best, matches, strict=True)]
        return loop_closure_curve(score, np.array(correct, dtype=bool), has_true)[1:]

    precision, recall = curve(detected.score, detected.best)
    appearance = curve(detected.appearance_score, detected.appearance_best)

    result = None
    if config.loops:
        with log_progress(progress, len(whole), "mapping with loops") as bar:
            result = map_with_loops(whole.descriptors, whole.odometry, model, mapping,
                                    slam.localizer, slam.loops, slam.update,
                                    true_poses=whole.true_poses, name=Path(path).name,
                                    progress=bar)
    false = ([] if result is None else
             false_merges(result.events, result.assignment, whole.true_poses[:, :2],
                          config.false_merge_m))
    travel = queries.travelled
    return {
        "place_model": slam.place.model,
        "readings": len(whole),
        "distance_m": round(float(whole.travelled[-1]), 2),
        "map_readings": k,
        "split_nodes": len(topomap),
        "coverage": float(counted.mean()),
        "chance": 1.0 / len(topomap),
        "success_localizable": success,
        "success_same_half": same,
        "descriptor_only_success": _mean(alone[counted]),
        "unmapped_belief_localizable": _mean(run.unmapped[counted]),
        "unmapped_belief_elsewhere": _mean(run.unmapped[~counted]),
        "converged_at_step": converged,
        "converged_after_m": (round(float(travel[min(converged, len(travel) - 1)]), 2)
                              if converged < len(travel) else None),
        "mean_step_ms": step_ms,
        "sharpness": beta,
        "loop_queries": int(has_true.sum()),
        "loop_recall_at_95": recall_at_precision(precision, recall, 0.95),
        "loop_recall_at_99": recall_at_precision(precision, recall, 0.99),
        "loop_recall_at_100": recall_at_precision(precision, recall, 1.0),
        "loop_recall_at_99_appearance": recall_at_precision(*appearance, 0.99),
        "loop_recall_at_100_appearance": recall_at_precision(*appearance, 1.0),
        "map_nodes": None if result is None else len(result.topomap),
        "loops_closed": None if result is None else len(result.events),
        "false_merges": None if result is None else len(false),
        "false_merge_steps": false,
        "arrays": {"precision": precision, "recall": recall, "result": result,
                   "whole": whole, "queries": queries, "run": run, "right": right,
                   "counted": counted},
    }


def evaluate_log(path: str | Path, out: str | Path, config: LogConfig = LogConfig(),
                 progress: bool = True) -> dict:
    """Evaluate the primary place model and those compared on the log ``path``; writes
    report.json, report.md, config.toml and pictures under ``out`` (created at the end);
    returns the report."""
    from fingerprint_slam.mission.log_report import write_log_report

    path = Path(path)
    if not path.is_file():
        raise DomainError(f"{path}: no such log file")
    by_model = {config.slam.place.model: evaluate_model(path, config.slam, config, progress)}
    for name in config.compare:
        slam = replace(LOG_SLAM[name])
        by_model[name] = evaluate_model(path, slam, config, progress)
    return write_log_report(Path(out), path, config, by_model, config.odometry)
