"""Mapping and localization on real CARMEN logs.

The corrected Radish logs carry their pose-corrected trajectory as the laser pose: it is
the ground truth.  :func:`log_drive` samples a log every Δd metres and makes odometry from
the truth with the noise of eq. 2.2 (seeded; these logs carry no raw odometry); the truth
only scores.  :func:`map_log` builds and saves a map from (part of) a log, and
:func:`localize_log` localizes (part of) a log on a saved map.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from bayesprog.errors import DomainError
from fingerprint_slam.experiments.report import markdown_table
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.io.mapfile import save_map
from fingerprint_slam.mission.config import PRESETS, PlaceConfig, SlamConfig
from fingerprint_slam.mission.evaluation import path_scores
from fingerprint_slam.mission.log_metrics import localizable
from fingerprint_slam.mission.report import json_value
from fingerprint_slam.place.model import (
    PlaceModel,
    Reading,
    calibrate_sharpness,
    resolve_place_model,
)
from fingerprint_slam.plots import plot_beliefs, plot_entropy, plot_map, save_figure
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.drive import Drive, odometry_readings
from fingerprint_slam.slam.localizer import Localizer
from fingerprint_slam.slam.loops import map_with_loops
from fingerprint_slam.slam.mapping import (
    DEFAULT_THETA_LASER,
    MappingConfig,
    build_map,
    sample_indices,
)
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = [
    "LOG_LOCALIZER",
    "LOG_SLAM",
    "calibrated_sharpness",
    "localize_log",
    "log_drive",
    "log_progress",
    "map_log",
    "map_model",
]

#: the localizer of the real-log commands: the mission's, with the UNMAPPED motion state
#: (:class:`~fingerprint_slam.slam.motion.MotionConfig`'s ``exit_rate``; left once per
#: 20 m of travel on average, an excursion 10 m long on average): a log's query drive
#: leaves the part of the building the map holds, where the simulator's paths do not.
LOG_LOCALIZER = replace(PRESETS["mission"].localizer,
                        motion=replace(PRESETS["mission"].localizer.motion, exit_rate=0.05,
                                       return_rate=0.1))

#: the SLAM settings of the real-log commands, per place model, with :data:`LOG_LOCALIZER`:
#: the laser submap, whose places are cut by their extent in space (its descriptor changes
#: too little from one reading to the next for θ), and the thesis's fingerprints from the
#: laser alone (θ calibrated on the simulated office with its laser's back half blinded).
#: An off-line map of a log joins the places its drive came within 1.5 m of in the
#: odometric frame: a robot crosses its own path at other angles, and the thesis's chain
#: of consecutive nodes has no edge there.
LOG_SLAM = {
    "laser-submap": SlamConfig(place=PlaceConfig("laser-submap"),
                               mapping=MappingConfig(theta=0.999, join=1.5),
                               localizer=LOG_LOCALIZER),
    "fingerprint": SlamConfig(place=PlaceConfig("fingerprint"),
                              mapping=MappingConfig(theta=DEFAULT_THETA_LASER, join=1.5),
                              localizer=LOG_LOCALIZER),
}


def log_progress(enabled: bool, total: int, desc: str):
    """A progress bar over ``total`` steps (silent when not ``enabled``)."""
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)


def log_drive(path: str | Path, model: PlaceModel, *, start: float = 0.0, stop: float = 1.0,
              delta_d: float = 0.15, seed: int = 0, odometry: Odometry | None = None,
              progress: bool = False) -> Drive:
    """The readings of a CARMEN log as a drive described by ``model``, every Δd metres.

    The part from fraction ``start`` to ``stop`` of the log's scans is used.  The logged
    (pose-corrected) laser poses are the ground truth; the odometry is made from them with
    the noise of eq. 2.2 with ``odometry``'s constants (default :class:`~fingerprint_slam.
    sensors.Odometry`; seeded), since these logs carry no raw odometry.
    """
    if not 0.0 <= start < stop <= 1.0:
        raise DomainError(f"log part [{start}, {stop}] must satisfy 0 <= start < stop <= 1")
    scans = list(read_carmen_scans(path))
    if not scans or any(s.pose is None for s in scans):
        raise DomainError(f"{path}: the log has no laser scans with poses")
    scans = scans[int(start * len(scans)) : max(int(stop * len(scans)), 1)]
    poses = np.array([s.pose for s in scans])
    keep = sample_indices(poses, delta_d)
    scans = [scans[k] for k in keep]
    poses = poses[keep]
    rng = np.random.default_rng(seed)
    odo = odometry_readings(poses, Odometry() if odometry is None else odometry, rng)
    descriptors, ms = [], []
    state = model.start()
    with log_progress(progress, len(scans), "describing") as bar:
        for scan, pose in zip(scans, odo, strict=True):
            t0 = time.perf_counter()
            state, descriptor = model.describe(state, Reading(scan, None, pose))
            descriptors.append(descriptor)
            ms.append(1e3 * (time.perf_counter() - t0))
            bar.update(1)
    return Drive(poses, odo, (None,) * len(scans), tuple(descriptors), (), np.array(ms))


def calibrated_sharpness(d: Drive, model: PlaceModel, mapping: MappingConfig) -> float:
    """β calibrated on the map built off-line from the drive's own readings (scores
    against the nodes' summaries alone, :func:`~fingerprint_slam.place.model.
    calibrate_sharpness`)."""
    offline, assignment = build_map(d.descriptors, d.odometry, model, mapping)
    views = model.views(offline, 0)
    scores = np.stack([model.scores(views, x) for x in d.descriptors])
    return calibrate_sharpness(scores, np.array([offline.index(int(i)) for i in assignment]))


def map_model(topomap: TopologicalMap) -> PlaceModel:
    """The place model a saved map was built with (its meta), with its calibrated β."""
    model = resolve_place_model(topomap.meta.get("place_model", "fingerprint"),
                                topomap.meta.get("place_options", {}))
    return model.with_sharpness(float(topomap.meta.get("sharpness", model.sharpness)))


def map_log(path: str | Path, out: str | Path, *, slam: SlamConfig = LOG_SLAM["laser-submap"],
            start: float = 0.0, stop: float = 1.0, seed: int = 0, loops: bool = False,
            progress: bool = True) -> dict:
    """Build a map from (part of) a CARMEN log and save it to ``out``.

    Off-line mapping by default, as the paper built its maps; ``loops=True`` runs the
    mapping with loop closing (:func:`~fingerprint_slam.slam.loops.map_with_loops`).  β is
    calibrated on the map built off-line from the same readings.  Returns a summary.
    """
    model = slam.place.build()
    mapping = slam.mapping
    d = log_drive(path, model, start=start, stop=stop, delta_d=mapping.delta_d, seed=seed,
                  progress=progress)
    beta = calibrated_sharpness(d, model, mapping)
    model = model.with_sharpness(beta)
    closed = 0
    if loops:
        with log_progress(progress, len(d), "mapping") as bar:
            result = map_with_loops(d.descriptors, d.odometry, model, mapping, slam.localizer,
                                    slam.loops, slam.update, true_poses=d.true_poses,
                                    name=Path(path).name, progress=bar)
        topomap, closed = result.topomap, len(result.events)
    else:
        topomap, _ = build_map(d.descriptors, d.odometry, model, mapping,
                               true_poses=d.true_poses, name=Path(path).name)
    topomap = topomap.with_meta(source=str(path), part=[start, stop], theta=mapping.theta,
                                sharpness=beta, delta_d=mapping.delta_d, loops=loops,
                                place_model=slam.place.model,
                                place_options=dict(slam.place.options))
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    save_map(topomap, out)
    ax = plot_map(topomap, path=d.true_poses,
                  title=f"{len(topomap)} nodes ({slam.place.model}) over the logged trajectory")
    ax.set(xlabel="x (m)", ylabel="y (m)")
    save_figure(ax.figure, Path(out).with_suffix(".png"))
    return {"log": str(path), "part": [start, stop], "readings": len(d),
            "distance_m": round(float(d.travelled[-1]), 2), "nodes": len(topomap),
            "edges": len(topomap.edges), "loops_closed": closed, "theta": mapping.theta,
            "sharpness": beta, "map": str(out)}


def localize_log(path: str | Path, topomap: TopologicalMap, out: str | Path, *,
                 slam: SlamConfig = LOG_SLAM["laser-submap"], start: float = 0.0,
                 stop: float = 1.0,
                 seed: int = 1, progress: bool = True) -> dict:
    """Localize (part of) a CARMEN log on a saved map, globally from a uniform belief.

    Ground truth: the map node whose true pose (the mean logged pose of its readings) is
    nearest to the logged pose.  Success is counted after convergence (entropy under the
    confidence level); chance is 1 / nodes, coverage the share of steps within 1.5 m and
    45° of a node's true pose; ``mean_unmapped_belief`` the localizer's mean P(UNMAPPED)
    (:class:`~fingerprint_slam.slam.motion.MotionConfig`'s ``exit_rate``).  A map of a
    simulated world is refused, one of another log warned about.  Writes
    ``out``/report.json, report.md and the pictures.
    """
    if "world" in topomap.meta:
        raise DomainError(f"map {topomap.name!r} was built in the simulated world "
                          f"{topomap.meta['world']!r}; {Path(path).name} is a real log")
    source = topomap.meta.get("source")
    if source is not None and Path(str(source)).name != Path(path).name:
        warnings.warn(f"map {topomap.name!r} was built from {Path(str(source)).name}, not from "
                      f"{Path(path).name}: the two must be logs of one building", stacklevel=2)
    model = map_model(topomap)
    delta_d = float(topomap.meta.get("delta_d", slam.mapping.delta_d))
    truth_xy = topomap.true_poses()[:, :2]
    if np.isnan(truth_xy).any():
        raise DomainError(f"map {topomap.name!r} has nodes without a true pose: no ground truth")
    d = log_drive(path, model, start=start, stop=stop, delta_d=delta_d, seed=seed,
                  progress=progress)
    localizer = Localizer(topomap, model, slam.localizer)
    t0 = time.perf_counter()
    run = localizer.run(list(d.steps), d.descriptors)
    step_ms = 1e3 * (time.perf_counter() - t0) / len(d)
    truth = np.array([int(np.argmin(np.hypot(*(truth_xy - p).T))) for p in d.true_poses[:, :2]])
    places = np.zeros((len(d), len(topomap)), dtype=bool)
    places[np.arange(len(d)), truth] = True
    rec = {"best": run.best, "entropy": run.entropy, "ga_best": run.scores.argmax(axis=1),
           "truth": truth, "places": places, "updates": 0}
    confident = slam.localizer.confident
    score = path_scores(rec, (), confident, 0)
    node_poses = topomap.true_poses()
    report = {
        "log": str(path), "part": [start, stop], "map": topomap.name, "nodes": len(topomap),
        "map_source": source, "readings": len(d),
        "distance_m": round(float(d.travelled[-1]), 2),
        "chance": 1.0 / len(topomap),
        "coverage": float(localizable(d.true_poses, node_poses, 1.5, np.pi / 4).mean()),
        "converged_at": score["converged_at"],
        "localization_success": score["correct"] / max(1, score["counted"]),
        "ga_only_success": score["ga_correct"] / max(1, score["steps"]),
        "mean_unmapped_belief": float(np.mean(run.unmapped)),
        "mean_step_ms": float(np.mean(d.extract_ms) + step_ms),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "report.json",
                      json.dumps(report, indent=1, default=json_value) + "\n")
    atomic_write_text(out / "report.md", "\n".join([
        f"# Localization of the log `{Path(path).name}` on the map of "
        f"`{Path(str(source)).name if source else topomap.name}` ({len(topomap)} nodes)", "",
        markdown_table(("", "value"), tuple((k, v) for k, v in report.items())), "",
        "Ground truth: the map node nearest to the logged pose; success counted from the "
        f"first step whose entropy is under {confident} nats; chance 1 / nodes; coverage: "
        "the steps within 1.5 m and 45° of a node's true pose.", "", "![belief](belief.png)",
        "", "![entropy](entropy.png)", ""]))
    save_figure(plot_beliefs(run.beliefs, truth).figure, out / "belief.png")
    save_figure(plot_entropy(run.entropy, threshold=confident).figure, out / "entropy.png")
    return report
