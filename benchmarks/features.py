"""Split-and-merge on every scan of the real Freiburg 079 log (4791 scans of 360 beams).

Times ``fingerprint_slam.features.extract_lines`` (numba split-and-merge and fits) and a
plain reference implementation of the same algorithm (numpy, recursion in Python) that
stands in for a peer, since no maintained Python package does split-and-merge with
total-least-squares fits.  Both run on the same scans in the same process; the median
over repeats of the time per scan is reported, and the two must find the same lines.

    python benchmarks/features.py [--repeats 5] [--log PATH]

The last lines are the times per scan and their ratio (target: under 2 ms per scan).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

from fingerprint_slam.features.laser import (
    LineConfig,
    extract_corners,
    extract_lines,
    scan_clusters,
)
from fingerprint_slam.io.carmen import read_carmen_scans

LOG = (
    Path(__file__).resolve().parent.parent.parent
    / "shared/data/carmen/freiburg-079-corrected.log.gz"
)


def _chord_distances(points: np.ndarray) -> np.ndarray:
    a, b = points[0], points[-1]
    e = b - a
    length = math.hypot(e[0], e[1])
    d = points - a
    if length < 1e-12:
        return np.hypot(d[:, 0], d[:, 1])
    return np.abs(d[:, 0] * e[1] - d[:, 1] * e[0]) / length


def reference_split_and_merge(points: np.ndarray, epsilon: float) -> list[tuple[int, int]]:
    """Douglas–Peucker split then merge, written plainly with numpy."""
    m = points.shape[0]
    pieces, stack = [], [(0, m - 1)]
    while stack:
        i, j = stack.pop()
        if j - i >= 2:
            dist = _chord_distances(points[i : j + 1])
            k = int(np.argmax(dist))
            if dist[k] > epsilon:
                stack += [(i + k, j), (i, i + k)]
                continue
        pieces.append((i, j))
    merged = True
    while merged and len(pieces) > 1:
        merged, out = False, [pieces[0]]
        for i, j in pieces[1:]:
            pi, pj = out[-1]
            if pj == i and j - pi >= 2 and _chord_distances(points[pi : j + 1]).max() <= epsilon:
                out[-1], merged = (pi, j), True
            else:
                out.append((i, j))
        pieces = out
    return pieces


def reference_lines(scan, config: LineConfig) -> list[tuple[float, float, int, int]]:
    """(r, α, first beam, last beam) of each kept line, by the plain implementation."""
    out = []
    for cluster in scan_clusters(scan, config):
        if cluster.size < config.min_points:
            continue
        r, a = scan.ranges[cluster], scan.angles[cluster]
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
        for i, j in reference_split_and_merge(pts, config.epsilon):
            if j - i + 1 < config.min_points:
                continue
            seg = pts[i : j + 1]
            centre = seg.mean(axis=0)
            normal = np.linalg.svd(seg - centre)[2][-1]
            rr = float(centre @ normal)
            if rr < 0:
                rr, normal = -rr, -normal
            ends = seg[[0, -1]] - ((seg[[0, -1]] @ normal) - rr)[:, None] * normal
            if math.dist(ends[0], ends[1]) < config.min_length:
                continue
            out.append((rr, math.atan2(normal[1], normal[0]), int(cluster[i]), int(cluster[j])))
    return out


def _time_per_scan(fn, scans, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for scan in scans:
            fn(scan)
        times.append((time.perf_counter() - start) / len(scans))
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--log", type=Path, default=LOG)
    args = parser.parse_args()
    scans = list(read_carmen_scans(args.log))
    config = LineConfig()
    extract_lines(scans[0], config)  # compile (or load the cached) numba kernels
    ours = [extract_lines(s, config) for s in scans]
    theirs = [reference_lines(s, config) for s in scans]
    same = sum(
        len(a) == len(b)
        and all(x.first == f and x.last == la for x, (_, _, f, la) in zip(a, b, strict=True))
        for a, b in zip(ours, theirs, strict=True)
    )
    print(f"{len(scans)} scans of {scans[0].angles.size} beams, {sum(map(len, ours))} lines")
    print(f"same lines as the reference on {same}/{len(scans)} scans")
    t_lines = _time_per_scan(lambda s: extract_lines(s, config), scans, args.repeats)
    t_corners = _time_per_scan(lambda s: extract_corners(s, None, config), scans, args.repeats)
    t_ref = _time_per_scan(lambda s: reference_lines(s, config), scans, max(1, args.repeats // 2))
    print(f"lines + corners (fingerprint_slam): {1e3 * t_corners:.3f} ms/scan")
    print(f"split-and-merge, reference numpy: {1e3 * t_ref:.3f} ms/scan")
    print(f"split-and-merge, fingerprint_slam: {1e3 * t_lines:.3f} ms/scan (target < 2 ms)")
    print(f"ratio reference / fingerprint_slam: {t_ref / t_lines:.1f}")


if __name__ == "__main__":
    main()
