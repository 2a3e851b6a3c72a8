"""The place model: the one seam of the SLAM pipeline.

A place model is what the POMDP's observation term P(O | S) is made of, and the only part
of mapping, localization, map update, loop closing and route consistency that knows what
a reading looks like.  It says

* what a reading becomes: ``describe(state, reading) -> (state', descriptor)``, with an
  immutable describer state (a laser submap of the last metres, say; ``start()`` gives the
  first);
* what a node keeps: ``summarize(descriptors) -> NodeSummary`` (its summary, which the map
  stores as the node's ``mean``, per-feature counts where the model has features, and the
  medoid whose frame the summary is in); ``views(topomap, exemplars)`` the encoded
  references a node is matched by (its summary and up to ``exemplars`` of its members),
  ``refresh(views, topomap)`` the same after the summaries were updated;
* the vectorised match of a descriptor against every node: ``scores(views, descriptor)``
  gives s(o, n) ≤ 0 for each node n, the log of the match of o with the node's best view;
  the observation term is OS(o, n) = exp(β s(o, n)), β = ``sharpness``;
* optionally, what belief-gated matching needs (:mod:`fingerprint_slam.slam.gating`):
  ``key(descriptor)`` a cheap rotation-invariant key (K,), ``view_keys(views)`` the keys of
  every view (V, K) with each view's node (V,), and ``scores_at(views, descriptor, nodes)``
  the scores of the given nodes only; a model without them is matched in full at every
  step;
* the dissimilarity that opens a new node: ``dissimilarity(descriptor, references)``, in
  [0, 1), 1 − exp(max_r s(o, r)) over the references of the open node;
* the map update after a confident step: ``update(node, descriptor)`` (a new node, or None
  when the reading does not update it);
* where it can, the relative pose between a reading and a node: ``relative_pose``;
* the node category used by route consistency (``category``, None when the model has
  none), a codec for map files (``to_json`` / ``from_json``), and ``reference_score``, the
  score a reading has with the view of the place it is in (loop closing's likelihood of
  "a place not mapped yet").

:class:`~fingerprint_slam.place.fingerprint_model.FingerprintModel` (the thesis's
fingerprints of places) is the first implementation.  A model is chosen in configuration
(:func:`resolve_place_model`): a registered name, or ``"package.module:Name"`` for a model
of one's own, built from its keyword options.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from bayesprog.errors import DomainError
from fingerprint_slam.sensors import LaserScan, PanoramicImage

if TYPE_CHECKING:
    from fingerprint_slam.slam.topomap import MapNode, Pose, TopologicalMap

__all__ = [
    "NodeSummary",
    "PlaceModel",
    "Reading",
    "calibrate_sharpness",
    "describe_all",
    "place_models",
    "register_place_model",
    "resolve_place_model",
]


class Reading(NamedTuple):
    """What the robot perceives at one step: a laser scan (None without laser), a panoramic
    image (None without camera) and the odometric pose (x, y metres, θ radians) it was
    taken at."""

    scan: LaserScan | None
    image: PanoramicImage | None
    odometry: np.ndarray


class NodeSummary(NamedTuple):
    """What a node keeps of its member descriptors: the ``summary`` (stored as the node's
    mean), per-feature ``counts`` of re-observation (None when the model has no
    features) and the index of the ``medoid`` member, whose frame the summary is in."""

    summary: Any
    counts: tuple[int, ...] | None
    medoid: int


@runtime_checkable
class PlaceModel(Protocol):
    """What a reading becomes and how it matches the places of a map (module docstring)."""

    name: str
    sharpness: float
    reference_score: float

    def start(self) -> Any:
        """The describer's state before the first reading."""

    def describe(self, state: Any, reading: Reading) -> tuple[Any, Any]:
        """(the describer's next state, the descriptor of the place at ``reading``)."""

    def summarize(self, descriptors: Sequence[Any]) -> NodeSummary:
        """What a node made of ``descriptors`` keeps."""

    def views(self, topomap: TopologicalMap, exemplars: int | None = None) -> Any:
        """The encoded references the nodes are matched by (None: the model's own count of
        exemplars per node)."""

    def refresh(self, views: Any, topomap: TopologicalMap) -> Any:
        """``views`` with the node summaries of ``topomap`` (same nodes, updated) re-encoded."""

    def scores(self, views: Any, descriptor: Any) -> np.ndarray:
        """(N,) s(o, n) ≤ 0, the log match of the descriptor with each node's best view."""

    def dissimilarity(self, descriptor: Any, references: Sequence[Any]) -> float:
        """1 − exp(max_r s(descriptor, r)) over ``references``, in [0, 1)."""

    def update(self, node: MapNode, descriptor: Any) -> MapNode | None:
        """The node after the robot, localized in it, took ``descriptor`` (None: unchanged)."""

    def relative_pose(self, descriptor: Any, node: MapNode) -> Pose | None:
        """The pose of the reading in the node's frame (metres, radians), or None."""

    def category(self, descriptor: Any) -> str | None:
        """The place category route consistency compares (None: the model has none)."""

    def with_sharpness(self, sharpness: float) -> PlaceModel:
        """The same model with β = ``sharpness``."""

    def to_json(self, descriptor: Any) -> Any:
        """A JSON value of a descriptor (a map file's node mean or member)."""

    def from_json(self, value: Any, where: str) -> Any:
        """The descriptor of :meth:`to_json`'s value; a typed error naming ``where``."""


def describe_all(model: PlaceModel, readings: Sequence[Reading],
                 progress: Callable[[int], Any] | None = None) -> list[Any]:
    """The descriptors of a drive's readings in order, the describer state carried."""
    state = model.start()
    out = []
    for reading in readings:
        state, descriptor = model.describe(state, reading)
        out.append(descriptor)
        if progress is not None:
            progress(1)
    return out


def calibrate_sharpness(scores: np.ndarray, truth: np.ndarray,
                        bounds: tuple[float, float] = (0.1, 50.0)) -> float:
    """The β that makes OS = exp(β s) a calibrated likelihood on labelled data.

    ``scores`` (T, N) are the scores s(o_t, n) of T readings against the N nodes and
    ``truth`` (T,) their true nodes; β maximises Σ_t log softmax_n(β s(o_t, n)) at the true
    node (the log score of the normalised OS), a 1-D bounded optimisation.  A map of one
    node leaves β undetermined: 1 is returned.
    """
    scores = np.asarray(scores, dtype=float)
    truth = np.asarray(truth, dtype=np.int64)
    if scores.ndim != 2 or truth.shape != (scores.shape[0],) or scores.shape[0] == 0:
        raise DomainError("calibrate_sharpness needs scores (T, N) and truth (T,), T > 0")
    if not np.all(np.isfinite(scores)):
        raise DomainError("calibrate_sharpness: the scores must be finite")
    if scores.shape[1] < 2:
        return 1.0  # one node: OS is constant over the states and β has no effect
    rows = np.arange(len(truth))

    def loss(beta: float) -> float:
        log_os = beta * scores
        return float(-(log_os[rows, truth] - logsumexp(log_os, axis=1)).mean())

    return float(minimize_scalar(loss, bounds=bounds, method="bounded").x)


# --------------------------------------------------------------------------- registry

_REGISTRY: dict[str, Callable[..., PlaceModel]] = {}


def register_place_model(name: str, factory: Callable[..., PlaceModel]) -> None:
    """Make ``factory(**options)`` the place model called ``name`` in configurations."""
    _REGISTRY[name] = factory


def place_models() -> tuple[str, ...]:
    """The registered place-model names."""
    _load_builtin()
    return tuple(sorted(_REGISTRY))


def _load_builtin() -> None:
    # the built-in models register themselves when their modules are imported
    importlib.import_module("fingerprint_slam.place.fingerprint_model")
    importlib.import_module("fingerprint_slam.place.laser_model")


def resolve_place_model(name: str, options: Mapping[str, Any] | None = None) -> PlaceModel:
    """The place model ``name`` (a registered name, or ``"package.module:Factory"``) built
    with keyword ``options``; a :class:`~bayesprog.errors.DomainError` names a bad name or
    option."""
    options = dict(options or {})
    _load_builtin()
    if name in _REGISTRY:
        factory = _REGISTRY[name]
    elif ":" in name:
        module_name, _, attribute = name.partition(":")
        try:
            factory = getattr(importlib.import_module(module_name), attribute)
        except (ImportError, AttributeError) as exc:
            raise DomainError(f"place model {name!r}: cannot import it ({exc})") from None
    else:
        raise DomainError(f"unknown place model {name!r}; choose one of "
                          f"{', '.join(place_models())} or give 'package.module:Name'")
    try:
        model = factory(**options)
    except TypeError as exc:
        raise DomainError(f"place model {name!r}: bad options {sorted(options)} ({exc})"
                          ) from None
    missing = [m for m in ("describe", "summarize", "views", "scores", "dissimilarity")
               if not callable(getattr(model, m, None))]
    if missing:
        raise DomainError(f"place model {name!r} lacks {', '.join(missing)} (see "
                          "fingerprint_slam.place.PlaceModel)")
    return model
