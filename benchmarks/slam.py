"""One localization step on a 1,000-node map: ours against a Biopython + numpy reference.

A step is what the robot does with each new reading (acceptance: at most 40 ms on the
2-core CPU): the fingerprint from a 360° laser scan and a 720 × 60 panorama (corners,
vertical edges, colour patches), its best-rotation global alignment with uncertainty
against the views of all 1,000 nodes (each node's mean fingerprint and its exemplars: 4
members per node at this size, the fingerprint model's ``max_views``), and the POMDP belief
update with the mission's localizer (``PRESETS["mission"]``: every node's stay in 4 phases
and the neighbour it was entered from, so 8 states per edge, and sensor resetting; sparse
transition, kidnap mass, entropy of the node belief), run by the engine's filter of the
localization program.  The map's mean
fingerprints are real ones: the readings of a drive through the built-in office world (and
their turned copies up to 1,000); its edges join consecutive readings plus random
shortcuts, four neighbours per node on average.

The reference does the same step with Biopython's PairwiseAligner for the matching
(plain costs: Biopython has no per-feature weights; every rotation of the observation
against every view of every node, the best view per node, which is the same number of
alignments) and a dense numpy belief update over the nodes (the thesis's one state per
node: a dense matrix over the mission's 16,000 motion states would not fit in memory); its
best-rotation costs are checked against
our kernel's with the same plain costs first.  Medians of repeats; the ratios are the last lines.

    python benchmarks/slam.py [--repeats 7]
"""

from __future__ import annotations

import argparse

import numpy as np
from Bio import Align
from Bio.Align import substitution_matrices
from timing import median_time

from fingerprint_slam import CostModel, FingerprintModel, Localizer, place_fingerprint
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.fingerprint import SYMBOLS
from fingerprint_slam.mission import PRESETS
from fingerprint_slam.place.fingerprint_model import node_views
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.exploration import region_targets
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.planning import Planner, free_space_grid, plan_path, resample_path
from fingerprint_slam.sim.world_file import load_world
from fingerprint_slam.slam.motion import node_motion
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap

NODES = 1000
READINGS = 250


def median_ms(fn, repeats: int) -> float:
    return 1e3 * median_time(fn, repeats)


def office_readings(count: int):
    world = load_world("office")
    geometry = compile_world(world)
    space = free_space_grid(world, geometry)
    targets = region_targets(space)
    names = ["corridor-a-west", "office-2", "corridor-a-east", "hall-east", "corridor-c-east"]
    poses = resample_path(plan_path(Planner(space), [targets[n] for n in names]), 0.3)
    rng = np.random.default_rng(0)
    poses = poses[np.linspace(0, len(poses) - 1, count).astype(int)]
    return [(simulate_scan(geometry, p, rng=rng), render_panorama(geometry, p, rng=rng))
            for p in poses]


def thousand_node_map(fingerprints, rng) -> TopologicalMap:
    means = [fingerprints[k % len(fingerprints)].rotate(rng.uniform(-np.pi, np.pi))
             for k in range(NODES)]
    nodes = tuple(MapNode(k, fp, (fp,) * 10, None, 1, (float(k), 0.0, 0.0))
                  for k, fp in enumerate(means))
    pairs = {(k, k + 1) for k in range(NODES - 1)}
    while len(pairs) < 2 * NODES:
        a, b = sorted(rng.choice(NODES, 2, replace=False).tolist())
        pairs.add((a, b))
    edges = tuple(MapEdge(a, b, float(b - a), 0.0, 0.0, float(b - a)) for a, b in sorted(pairs))
    return TopologicalMap(nodes, edges, "benchmark")


def biopython_best_rotation(aligner, observed: str, references: list[str]) -> np.ndarray:
    rotations = [observed[r:] + observed[:r] for r in range(len(observed))]
    return np.array([min(-aligner.score(r, ref) for r in rotations) for ref in references])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(1)

    readings = office_readings(READINGS)
    fingerprints = [place_fingerprint(scan, image) for scan, image in readings]
    topomap = thousand_node_map(fingerprints, rng)
    model = FingerprintModel(sharpness=8.0)
    localizer = Localizer(topomap, model, PRESETS["mission"].localizer)
    scan, image = readings[READINGS // 3]
    observed = place_fingerprint(scan, image)
    belief = localizer.uniform()
    localizer.step(belief, 0.15, observed)  # compile once

    def step():
        fp = place_fingerprint(scan, image)
        return localizer.step(belief, 0.15, fp)

    extract_ms = median_ms(lambda: place_fingerprint(scan, image), args.repeats)
    match_ms = median_ms(lambda: localizer.scores(observed), args.repeats)
    step_ms = median_ms(step, args.repeats)
    update_ms = median_ms(lambda: localizer.step(belief, 0.15, None), args.repeats)

    # the reference: Biopython matching (plain costs) and a dense numpy update
    plain = CostModel.plain()
    alphabet = "".join(SYMBOLS)
    matrix = substitution_matrices.Array(alphabet=alphabet, dims=2, data=-plain.matrix())
    aligner = Align.PairwiseAligner(mode="global", substitution_matrix=matrix,
                                    open_gap_score=-0.6, extend_gap_score=-0.6)
    exemplars, owner = node_views(topomap, model.exemplars_for(NODES))
    views = [*topomap.means, *exemplars]
    owner = np.concatenate([np.arange(NODES), owner])
    references = [str(v) for v in views]

    def per_node(costs):
        best = np.full(NODES, np.inf)
        np.minimum.at(best, owner, costs)
        return best

    ours_plain = per_node(best_rotation(observed, views, plain)[0])
    peer = per_node(biopython_best_rotation(aligner, str(observed), references))
    if not np.allclose(peer, ours_plain, atol=1e-9):
        raise SystemExit("Biopython and our kernel disagree on the best-rotation costs")
    dense = node_motion(topomap).matrix(0.15)

    node_belief = np.full(NODES, 1.0 / NODES)

    def numpy_update(costs):
        predicted = node_belief @ dense
        posterior = predicted * (1.0 + costs) ** -8.0
        posterior /= posterior.sum()
        return posterior, -np.sum(posterior * np.log(posterior))

    def reference_step():
        fp = place_fingerprint(scan, image)
        return numpy_update(per_node(biopython_best_rotation(aligner, str(fp), references)))

    peer_match_ms = median_ms(
        lambda: per_node(biopython_best_rotation(aligner, str(observed), references)),
        max(1, args.repeats // 2))
    peer_update_ms = median_ms(lambda: numpy_update(ours_plain), args.repeats)
    peer_step_ms = median_ms(reference_step, max(1, args.repeats // 2))

    print(f"map: {NODES} nodes, {len(topomap.edges)} edges, {len(views)} views, "
          f"{localizer.num_states} motion states; observed "
          f"fingerprint of {len(observed)} features, mean length "
          f"{np.mean([len(m) for m in topomap.means]):.1f}")
    print(f"fingerprint extraction (scan + panorama): {extract_ms:8.2f} ms")
    print(f"matching, ours (numba, uncertainty costs): {match_ms:8.2f} ms")
    print(f"belief update, ours (sparse, JAX):        {update_ms:8.2f} ms")
    print(f"matching, Biopython (plain costs):         {peer_match_ms:8.2f} ms")
    print(f"belief update, dense numpy:                {peer_update_ms:8.2f} ms")
    print(f"one localization step, ours:               {step_ms:8.2f} ms (target <= 40 ms)")
    print(f"one localization step, reference:          {peer_step_ms:8.2f} ms")
    print(f"ratio matching Biopython / ours: {peer_match_ms / match_ms:.1f}")
    print(f"ratio step reference / ours: {peer_step_ms / step_ms:.1f}")


if __name__ == "__main__":
    main()
