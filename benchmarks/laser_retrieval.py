"""Laser-submap place recognition on the real CARMEN logs (place model ``laser-submap``).

Each log is sampled every 0.15 m of travel as the pipeline does (``mapping.sample_indices``
on the logged poses, as ``mission.log_drive``); odometry is made from the logged
(pose-corrected, ground-truth) poses with the noise of eq. 2.2 (``odometry_readings`` with
``Odometry()`` and a seeded generator) and the submaps are built from it.  The truth only
scores.  All figures use the same :class:`SubmapConfig` defaults on every log.

* Map / query split: the first half of the readings maps, the second half queries.  A
  query is localizable when a mapped reading lies within 1 m and 45° of it; on those,
  "right" means the returned mapped reading lies within 1 m of the query's true position.
  Reported: coverage, chance (the mean fraction of mapped readings within 1 m), top-1 and
  top-10 by descriptor, top-1 after scan-matching re-ranking of the top k, and top-1 after
  place resolution (below).
* All-vs-all loop closure: every reading queries the readings more than 10 m of odometric
  travel earlier; a true pair lies within 1 m and 45°.  The detection is the best
  candidate by the final score; precision-recall over the score threshold, recall =
  true detections / queries that have a true pair.
* Place resolution: the verified pose of a candidate j gives the query's pose in j's
  frame; among the allowed readings within ±3 m of odometric travel of j, the one whose
  odometric pose relative to j is nearest to it with a heading within 40° is returned when
  that estimated distance is below 0.9 m, else the candidate is passed over (the next
  verified one is tried).  Only odometry and the match are used.
* Time of one query step (submap push, descriptor, query images, candidates, verification)
  against a bank of 1,000 stored descriptors, median over repeats, for the library (numba
  kernels, branch and bound) and for a plain numpy/scipy reference of the same work
  (vectorised splatting, ray marching and exhaustive search over the same pose grid).

    python benchmarks/laser_retrieval.py [--log PATH ...] [--seed 0] [--repeats 40]

Without --log: freiburg-079 and intel, then three other logs with the same defaults.  The
last lines are the figures per log and the time ratio.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.place import laser_submap as LS
from fingerprint_slam.place import submap_match as SM
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.drive import odometry_readings
from fingerprint_slam.slam.mapping import sample_indices

DATA = Path(__file__).resolve().parent.parent.parent / "shared/data/carmen"
MAIN_LOGS = ("freiburg-079", "intel")
OTHER_LOGS = ("aces", "csail", "freiburg-101", "fhw", "orebro")
PLACE_M, PLACE_RAD, GAP_M = 1.0, math.radians(45.0), 10.0
RESOLVE_M, RESOLVE_RAD, RESOLVE_REACH_M = 0.9, math.radians(40.0), 3.0


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class Log(NamedTuple):
    name: str
    scans: list
    truth: np.ndarray      # (T, 3)
    odometry: np.ndarray   # (T, 3)
    travel: np.ndarray     # (T,) odometric metres
    states: list
    descriptors: list
    images: list           # (A, R, S) per reading


def prepare(path: Path, config: LS.SubmapConfig, seed: int) -> Log:
    scans = list(read_carmen_scans(path))
    truth = np.array([s.pose for s in scans])
    keep = sample_indices(truth, 0.15)
    scans, truth = [scans[k] for k in keep], truth[keep]
    odometry = odometry_readings(truth, Odometry(), np.random.default_rng(seed))
    travel = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(odometry[:, :2], axis=0).T))])
    state = LS.submap_start(config)
    states, descriptors, images = [], [], []
    for scan, pose in zip(scans, odometry, strict=True):
        state = LS.submap_push(state, scan, pose, config)
        points = LS.submap_points(state, config)
        states.append(state)
        descriptors.append(LS.submap_descriptor(points, config))
        images.append(LS.query_images(points, config))
    name = path.name.replace("-corrected.log.gz", "")
    return Log(name, scans, truth, odometry, travel, states, descriptors, images)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Poses b (..., 3) in the frames of a (..., 3)."""
    d = b[..., :2] - a[..., :2]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1],
                     wrap(b[..., 2] - a[..., 2])], axis=-1)


def resolve(log: Log, j: int, pose: np.ndarray, allowed: np.ndarray) -> int:
    """Place resolution of candidate j matched at ``pose`` (j in the query's frame): the
    allowed reading near j nearest to the query by odometry, or −1."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    query_in_j = np.array([-(c * pose[0] + s * pose[1]), -(-s * pose[0] + c * pose[1]),
                           -pose[2]])
    near = np.flatnonzero(allowed & (np.abs(log.travel - log.travel[j]) <= RESOLVE_REACH_M))
    rel = relative(log.odometry[j], log.odometry[near])
    dist = np.hypot(rel[:, 0] - query_in_j[0], rel[:, 1] - query_in_j[1])
    dist[np.abs(wrap(rel[:, 2] - query_in_j[2])) > RESOLVE_RAD] = np.inf
    k = int(np.argmin(dist)) if near.size else -1
    return int(near[k]) if k >= 0 and dist[k] <= RESOLVE_M else -1


class Answer(NamedTuple):
    by_descriptor: np.ndarray   # (k,) readings, best first
    descriptor_score: float     # score of the best by descriptor
    verified: LS.Verification
    resolved: int               # the resolved reading, −1 if none
    score: float                # the final score of the resolved detection (−inf if none)


def ask(log: Log, bank: LS.DescriptorBank, grids: dict, i: int, allowed: np.ndarray,
        config: LS.SubmapConfig) -> Answer:
    index, scores, guesses = LS.retrieve(log.images[i], bank, config, allowed)
    if i not in grids:
        grids[i] = LS.query_grid(log.states[i], config)
    verified = LS.verify(grids[i], bank, index, guesses, config)
    for j, pose, support in zip(verified.index, verified.poses, verified.support,
                                strict=True):
        if support <= 0:
            break
        k = resolve(log, int(j), pose, allowed)
        if k >= 0:
            return Answer(index, float(scores[0]) if scores.size else -np.inf, verified, k,
                          float(support))
    return Answer(index, float(scores[0]) if scores.size else -np.inf, verified, -1, -np.inf)


def truth_tables(log: Log):
    xy, th = log.truth[:, :2], log.truth[:, 2]
    dist = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    near = dist <= PLACE_M
    same = near & (np.abs(wrap(th[:, None] - th[None, :])) <= PLACE_RAD)
    return near, same


def recall_at(scores: np.ndarray, correct: np.ndarray, positives: int, precision: float):
    order = np.argsort(-scores, kind="stable")
    tp = np.cumsum(correct[order])
    fp = np.cumsum(~correct[order])
    finite = np.isfinite(scores[order])
    ok = (tp / np.maximum(tp + fp, 1) >= precision) & finite
    return float(np.max(tp[ok]) / positives) if ok.any() and positives else 0.0


def evaluate(log: Log, config: LS.SubmapConfig) -> dict:
    near, same = truth_tables(log)
    n = len(log.descriptors)
    bank = LS.descriptor_bank(log.descriptors, config)
    grids: dict = {}
    half = n // 2
    mapped = np.arange(n) < half
    queries = [i for i in range(half, n) if same[i, :half].any()]
    top1 = top10 = ranked = resolved = 0
    chance = 0.0
    for i in queries:
        a = ask(log, bank, grids, i, mapped, config)
        top1 += near[i, a.by_descriptor[0]]
        top10 += near[i, a.by_descriptor[:10]].any()
        ranked += near[i, a.verified.index[0]]
        resolved += a.resolved >= 0 and near[i, a.resolved]
        chance += near[i, :half].mean()
    m = max(len(queries), 1)
    out = dict(readings=n, coverage=len(queries) / max(n - half, 1), chance=chance / m,
               top1=top1 / m, top10=top10 / m, reranked=ranked / m, resolved=resolved / m)
    final, final_ok, desc, desc_ok, positives = [], [], [], [], 0
    for i in range(n):
        allowed = log.travel < log.travel[i] - GAP_M
        if not allowed.any():
            continue
        positives += bool(same[i, allowed].any())
        a = ask(log, bank, grids, i, allowed, config)
        desc.append(a.descriptor_score)
        desc_ok.append(bool(same[i, a.by_descriptor[0]]))
        final.append(a.score)
        final_ok.append(a.resolved >= 0 and bool(same[i, a.resolved]))
    final, final_ok = np.array(final), np.array(final_ok)
    desc, desc_ok = np.array(desc), np.array(desc_ok)
    out.update(loop_queries=len(final), positives=positives,
               desc_r99=recall_at(desc, desc_ok, positives, 0.99),
               desc_r100=recall_at(desc, desc_ok, positives, 1.0),
               r95=recall_at(final, final_ok, positives, 0.95),
               r99=recall_at(final, final_ok, positives, 0.99),
               r100=recall_at(final, final_ok, positives, 1.0))
    return out


# --------------------------------------------------------------------------- reference


def ref_polar(points: np.ndarray, config: LS.SubmapConfig) -> np.ndarray:
    r = np.hypot(points[:, 0], points[:, 1])
    phi = np.mod(np.arctan2(points[:, 1], points[:, 0]), 2 * np.pi)
    keep = r < config.radius_m
    i = np.minimum((r[keep] / config.radius_m * config.rings).astype(int), config.rings - 1)
    j = np.minimum((phi[keep] / (2 * np.pi) * config.sectors).astype(int), config.sectors - 1)
    image = np.zeros((config.rings, config.sectors), np.float32)
    image[i, j] = 1.0
    return image


def ref_splat(points, x0, y0, res, rows, cols, sigma):
    grid = np.zeros((rows, cols), np.float32)
    reach = math.ceil(3.0 * sigma / res)
    fx = (points[:, 0] - x0) / res - 0.5
    fy = (points[:, 1] - y0) / res - 0.5
    cj, ci = np.floor(fx + 0.5).astype(int), np.floor(fy + 0.5).astype(int)
    for di in range(-reach, reach + 1):
        for dj in range(-reach, reach + 1):
            i, j = ci + di, cj + dj
            v = np.exp(-(((j - fx) * res) ** 2 + ((i - fy) * res) ** 2) / (2 * sigma ** 2))
            ok = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
            np.maximum.at(grid, (i[ok], j[ok]), v[ok].astype(np.float32))
    return grid


def ref_free(rows, cols, origins, points, owner, x0, y0, res, margin):
    free = np.zeros((rows, cols), np.float32)
    o = origins[owner]
    d = points - o
    length = np.hypot(d[:, 0], d[:, 1])
    span = length - margin
    t = np.arange(int(np.ceil(max(span.max(initial=0.0), 0.0) / res)) + 1) * res
    ok = (t[None, :] <= span[:, None]) & (span[:, None] > 0)
    unit = d / np.maximum(length, 1e-12)[:, None]
    x = o[:, :1] + unit[:, :1] * t[None, :]
    y = o[:, 1:] + unit[:, 1:] * t[None, :]
    j = np.floor((x - x0) / res).astype(int)
    i = np.floor((y - y0) / res).astype(int)
    ok &= (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    free[i[ok], j[ok]] = 1.0
    return free


def ref_grid(state: LS.SubmapState, config: LS.SubmapConfig):
    """The query's fields as :func:`LS.query_grid` computes them, in plain numpy."""
    c, s = math.cos(state.pose[2]), math.sin(state.pose[2])

    def local(p):
        d = p - state.pose[:2]
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    points = local(np.concatenate(state.chunks))
    owner = np.repeat(np.arange(len(state.chunks)), [k.shape[0] for k in state.chunks])
    origins = local(np.stack(state.origins))
    keep = np.hypot(points[:, 0], points[:, 1]) < config.match_radius_m
    points, owner = points[keep], owner[keep]
    centroids = SM.voxel_centroids(points, config.voxel_m)
    fine, factor = config.match_resolution_m, config.coarse_factor
    coarse = fine * factor
    extent = np.concatenate([centroids, origins])
    margin = 3.0 * max(config.coarse_sigma_m, config.match_sigma_m) + (
        (1 << config.levels) + 2) * coarse
    low = extent.min(axis=0) - margin
    shape = np.ceil((extent.max(axis=0) + margin - low) / coarse).astype(int)
    rows, cols = int(shape[1]), int(shape[0])
    fields = []
    for res, sigma, n in ((coarse, config.coarse_sigma_m, 1), (fine, config.match_sigma_m,
                                                                factor)):
        g = ref_splat(centroids, low[0], low[1], res, rows * n, cols * n, sigma)
        g[g < 0.05] = 0.0
        fields.append(g)
    free = ref_free(rows, cols, origins, points, owner, low[0], low[1], coarse,
                    config.free_margin_m)
    fields[0] = np.where(fields[0] > 0, fields[0], -config.free_penalty * free)
    free = np.repeat(np.repeat(free, factor, axis=0), factor, axis=1)
    fields[1] = np.where(fields[1] > 0, fields[1], -config.free_penalty * free)
    newest = (SM.voxel_centroids(points[owner == len(state.chunks) - 1], config.voxel_m)
              if config.newest_power > 0 else np.zeros((0, 2)))
    return fields[0], fields[1], float(low[0]), float(low[1]), centroids, newest


def ref_search(field, points, thetas, dx, dy, x0, y0, res, window):
    """Exhaustive best (rotation, ox, oy) of the mean field value over the points."""
    rows, cols = field.shape
    padded = np.pad(field, 1)  # index −1 and rows/cols read 0
    offsets = np.arange(-window, window + 1)
    best = (-np.inf, 0, 0, 0)
    for r, theta in enumerate(thetas):
        c, s = math.cos(theta), math.sin(theta)
        x = c * points[:, 0] - s * points[:, 1] + dx
        y = s * points[:, 0] + c * points[:, 1] + dy
        j = np.floor((x - x0) / res).astype(int)[:, None] + offsets[None, :]
        i = np.floor((y - y0) / res).astype(int)[:, None] + offsets[None, :]
        j = np.where((j >= 0) & (j < cols), j + 1, 0)
        i = np.where((i >= 0) & (i < rows), i + 1, 0)
        values = padded[i[:, :, None], j[:, None, :]].mean(axis=0)  # (oy, ox)
        k = int(np.argmax(values))
        if values.flat[k] > best[0]:
            best = (float(values.flat[k]), r, int(offsets[k % offsets.size]),
                    int(offsets[k // offsets.size]))
    return best


def ref_step(state, scan, pose, bank, config, every=False):
    """One query step in plain numpy/scipy; returns the best candidate's support and index
    or, with ``every``, (support, index, (dx, dy) the candidate's position in the query's
    frame) for every verified candidate."""
    state = LS.submap_push(state, scan, pose, config)
    points = LS.submap_points(state, config)
    near = points[np.hypot(points[:, 0], points[:, 1]) < config.match_radius_m]
    LS.SubmapDescriptor(ref_polar(points, config), ref_polar(points, config).mean(axis=1),
                        SM.voxel_centroids(near, config.voxel_m).astype(np.float32))
    images = np.stack([ref_polar(points - np.asarray(o), config)
                       for o in config.query_offsets_m])
    index, _, guesses = LS.retrieve(images, bank, config)
    if config.recent_m > 0:  # the views the scans of the last recent_m metres retrieve
        recent = LS.submap_points(state, config, config.recent_m)
        more, _, more_guesses = LS.retrieve(
            np.stack([ref_polar(recent - np.asarray(o), config) for o in config.query_offsets_m]),
            bank, replace(config, top_k=config.recent_top_k))
        new = ~np.isin(more, index)
        index, guesses = np.concatenate([index, more[new]]), np.concatenate([guesses,
                                                                             more_guesses[new]])
    coarse_f, fine_f, x0, y0, centroids, newest = ref_grid(state, config)
    tree = cKDTree(centroids)
    fine, factor = config.match_resolution_m, config.coarse_factor
    coarse = fine * factor
    n = math.floor(config.window_rad / config.angular_step_rad + 1e-9)

    def quality(pts, search, guess):
        thetas = guess[2] + config.angular_step_rad * np.arange(-n, n + 1)
        _, r, ox, oy = ref_search(coarse_f, search, thetas, guess[0], guess[1], x0, y0, coarse,
                                  round(config.window_m / coarse))
        dx, dy = guess[0] + ox * coarse, guess[1] + oy * coarse
        thetas = thetas[r] + config.angular_step_rad / 4 * np.arange(-2, 3)
        _, r, ox, oy = ref_search(fine_f, pts[::config.refine_stride], thetas, dx, dy, x0, y0,
                                  fine, config.refine_cells)
        dx, dy = dx + ox * fine, dy + oy * fine
        q = ref_search(fine_f, pts, thetas[r:r + 1], dx, dy, x0, y0, fine, 0)[0]
        if q <= 0:
            return 0.0, 1.0, (dx, dy)
        c, s = math.cos(thetas[r]), math.sin(thetas[r])
        placed = cKDTree(np.stack([c * pts[:, 0] - s * pts[:, 1] + dx,
                                   s * pts[:, 0] + c * pts[:, 1] + dy], axis=1))

        def explained(points):  # mean exp(−d² / 2σ²) to the nearest placed point
            d, _ = placed.query(points, distance_upper_bound=3 * config.match_sigma_m)
            return np.mean(np.where(np.isfinite(d), np.exp(-np.square(np.minimum(d, 1e3)) /
                                                           (2 * config.match_sigma_m ** 2)),
                                    0.0))

        present = explained(newest) if newest.shape[0] else 1.0
        return math.sqrt(q * explained(tree.data)), present, (dx, dy)

    found = []
    for j, guess in zip(index, guesses, strict=True):
        pts, search = bank.points[j], bank.search_points[j]
        q, present, at = quality(pts, search, guess)
        flipped = (quality(pts, search, guess + np.array([0.0, 0.0, math.pi]))[0]
                   if q > config.flip_floor else 0.0)
        found.append(((q - config.flip_weight * flipped) * present ** config.newest_power,
                      int(j), at))
    if every:
        return found
    return max(((v, j) for v, j, _ in found), default=(-np.inf, -1))


def lib_step(state, scan, pose, bank, config):
    state = LS.submap_push(state, scan, pose, config)
    _, verified = LS.recognise(state, bank, config)
    return float(verified.support[0]), int(verified.index[0])


def timing(log: Log, config: LS.SubmapConfig, repeats: int) -> dict:
    n = len(log.descriptors)
    stored = [log.descriptors[k % n] for k in range(1000)]
    bank = LS.descriptor_bank(stored, config)
    steps = list(range(max(1, n - repeats), n))
    lib, ref, lib_cpu, ref_cpu, agree = [], [], [], [], 0
    for i in steps:
        previous = log.states[i - 1]
        t0, c0 = time.perf_counter(), time.process_time()
        a = lib_step(previous, log.scans[i], log.odometry[i], bank, config)
        t1, c1 = time.perf_counter(), time.process_time()
        b = ref_step(previous, log.scans[i], log.odometry[i], bank, config)
        t2, c2 = time.perf_counter(), time.process_time()
        lib.append(t1 - t0)
        ref.append(t2 - t1)
        lib_cpu.append(c1 - c0)
        ref_cpu.append(c2 - c1)
        agree += abs(a[0] - b[0]) < 1e-3  # the bank repeats descriptors: compare supports
    return dict(step_ms=1e3 * statistics.median(lib), ref_ms=1e3 * statistics.median(ref),
                step_cpu_ms=1e3 * statistics.median(lib_cpu),
                ref_cpu_ms=1e3 * statistics.median(ref_cpu), agree=agree / len(steps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--log", action="append", type=Path, help="a CARMEN log (repeatable)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=40, help="timed query steps per log")
    parser.add_argument("--no-others", action="store_true", help="skip the other logs")
    args = parser.parse_args()
    config = LS.SubmapConfig()
    names = list(MAIN_LOGS) + ([] if args.no_others else list(OTHER_LOGS))
    paths = args.log or [DATA / f"{name}-corrected.log.gz" for name in names]
    rows = []
    warm = prepare(paths[0], config, args.seed)  # compiles the kernels before any timing
    timing(warm._replace(scans=warm.scans[:60], states=warm.states[:60],
                         odometry=warm.odometry[:60], descriptors=warm.descriptors[:60]),
           config, 2)
    for path in paths:
        t0 = time.perf_counter()
        log = prepare(path, config, args.seed)
        result = evaluate(log, config)
        result.update(timing(log, config, args.repeats))
        result["seconds"] = time.perf_counter() - t0
        rows.append((log.name, result))
        print(f"\n{log.name}: {result['readings']} readings every 0.15 m, "
              f"{result['loop_queries']} loop queries ({result['positives']} with a true pair)")
        print("  map/query split (localizable queries)")
        print(f"    coverage {result['coverage']:.1%}  chance {result['chance']:.1%}")
        print(f"    top-1 descriptor {result['top1']:.1%}  top-10 descriptor "
              f"{result['top10']:.1%}  top-1 re-ranked {result['reranked']:.1%}  "
              f"top-1 resolved {result['resolved']:.1%}")
        print("  all-vs-all loop closure")
        print(f"    descriptor only: recall {result['desc_r99']:.3f} at 99 % precision, "
              f"{result['desc_r100']:.3f} at 100 %")
        print(f"    verified: recall {result['r95']:.3f} at 95 %, {result['r99']:.3f} at 99 %,"
              f" {result['r100']:.3f} at 100 % precision")
        print(f"  step {result['step_ms']:.1f} ms wall ({result['step_cpu_ms']:.1f} ms CPU), "
              f"reference {result['ref_ms']:.1f} ms wall ({result['ref_cpu_ms']:.1f} ms CPU) "
              f"(same best support in {result['agree']:.0%}); {result['seconds']:.0f} s",
              flush=True)
    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; same "
          "SubmapConfig defaults on every log")
    print("log            cover chance  top1  top10 rerank resolv   r99   r100  step ms (CPU)"
          "  ref ms (CPU)  ratio")
    for name, r in rows:
        print(f"{name:14s} {r['coverage']:5.1%} {r['chance']:5.1%} {r['top1']:6.1%} "
              f"{r['top10']:6.1%} {r['reranked']:6.1%} {r['resolved']:6.1%}  {r['r99']:.3f}  "
              f"{r['r100']:.3f} {r['step_ms']:6.1f} ({r['step_cpu_ms']:5.1f}) "
              f"{r['ref_ms']:6.1f} ({r['ref_cpu_ms']:5.1f}) {r['ref_ms'] / r['step_ms']:5.1f}")

if __name__ == "__main__":
    main()
