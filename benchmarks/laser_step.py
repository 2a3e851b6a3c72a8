"""One localization step of the laser-submap place model on a 1,000-node map, against a
plain numpy/scipy reference of the same step.

A step is what the robot does with each new scan: the submap update and the descriptor
(:meth:`LaserSubmapModel.describe`), the candidates (the best views by descriptor), their
verification by scan matching, and the POMDP belief update with the real-log localizer
(``LOG_LOCALIZER``: 4 phases of the stay in each node and the neighbour it was entered
from, the UNMAPPED state, sensor resetting), run by the engine's filter of the localization
program
(:meth:`Localizer.step`).  The map's nodes are made of real readings of freiburg-079
(its off-line map, its nodes copied up to 1,000, each copy a place of its own) with 4
exemplars per node (``max_views``); its edges join consecutive nodes plus random
shortcuts.

The reference does the same work in plain numpy/scipy (``benchmarks/laser_retrieval.py``'s
``ref_step``: vectorised splatting, ray marching and exhaustive search over the same pose
grid, the same candidates, each scored with the position term of its match) and a dense
numpy belief update over the nodes and UNMAPPED;
both are timed
on the same scans in the same run, medians of repeats, the ratio last.

    python benchmarks/laser_step.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import laser_retrieval as LR

from fingerprint_slam.mission import LOG_LOCALIZER, log_drive
from fingerprint_slam.place import Reading
from fingerprint_slam.place.laser_model import LaserSubmapModel
from fingerprint_slam.slam import Localizer, MappingConfig, build_map
from fingerprint_slam.slam.motion import MotionConfig, node_motion
from fingerprint_slam.slam.topomap import MapEdge, TopologicalMap

NODES = 1000
LOG = LR.DATA / "freiburg-079-corrected.log.gz"


def thousand_node_map(base: TopologicalMap, rng: np.random.Generator) -> TopologicalMap:
    from dataclasses import replace

    nodes = tuple(replace(base.nodes[k % len(base)], id=k, pose=(float(k), 0.0, 0.0))
                  for k in range(NODES))
    pairs = {(k, k + 1) for k in range(NODES - 1)}
    while len(pairs) < 2 * NODES:
        a, b = sorted(rng.choice(NODES, 2, replace=False).tolist())
        pairs.add((a, b))
    edges = tuple(MapEdge(a, b, float(b - a), 0.0, 0.0, float(b - a)) for a, b in sorted(pairs))
    return TopologicalMap(nodes, edges, "benchmark", {"delta_d": 0.15})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    model = LaserSubmapModel(sharpness=2.0)
    config = model.submap
    drive = log_drive(LOG, model, seed=0)
    base, _ = build_map(drive.descriptors, drive.odometry, model, MappingConfig(theta=0.999))
    topomap = thousand_node_map(base, rng)
    localizer = Localizer(topomap, model, LOG_LOCALIZER)
    belief = localizer.uniform()
    bank = localizer.views.bank
    motion = LOG_LOCALIZER.motion
    dense = node_motion(topomap, MotionConfig(exit_rate=motion.exit_rate,
                                              return_rate=motion.return_rate)).matrix(0.15)
    node_belief = np.append(np.full(NODES, 1.0 / NODES), 0.0)

    # scans and the submaps before them, replayed from the log
    scans = [s for s in LR.read_carmen_scans(LOG)]
    keep = LR.sample_indices(np.array([s.pose for s in scans]), 0.15)
    scans = [scans[k] for k in keep]
    states, state = [], model.start()
    for scan, pose in zip(scans, drive.odometry, strict=True):
        states.append(state)
        state, _ = model.describe(state, Reading(scan, None, pose))
    steps = list(range(len(scans) - args.repeats, len(scans)))

    def ours(i):
        _, reading = model.describe(states[i], Reading(scans[i], None, drive.odometry[i]))
        return localizer.step(belief, 0.15, reading)

    def reference(i):
        scores = np.full(NODES, model.floor_score)
        for support, j, (dx, dy) in LR.ref_step(states[i], scans[i], drive.odometry[i], bank,
                                                config, every=True):
            placed = -(1 - max(support, 0.0)) / config.match_scale
            if model.position_sigma_m > 0:
                placed -= 0.5 * (dx * dx + dy * dy) / model.position_sigma_m ** 2
            k = localizer.views.owner[j]
            scores[k] = max(scores[k], placed)
        scores = np.append(scores, model.reference_score)
        posterior = (node_belief @ dense) * np.exp(model.sharpness * (scores - scores.max()))
        return posterior / posterior.sum()

    ours(steps[0])  # compile once
    timed = {"ours": [], "reference": []}
    cpu = {"ours": [], "reference": []}
    for i in steps:
        for name, fn in (("ours", ours), ("reference", reference)):
            t0, c0 = time.perf_counter(), time.process_time()
            fn(i)
            timed[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    ms = {k: 1e3 * statistics.median(v) for k, v in timed.items()}
    cpu_ms = {k: 1e3 * statistics.median(v) for k, v in cpu.items()}
    print(f"map: {NODES} nodes, {len(topomap.edges)} edges, {localizer.views.owner.size} views, "
          f"{localizer.num_states} motion states; {len(steps)} scans of freiburg-079")
    print(f"one step, ours:      {ms['ours']:7.1f} ms wall, {cpu_ms['ours']:7.1f} ms CPU "
          "(target <= 40 ms)")
    print(f"one step, reference: {ms['reference']:7.1f} ms wall, {cpu_ms['reference']:7.1f} ms CPU")
    print(f"ratio step reference / ours (CPU): {cpu_ms['reference'] / cpu_ms['ours']:.1f}")


if __name__ == "__main__":
    main()
