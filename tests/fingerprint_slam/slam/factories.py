"""Small maps and fingerprints for the SLAM tests (no simulator: fast and exact)."""

from __future__ import annotations

import math

import numpy as np

from fingerprint_slam.fingerprint import SYMBOLS, Feature, Fingerprint
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap

ALPHABET = "".join(SYMBOLS)
_SENSOR = {"c": "laser", "v": "camera", "f": "both", "n": "none"}


def random_fingerprint(rng: np.random.Generator, low: int = 8, high: int = 16,
                       alphabet: str = "cvfnAEIK") -> Fingerprint:
    """A fingerprint of random symbols, bearings and uncertainties."""
    m = int(rng.integers(low, high + 1))
    angles = np.sort(rng.uniform(-math.pi, math.pi, m))
    return Fingerprint(tuple(
        Feature(s, float(a), float(u), _SENSOR.get(s, "camera"))
        for s, a, u in zip(rng.choice(list(alphabet), m), angles, rng.uniform(0.6, 0.99, m),
                           strict=True)
    ))


def noisy_copy(fp: Fingerprint, rng: np.random.Generator, drop: float = 0.1,
               jitter: float = 0.02) -> Fingerprint:
    """``fp`` re-observed: each feature dropped with probability ``drop``, bearings
    jittered by ``jitter`` radians, turned by a random heading."""
    kept = [f for f in fp.features if rng.random() >= drop] or list(fp.features[:1])
    turned = Fingerprint(tuple(
        Feature(f.symbol, f.angle + float(rng.normal(0, jitter)), f.uncertainty, f.sensor)
        for f in kept))
    return turned.rotate(float(rng.uniform(-math.pi, math.pi)))


def chain_map(rng: np.random.Generator, n: int = 5, members: int = 3, spacing: float = 2.0,
              loop: bool = False) -> TopologicalMap:
    """Nodes 0..n−1 on a line (or a ring) ``spacing`` metres apart, random fingerprints,
    each node with ``members`` noisy copies of its mean; true poses set."""
    nodes = []
    for k in range(n):
        mean = random_fingerprint(rng)
        copies = tuple(noisy_copy(mean, rng) for _ in range(members))
        pose = (k * spacing, 0.0, 0.0)
        nodes.append(MapNode(k, mean, copies, None, 1, pose, pose, f"place-{k}"))
    pairs = [(k, k + 1) for k in range(n - 1)] + ([(n - 1, 0)] if loop and n > 2 else [])
    edges = []
    for a, b in pairs:
        dx = nodes[b].pose[0] - nodes[a].pose[0]
        edges.append(MapEdge(a, b, dx, 0.0, 0.0, abs(dx)))
    return TopologicalMap(tuple(nodes), tuple(edges), "chain")
