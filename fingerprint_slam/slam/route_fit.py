"""The hyperparameters of route consistency fitted by minimising AEL (paper 003, §4.2).

The paper fits γ₁, γ₂, γ₃, K₁, K₂, K₃ on a validation drive kept apart from the map and the
test drives, "each edge of the validation set evaluated independently and not as a route
of edges", by minimising the AEL (eq. 6).  Here the knobs are γ₁ (edge length), γ₂ (the
place model's discrepancy), K₁ and K₂ (categories; see
:mod:`~fingerprint_slam.slam.route`), searched over a full grid rather than one knob at a
time, ties broken towards the first grid point (grid order).

AEL alone has degenerate minima: it counts only the shortfalls of the real weight, so any
setting that makes the weights equal (γ₂ → 0: every place-model term 1) scores AEL → 0
while the localizer picks among ties.  The
fit therefore minimises first the edges where the real node is not the unique heaviest
by more than the continuity margin 1 − α (an error or a tie that α would override:
:func:`validation_misses`), then AEL.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.slam.route import RouteConfig, RouteEvidence, ael, route_from_evidence

__all__ = ["RouteFit", "RouteFitConfig", "ael_by_order", "fit_route", "validation_ael",
           "validation_misses"]


@dataclass(frozen=True)
class RouteFitConfig:
    """The grid the mission searches (each a tuple of candidate values).

    gamma: γ₁ per metre (the paper's range 0–0.36); gamma_objects: γ₂ per nat of the place
    model's calibrated likelihood ratio to its best node (1: that likelihood; towards 0 the
    weights flatten towards equal, and AEL, which counts only the shortfalls of the real
    weight, falls with them while the errors stay: the fit's misses guard against that
    minimum); k1, k2: the category penalties in (0, 1]
    (the paper's range up to 0.95, and 1: no penalty); enabled: False keeps ``slam.route``
    as given.
    """

    gamma: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.35)
    gamma_objects: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    k1: tuple[float, ...] = (0.4, 0.6, 0.7, 0.8, 0.9, 1.0)
    k2: tuple[float, ...] = (0.4, 0.6, 0.7, 0.8, 0.9, 1.0)
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("gamma", "gamma_objects", "k1", "k2"):
            values = tuple(float(v) for v in getattr(self, name))
            if not values:
                raise DomainError(f"RouteFitConfig.{name}: needs at least one value")
            for v in values:  # RouteConfig checks the range and names the field
                replace(RouteConfig(), **{name: v})
            object.__setattr__(self, name, values)

    def points(self, base: RouteConfig) -> list[RouteConfig]:
        """Every grid point as a configuration over ``base`` (grid order: γ₁, γ₂, K₁, K₂)."""
        return [replace(base, gamma=g1, gamma_objects=g2, k1=a, k2=b) for g1, g2, a, b in
                itertools.product(self.gamma, self.gamma_objects, self.k1, self.k2)]


class RouteFit(NamedTuple):
    """The fitted configuration, its validation AEL and misses, and the number of
    validation edges."""

    config: RouteConfig
    ael: float
    edges: int
    misses: int = 0


def validation_ael(evidence: Sequence[RouteEvidence], truths: Sequence[np.ndarray],
                   config: RouteConfig) -> float:
    """AEL (eq. 6) of the edges evaluated independently (order 1, no continuity): for each
    observed edge i, the end weights max_u W_i[u, ·] against the true state of node i+1.

    Args:
        evidence: the validation drives (:func:`~fingerprint_slam.slam.route.route_evidence`).
        truths: per drive, the true state index of each observed node (P,).
    """
    return sum(ael(ends, truth) for ends, truth in _edge_ends(evidence, truths, config))


def validation_misses(evidence: Sequence[RouteEvidence], truths: Sequence[np.ndarray],
                      config: RouteConfig, rtol: float | None = None) -> int:
    """The edges, evaluated independently as in :func:`validation_ael`, where the true node's
    weight is not above every other node's by more than ``rtol`` (relative; None: 1 − α,
    the margin the continuity factor overrides, at least 1e-9): errors and ties."""
    if rtol is None:
        rtol = max(1.0 - config.alpha, 1e-9)
    misses = 0
    for ends, truth in _edge_ends(evidence, truths, config):
        real = ends[np.arange(len(truth)), truth]
        others = ends.copy()
        others[np.arange(len(truth)), truth] = -np.inf
        misses += int(np.sum(real <= others.max(axis=1) * (1 + rtol)))
    return misses


def _edge_ends(evidence, truths, config):
    for ev, truth in zip(evidence, truths, strict=True):
        truth = np.asarray(truth)
        if len(truth) != len(ev.nodes):
            raise DomainError("validation: truths must give one state per observed node")
        ends = np.stack([ev.weights(i, config).max(axis=0) for i in range(len(ev.lengths))])
        yield ends, truth[1:]


def fit_route(evidence: Sequence[RouteEvidence], truths: Sequence[np.ndarray],
              base: RouteConfig | None = None, grid: RouteFitConfig | None = None
              ) -> RouteFit:
    """The grid point of fewest :func:`validation_misses`, then least
    :func:`validation_ael` (the first of equals), over ``base`` (its order, α and turn
    tolerance kept)."""
    if not evidence:
        raise DomainError("fit_route: no validation drive")
    base, grid = base or RouteConfig(), grid or RouteFitConfig()
    best: RouteFit | None = None
    for config in grid.points(base):
        key = (validation_misses(evidence, truths, config),
               validation_ael(evidence, truths, config))
        if best is None or key < (best.misses, best.ael):
            best = RouteFit(config, key[1], 0, key[0])
    assert best is not None
    return best._replace(edges=sum(len(ev.lengths) for ev in evidence))


def ael_by_order(evidence: RouteEvidence, truth: np.ndarray, config: RouteConfig,
                 orders: Sequence[int] = (1, 2, 3)) -> dict[int, float]:
    """AEL of the drive's route localization (continuity included: W'_1, W'_12, W'_123)
    for each order; ``truth`` the true state of each observed node (P,)."""
    truth = np.asarray(truth)
    return {k: ael(route_from_evidence(evidence, replace(config, order=k)).end_weights,
                   truth[1:]) for k in orders}
