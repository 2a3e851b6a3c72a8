"""The entropy-gated map update of paper 001 §III.C (thesis §6.3.5), with any place model.

When the belief is confident (its entropy under ``UpdateConfig.confident`` nats) and the
reading matches the most probable node best, the place model updates that node with the
reading (for fingerprints: feature uncertainties averaged, unseen features decayed, new
ones added, weak ones deleted); otherwise the map is left as it is and the robot keeps
localizing to reduce its entropy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bayesprog.errors import DomainError
from bayesprog.filtering import entropy
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["UpdateConfig", "update_map"]


@dataclass(frozen=True)
class UpdateConfig:
    """The gate of the map update: ``confident``, the entropy (nats) under which the belief
    is trusted to update its most probable node; ``agree``: the reading must also match
    that node best (near a place boundary the belief lags the robot by a step or two, and
    a node updated with its neighbour's view comes to look like it)."""

    confident: float = 1.0
    agree: bool = True

    def __post_init__(self) -> None:
        if not self.confident > 0:
            raise DomainError(f"UpdateConfig.confident = {self.confident!r}: must be > 0 nats")


def update_map(topomap: TopologicalMap, belief: np.ndarray, descriptor: Any,
               model: PlaceModel, config: UpdateConfig = UpdateConfig(),
               scores: np.ndarray | None = None) -> tuple[TopologicalMap, int | None]:
    """The map after a reading, gated by the belief's entropy (paper 001 §III.C).

    ``belief`` (N,) is over the nodes; when H(belief) < ``config.confident``, the reading
    matches the most probable node best (``scores`` (N,), the step's scores, with
    ``config.agree``) and the place model updates that node
    (:meth:`~fingerprint_slam.place.model.PlaceModel.update`), the new map and the node's
    state index are returned; otherwise the map is returned unchanged with None.
    """
    belief = np.asarray(belief, dtype=float)
    if belief.shape != (len(topomap),):
        raise DomainError(f"belief must have {len(topomap)} entries, got {belief.shape}")
    if float(entropy(belief)) >= config.confident:
        return topomap, None
    best = int(np.argmax(belief))
    if scores is not None and config.agree:
        scores = np.asarray(scores, dtype=float)
        if scores.shape != belief.shape:
            raise DomainError(f"scores must have {len(topomap)} entries, got {scores.shape}")
        if int(np.argmax(scores)) != best:
            return topomap, None
    node = model.update(topomap.nodes[best], descriptor)
    if node is None:
        return topomap, None
    return topomap.replace_node(node), best
