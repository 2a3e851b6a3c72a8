"""Localization at scale: one step on maps of 1,000 to 100,000 nodes, gated and full.

The map's places are real fingerprints: readings (360° laser and 720 × 60 panorama) along
routes through the built-in office and symmetric worlds and two seeded random offices, one
reading a place.  Node k is one of these places (drawn at random, turned by a random
heading) with three details of its own (a vertical edge or a colour patch at a random
bearing: a poster, a cabinet), so a place recurs across a large map as look-alike places
do in a building, told apart by their details and by the route.  Its edges join
consecutive nodes (the mapping drive, travelled three times) plus a random shortcut for
every fourth node (a loop closure, travelled once): 2.5 neighbours per node on average;
every node has ten members, as in ``benchmarks/slam.py``.  The localizer is the mission's
(``PRESETS["mission"]``: 4 phases, directed, sensor resetting), the place model the
thesis's fingerprints (GA with uncertainty, best rotation, β = 8).

The drive goes along the chain of nodes, 0.15 m a step (the map's Δd: a phase of a stay
advances at most once a step); each step's observation is a second reading of the node's
place, simulated at a pose 5 cm and 3° off with new sensor noise, and its details seen
again 2° off.  Two filters run it from a flat belief: the gated one
(:mod:`fingerprint_slam.slam.gating`, default settings) and the full match.  Printed:

* converged_ms: the median gated step over the drive's steps after convergence; full_ms:
  the median full-match step over the same steps; flat_ms: the median of repeats of the
  gated step from the flat belief (global localization);
* tv: the largest total-variation distance between the two filters' node beliefs over the
  steps after both converged (from the step after which both are confident, entropy under
  the mission's ``confident``, and their most probable node is the true one);
* the kidnapping: after convergence the robot is moved to a node half the map away; the
  steps until the gated belief's most probable node is the true one for three steps (and
  the full match's, beside it);
* memory per node: the bytes of the arrays a localizer holds (encoded views, key index,
  motion states), and the process's resident memory growth while building map and
  localizer;
* the key index: scipy's cKDTree (what the gated search uses) asked for the 64 and the 8192
  nearest keys, against ranking every view by brute force.

    python benchmarks/scale.py --nodes 1000 10000 100000 [--repeats 7] [--plot FILE]

With several sizes a table and a log-log plot of the step times follow; the last lines are
one ``nodes=N converged_ms=… flat_ms=… full_ms=… tv=…`` per size.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
from timing import median_time

from bayesprog.errors import DomainError
from fingerprint_slam import FingerprintModel, Localizer, place_fingerprint
from fingerprint_slam.fingerprint import HUE_LETTERS, Feature, Fingerprint
from fingerprint_slam.mission import PRESETS
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.exploration import region_targets
from fingerprint_slam.sim.generate import random_world
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.planning import Planner, free_space_grid, plan_path, resample_path
from fingerprint_slam.sim.world_file import load_world
from fingerprint_slam.slam.gating import GatingConfig
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap

STEP_M = 0.15
MEMBERS = 10
DRIVE_STEPS = 60
DETAILS = 3
SHORTCUT_EVERY = 4
CHAIN_TRAVERSALS = 3
SHARPNESS = 8.0
#: the issue's bound on the TV distance after convergence
TV_BOUND = 1e-6


def median_ms(fn, repeats: int) -> float:
    return 1e3 * median_time(fn, repeats)


def resident_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def place_readings(per_world: int, rng: np.random.Generator):
    """Two fingerprints of each place: (mapped, revisited), along routes through 4 worlds."""
    worlds = [load_world("office"), load_world("symmetric"), random_world(1), random_world(2)]
    mapped, revisited = [], []
    for world in worlds:
        geometry = compile_world(world)
        space = free_space_grid(world, geometry)
        planner = Planner(space)
        targets = list(region_targets(space).values())
        route: list = []
        for first in range(len(targets)):
            route = [targets[first]]
            for i in rng.permutation(len(targets)):
                if i == first:
                    continue
                try:  # a room behind a closed door is out of reach
                    planner.path(route[-1], targets[i])
                except DomainError:
                    continue
                route.append(targets[i])
                if len(route) == 8:
                    break
            if len(route) >= 4:
                break
        poses = resample_path(plan_path(planner, route), 0.3)
        poses = poses[np.linspace(0, len(poses) - 1, per_world).astype(int)]
        for pose in poses:
            mapped.append(place_fingerprint(simulate_scan(geometry, pose, rng=rng),
                                            render_panorama(geometry, pose, rng=rng)))
            off = pose + np.array([*rng.normal(0.0, 0.05, 2), rng.normal(0.0, 0.05)])
            revisited.append(place_fingerprint(simulate_scan(geometry, off, rng=rng),
                                               render_panorama(geometry, off, rng=rng)))
    return mapped, revisited


def node_details(nodes: int, rng: np.random.Generator) -> list[tuple[Feature, ...]]:
    """What tells look-alike places apart: ``DETAILS`` features of each node (a vertical edge
    or a coloured patch at a random bearing, certainty 0.6–0.9), as a poster or a cabinet."""
    symbols = ["v", *HUE_LETTERS]
    return [tuple(Feature(symbols[int(rng.integers(len(symbols)))],
                          float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(0.6, 0.9)),
                          "camera") for _ in range(DETAILS)) for _ in range(nodes)]


def seen(place: Fingerprint, details: tuple[Feature, ...], turn: float,
         rng: np.random.Generator | None = None) -> Fingerprint:
    """The fingerprint of a place with its details, the robot turned by ``turn`` radians;
    with ``rng`` the details' bearings are jittered by 2° (a second visit)."""
    jitter = np.zeros(len(details)) if rng is None else rng.normal(0.0, np.radians(2.0),
                                                                   len(details))
    extra = [Feature(f.symbol, f.angle + float(j), f.uncertainty, f.sensor)
             for f, j in zip(details, jitter, strict=True)]
    features = sorted((*place.features, *extra), key=lambda f: f.angle)
    return Fingerprint(tuple(features)).rotate(turn)


def build_map(nodes: int, mapped, rng: np.random.Generator):
    """The map of ``nodes`` nodes over the places, the place of each node and its details."""
    place = rng.integers(0, len(mapped), nodes)
    turn = rng.uniform(-np.pi, np.pi, nodes)
    details = node_details(nodes, rng)
    means = [seen(mapped[p], d, t)
             for p, d, t in zip(place.tolist(), details, turn.tolist(), strict=True)]
    out = tuple(MapNode(k, fp, (fp,) * MEMBERS, None, 1, (float(k), 0.0, 0.0))
                for k, fp in enumerate(means))
    chain = {(k, k + 1) for k in range(nodes - 1)}
    pairs = set(chain)
    while len(pairs) < len(chain) + nodes // SHORTCUT_EVERY:
        a, b = np.sort(rng.choice(nodes, 2, replace=False)).tolist()
        pairs.add((a, b))
    # the mapping drive went along the chain; a shortcut is a loop closure, travelled once
    edges = tuple(MapEdge(a, b, float(b - a), 0.0, 0.0, float(b - a),
                          CHAIN_TRAVERSALS if (a, b) in chain else 1) for a, b in sorted(pairs))
    return TopologicalMap(out, edges, "scale benchmark"), place, details


def array_bytes(value, seen=None) -> int:
    """The bytes of the numpy / JAX arrays reachable from ``value`` (each counted once)."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if hasattr(value, "nbytes") and hasattr(value, "shape"):
        return int(value.nbytes)
    if isinstance(value, (list, tuple)):
        return sum(array_bytes(v, seen) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return sum(array_bytes(getattr(value, f.name), seen) for f in dataclasses.fields(value))
    return 0


def drive(nodes: int, start: int, steps: int, kidnap_at: int | None = None):
    """(true node per step, step distances): along the chain from ``start``; at step
    ``kidnap_at`` the robot is put half the map away."""
    extent = MEMBERS * 0.15
    true, travelled, at = [], 0.0, start
    for t in range(steps):
        if t == kidnap_at:
            at, travelled = (at + nodes // 2) % max(nodes - steps, 1), 0.0
        true.append(min(at + int(travelled / extent), nodes - 1))
        travelled += STEP_M
    return np.array(true), [None] + [STEP_M] * (steps - 1)


def run(localizer: Localizer, true, distances, revisited, place, details, rng):
    """The filter along a drive from the flat belief: its steps and each step's seconds."""
    belief = localizer.uniform()
    out, seconds = [], []
    for t, (n, d) in enumerate(zip(true.tolist(), distances, strict=True)):
        fp = seen(revisited[place[n]], details[n], rng.uniform(-np.pi, np.pi), rng)
        start = time.perf_counter()
        res = localizer.step(belief, d, fp, index=t)
        seconds.append(time.perf_counter() - start)
        belief = res.state
        out.append(res)
    return out, np.array(seconds)


def measure(nodes: int, mapped, revisited, repeats: int, seed: int, verbose: bool = False,
            gating: GatingConfig | None = None) -> dict:
    rng = np.random.default_rng(seed)
    before = resident_bytes()
    topomap, place, details = build_map(nodes, mapped, rng)
    model = FingerprintModel(sharpness=SHARPNESS)
    config = dataclasses.replace(PRESETS["mission"].localizer, gating=gating or GatingConfig())
    gated = Localizer(topomap, model, config)
    full = Localizer(topomap, model, dataclasses.replace(config, gating=GatingConfig(exact=True)))
    assert (gated.index is not None) == config.gating.gates(nodes)
    _ = gated.index
    grown = resident_bytes() - before
    confident = config.confident
    held = array_bytes((gated.views, gated.motion)) + (
        0 if gated.index is None else array_bytes((gated.index.keys, gated.index.owner)))

    start = int(rng.integers(0, nodes - DRIVE_STEPS))
    true, distances = drive(nodes, start, DRIVE_STEPS)
    seeds = int(rng.integers(1 << 30))
    g_steps, g_seconds = run(gated, true, distances, revisited, place, details,
                             np.random.default_rng(seeds))
    f_steps, f_seconds = run(full, true, distances, revisited, place, details,
                       np.random.default_rng(seeds))
    located = np.array([g.best == n and f.best == n and max(g.entropy, f.entropy) < confident
                        for g, f, n in zip(g_steps, f_steps, true, strict=True)])
    # converged: both filters are confident and their most probable node is the true one,
    # from then on
    both = np.flatnonzero(np.logical_and.accumulate(located[::-1])[::-1])
    if both.size == 0 or both[0] > DRIVE_STEPS - 10:
        raise SystemExit(f"nodes={nodes}: the drive never converged")
    after = np.arange(both[0], DRIVE_STEPS)
    tvs = np.array([0.5 * float(np.abs(g.belief - f.belief).sum())
                    for g, f in zip(g_steps, f_steps, strict=True)])
    tv = float(tvs[after].max())
    # the least posterior mass any gated step matching ``cap`` nodes can leave unmatched: the
    # full posterior's mass outside its ``cap`` most probable nodes (the nodes an oracle
    # ranking by the exact posterior would match)
    gating_config = config.gating
    cap = min(nodes, gating_config.belief_nodes + gating_config.max_candidates)
    tail = float(max(np.sort(f_steps[t].belief)[:nodes - cap].sum() for t in after))
    # and how many nodes such an oracle must match to leave at most TV_BOUND out
    needed = max(nodes - int(np.searchsorted(np.cumsum(np.sort(f_steps[t].belief)), TV_BOUND,
                                             side="right")) for t in after)
    if verbose:
        for t, (g, f) in enumerate(zip(g_steps, f_steps, strict=True)):
            m = g.match
            print(f"  step {t:2d} true {true[t]} best {g.best}/{f.best} tv {tvs[t]:.1e} "
                  f"matched {nodes if m.nodes is None else len(m.nodes)} spread {m.spread} "
                  f"estimated outside {m.outside:.1e} G_O {m.unmatched_mass:.1e} "
                  f"ms {1e3 * g_seconds[t]:.1f}/{1e3 * f_seconds[t]:.1f}")
    entropy_after = float(np.median([g_steps[t].entropy for t in after]))
    unmatched = max(g_steps[t].match.unmatched_mass for t in after)

    # medians over the steps after convergence, each timed once along the drive
    converged_ms = 1e3 * float(np.median(g_seconds[after]))
    full_ms = 1e3 * float(np.median(f_seconds[after]))
    matched = int(np.median([nodes if g_steps[t].match.nodes is None
                             else len(g_steps[t].match.nodes) for t in after]))
    flat = gated.uniform()
    fp = seen(revisited[place[true[0]]], details[true[0]], 0.3, rng)
    first = gated.step(flat, STEP_M, fp)
    flat_ms = median_ms(lambda: gated.step(flat, STEP_M, fp), repeats)
    matched_flat = nodes if first.match.nodes is None else len(first.match.nodes)

    # the key index: the whole ranking by brute force, against scipy's K-d tree
    index_ms = {}
    if gated.index is not None:
        from scipy.spatial import cKDTree

        key = model.key(fp)
        tree = cKDTree(gated.index.keys)
        def brute():
            d = np.abs(gated.index.keys - key).sum(axis=1)
            return np.argsort(d)

        index_ms = {"brute_order": median_ms(brute, repeats),
                    "kdtree_64": median_ms(lambda: tree.query(key, k=64, p=1), repeats),
                    "kdtree_8192": median_ms(lambda: tree.query(key, k=8192, p=1), repeats)}

    # a kidnapping half the map away, after convergence
    kidnap_at = DRIVE_STEPS // 2
    true_k, dist_k = drive(nodes, start, DRIVE_STEPS, kidnap_at)
    recover = {}
    for name, loc in (("gated", gated), ("full", full)):
        steps, _ = run(loc, true_k, dist_k, revisited, place, details,
                       np.random.default_rng(seeds + 1))
        ok = [steps[t].best == true_k[t] for t in range(kidnap_at, DRIVE_STEPS)]
        recover[name] = next((k + 1 for k in range(len(ok)) if all(ok[k:k + 3])), None)
    return {"nodes": nodes, "states": gated.num_states, "views": len(gated.views.owner) + nodes,
            "converged_ms": converged_ms, "flat_ms": flat_ms, "full_ms": full_ms, "tv": tv,
            "tail": tail, "cap": cap, "needed": needed,
            "converged_at": int(after[0]), "entropy": entropy_after,
            "unmatched_mass": unmatched,
            "matched_converged": matched, "matched_flat": matched_flat,
            "recover_gated": recover["gated"], "recover_full": recover["full"],
            "bytes_per_node": held / nodes, "rss_per_node": grown / nodes,
            "index_ms": index_ms}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["nodes"] for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for key, label in (("full_ms", "full match"), ("flat_ms", "gated, flat belief"),
                       ("converged_ms", "gated, converged")):
        ax.loglog(n, [r[key] for r in rows], "o-", label=label)
    ax.set_xlabel("nodes")
    ax.set_ylabel("one step (ms, median)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[1000])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--places", type=int, default=100, help="places per world")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--verbose", action="store_true", help="print every step of the drive")
    parser.add_argument("--max-candidates", type=int, default=None,
                        help="the gated search's cap (default: GatingConfig's)")
    parser.add_argument("--plot", type=Path, default=None,
                        help="the log-log plot (default: scale.png with several sizes)")
    args = parser.parse_args()
    if any(n < 2 * DRIVE_STEPS for n in args.nodes):
        parser.error(f"--nodes must be at least {2 * DRIVE_STEPS}")
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    mapped, revisited = place_readings(args.places, rng)
    print(f"{len(mapped)} places simulated in {time.perf_counter() - start:.0f} s; "
          f"mean fingerprint length {np.mean([len(f) for f in mapped]):.1f}")
    gating = GatingConfig() if args.max_candidates is None else GatingConfig(
        max_candidates=args.max_candidates)
    rows = [measure(n, mapped, revisited, args.repeats, args.seed + n, args.verbose, gating)
            for n in args.nodes]
    print(f"{'nodes':>7} {'states':>8} {'conv ms':>8} {'flat ms':>8} {'full ms':>8} "
          f"{'matched':>9} {'tv':>9} {'tail':>9} {'G_O':>9} {'H':>5} {'kidnap':>7} "
          f"{'B/node':>7} {'RSS/node':>9}")
    for r in rows:
        kid = f"{r['recover_gated']}/{r['recover_full']}"
        print(f"{r['nodes']:>7} {r['states']:>8} {r['converged_ms']:>8.2f} {r['flat_ms']:>8.2f} "
              f"{r['full_ms']:>8.2f} {r['matched_converged']:>4}/{r['matched_flat']:<4} "
              f"{r['tv']:>9.2e} {r['tail']:>9.2e} {r['unmatched_mass']:>9.2e} "
              f"{r['entropy']:>5.2f} {kid:>7} "
              f"{r['bytes_per_node']:>7.0f} {r['rss_per_node']:>9.0f}")
    print("matched: nodes matched by a converged (median) / a flat gated step; tv: the "
          "largest TV distance between the gated and full beliefs after convergence (both "
          "confident and right from then on); tail: the largest full-posterior mass outside "
          "its (belief_nodes + max_candidates) most probable nodes then, the least a gated step "
          "matching that many nodes can leave out; G_O: the "
          "largest gated mass on unmatched nodes then; H: median entropy (nats) then; kidnap: "
          "steps to recover (most probable node the true one for 3 steps), gated/full; "
          "B/node: localizer arrays per node; RSS/node: resident memory growth per node "
          "(map + localizer)")
    for r in rows:
        print(f"at {r['nodes']} nodes the full posterior puts up to {r['tail']:.2e} outside its "
              f"{r['cap']} most probable nodes; leaving at most {TV_BOUND:.0e} out takes its "
              f"{r['needed']} most probable nodes")
    for r in rows:
        if r["index_ms"]:
            i = r["index_ms"]
            print(f"key index at {r['nodes']} nodes: every view ranked by brute force "
                  f"{i['brute_order']:.2f} ms; cKDTree 64 nearest {i['kdtree_64']:.2f} ms, "
                  f"8192 nearest {i['kdtree_8192']:.2f} ms")
    if len(rows) > 1 or args.plot is not None:
        path = args.plot or Path("scale.png")
        plot(rows, path)
        print(f"plot: {path}")
    for r in rows:
        print(f"nodes={r['nodes']} converged_ms={r['converged_ms']:.2f} flat_ms={r['flat_ms']:.2f} "
              f"full_ms={r['full_ms']:.2f} tv={r['tv']:.2e}")


if __name__ == "__main__":
    main()
