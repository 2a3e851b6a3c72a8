"""Pictures of maps, beliefs and fingerprints (matplotlib; nothing here computes a result).

* :func:`plot_map` — the floor plan with the topological map over it (nodes at their true
  poses when known, else odometric; edges; node ids), optionally a path;
* :func:`plot_node_regions` — the floor plan coloured by node region (the positions
  nearer to one of a node's mapping readings than to any other node's: the strict truth),
  with the mapping readings;
* :func:`plot_beliefs` — the belief over nodes along a drive (a heat map), with the true
  node;
* :func:`plot_entropy` — the belief's entropy over time (nats), with marked steps
  (kidnappings, loop closures);
* :func:`plot_fingerprints` — fingerprints as strips: each feature a tick at its bearing,
  coloured by symbol, as tall as its certainty;
* :func:`save_figure` — a figure written atomically as PNG.

Figures are ``matplotlib.figure.Figure`` objects made without pyplot, so plotting never
touches the global backend (safe on a server, and in a notebook the returned axes'
figure displays as usual).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.colors import hsv_to_rgb
from matplotlib.figure import Figure

from fingerprint_slam.fingerprint import HUE_LETTERS, Fingerprint, hue_letter_angle
from fingerprint_slam.io.atomic import atomic_write_bytes
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["plot_beliefs", "plot_entropy", "plot_fingerprints", "plot_map",
           "plot_node_regions", "save_figure"]

_SYMBOL_COLOURS = {"v": "0.35", "c": "tab:red", "f": "tab:purple", "n": "0.85"}


def _axes(ax, size: tuple[float, float]):
    return Figure(figsize=size).subplots() if ax is None else ax


def _symbol_colour(symbol: str):
    if symbol in HUE_LETTERS:
        return hsv_to_rgb((hue_letter_angle(symbol) / (2 * math.pi), 0.8, 0.9))
    return _SYMBOL_COLOURS[symbol]


def plot_map(topomap: TopologicalMap, geometry=None, *, path: np.ndarray | None = None,
             use_truth: bool = True, ax=None, title: str | None = None):
    """The map over the floor plan: ``geometry`` is a compiled world
    (:func:`fingerprint_slam.sim.geometry.compile_world`) or None; ``path`` (T, ≥2) a
    drive in metres.  Returns the axes."""
    ax = _axes(ax, (12, 7))
    if geometry is not None:
        for a, b, z in zip(geometry.start, geometry.end, geometry.zlo, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.2" if z <= 0.05 else "0.7", lw=0.8)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=0.6, alpha=0.5, label="drive")
    truth = topomap.true_poses()
    xy = truth[:, :2] if use_truth and not np.isnan(truth).any() else topomap.poses()[:, :2]
    for e in topomap.edges:
        a, b = xy[topomap.index(e.source)], xy[topomap.index(e.target)]
        ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:orange", lw=1.2)
    ax.scatter(xy[:, 0], xy[:, 1], s=40, color="tab:green", zorder=3, label="nodes")
    for node, (x, y) in zip(topomap.nodes, xy, strict=True):
        ax.annotate(str(node.id), (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{topomap.name}: {len(topomap)} nodes, {len(topomap.edges)} edges")
    ax.legend(loc="upper right", fontsize=7)
    return ax


def plot_node_regions(region: np.ndarray, extent: tuple[float, float, float, float],
                      geometry=None, *, readings: np.ndarray | None = None,
                      names: Sequence[str] | None = None, ax=None, title: str | None = None):
    """The node regions over the floor plan: ``region`` (rows, cols) the state index of
    the node owning each cell (−1: off the floor), cells spanning ``extent`` (x0, x1, y0,
    y1 metres); neighbouring nodes get distinct colours from a repeating palette, each
    region its node's name (``names``, default the index) at its centroid; ``readings``
    (M, 2) the mapping readings' true positions.  Returns the axes."""
    ax = _axes(ax, (12, 7))
    palette = np.array([hsv_to_rgb((h, s, v)) for h in np.linspace(0, 1, 12, endpoint=False)
                        for s, v in ((0.45, 0.95), (0.8, 0.75))])
    rgb = np.ones((*region.shape, 3))
    on = region >= 0
    # a scattered order so that consecutive nodes (neighbours along the drive) differ
    rgb[on] = palette[(region[on] * 7) % len(palette)]
    ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest", alpha=0.8)
    if geometry is not None:
        for a, b, z in zip(geometry.start, geometry.end, geometry.zlo, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.1" if z <= 0.05 else "0.5", lw=0.8)
    if readings is not None:
        ax.scatter(readings[:, 0], readings[:, 1], s=1, color="0.2", label="mapping readings")
    ys, xs = np.mgrid[0 : region.shape[0], 0 : region.shape[1]]
    x0, x1, y0, y1 = extent
    for k in np.unique(region[on]):
        mask = region == k
        cx = x0 + (xs[mask].mean() + 0.5) * (x1 - x0) / region.shape[1]
        cy = y0 + (ys[mask].mean() + 0.5) * (y1 - y0) / region.shape[0]
        ax.annotate(str(names[k]) if names is not None else str(k), (cx, cy), fontsize=5,
                    ha="center", va="center")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "node regions: the node of the nearest mapping reading")
    if readings is not None:
        ax.legend(loc="upper right", fontsize=7)
    return ax


def plot_beliefs(beliefs: np.ndarray, truth: np.ndarray | None = None, *, ax=None,
                 title: str = "belief over the nodes"):
    """The belief (T, N) as a heat map, steps along x, node states along y; ``truth`` (T,)
    the true state of each step, drawn as dots."""
    ax = _axes(ax, (12, 5))
    beliefs = np.asarray(beliefs)
    image = ax.imshow(beliefs.T, aspect="auto", origin="lower", cmap="viridis",
                      interpolation="nearest", vmin=0.0, vmax=1.0)
    if truth is not None:
        ax.plot(np.arange(len(truth)), truth, ".", color="tab:red", ms=2, label="true node")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_xlabel("step")
    ax.set_ylabel("node (state index)")
    ax.set_title(title)
    ax.figure.colorbar(image, ax=ax, label="P(node)")
    return ax


def plot_entropy(entropy: np.ndarray, marks: dict[str, Sequence[int]] | None = None, *,
                 threshold: float | None = None, ax=None, title: str = "entropy of the belief"):
    """Entropy (nats) along a drive; ``marks`` name steps to draw as vertical lines (e.g.
    ``{"kidnapping": [...]}``); ``threshold`` the confidence level."""
    ax = _axes(ax, (12, 3.5))
    ax.plot(entropy, color="tab:blue", lw=0.8, label="H(belief)")
    colours = iter(("tab:red", "tab:green", "tab:purple", "tab:brown"))
    for name, steps in (marks or {}).items():
        colour = next(colours)
        for k, s in enumerate(steps):
            ax.axvline(s, color=colour, lw=0.8, ls="--", label=name if k == 0 else None)
    if threshold is not None:
        ax.axhline(threshold, color="0.5", lw=0.8, ls=":", label="confident")
    ax.set_xlabel("step")
    ax.set_ylabel("entropy (nats)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=7)
    return ax


def plot_fingerprints(fingerprints: Sequence[Fingerprint], labels: Sequence[str] | None = None,
                      *, ax=None, title: str = "fingerprints"):
    """Each fingerprint as a horizontal strip over bearings −180°..180°: a tick per feature,
    coloured by symbol, its height the feature's certainty."""
    ax = _axes(ax, (12, 0.5 + 0.45 * len(fingerprints)))
    for row, fp in enumerate(fingerprints):
        for f in fp.features:
            ax.plot([math.degrees(f.angle)] * 2, [row, row + 0.8 * f.uncertainty],
                    color=_symbol_colour(f.symbol), lw=2)
    ax.set_yticks(np.arange(len(fingerprints)) + 0.4)
    ax.set_yticklabels(labels if labels is not None else [str(fp) for fp in fingerprints],
                       fontsize=6)
    ax.set_xlim(-180, 180)
    ax.set_xlabel("bearing (degrees, robot frame)")
    ax.set_title(title)
    seen = sorted({f.symbol for fp in fingerprints for f in fp.features})
    names = {"c": "c: laser corner", "v": "v: vertical edge", "f": "f: corner and edge",
             "n": "n: empty space"}
    for symbol in seen:
        ax.plot([], [], color=_symbol_colour(symbol), lw=3,
                label=names.get(symbol, f"{symbol}: colour patch"))
    if seen:
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=6, frameon=False)
    return ax


def save_figure(figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``figure`` as PNG to ``path`` atomically; returns the path."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)
