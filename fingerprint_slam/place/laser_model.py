"""The laser-submap place model: the seam's implementation for laser-only robots.

A reading is described by the causal local submap of the last metres of odometry
(:mod:`~fingerprint_slam.place.laser_submap`): a :class:`LaserReading` holds what a map
node stores (``stored``, a :class:`~fingerprint_slam.place.laser_submap.SubmapDescriptor`:
polar occupancy image, ring key, voxel centroids) and what matching the reading against a
map needs (its query images and the submap's endpoints with their scan origins, from
which the likelihood-and-free-space field is built).  The match of a reading o with the
views of a map: the best views by descriptor (:func:`~fingerprint_slam.place.
laser_submap.retrieve`) are verified by correlative scan matching
(:func:`~fingerprint_slam.place.submap_match.verify`), and

    s(o, view) = max(−(1 − max(support, 0)) / match_scale − ½ |t|² / σ², −1 / match_scale)
                                                             (verified candidates)
    s(o, view) = −1 / match_scale                            (every other view)

support being the match quality less the quality of the view turned by π (weighed by the
share of the reading's newest scan the view explains when ``newest_power`` > 0), t the
view's position in the reading's frame found by the match and σ ``position_sigma_m``; a
node's score is its best view's.  OS = exp(β s).  The position term is there because a
submap of the last metres changes little over a metre of travel: the neighbouring node
explains the reading almost as well as the node the robot is in, and only the match's
offset tells them apart.  Loop-closure queries (``matches``) leave it out: they look for
a place matched at any offset within the search window.  A node keeps its medoid reading
(by descriptor distance) and is matched by it and a few members.  The model does not
update nodes.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple

import numpy as np

from bayesprog.errors import DataError, DomainError
from fingerprint_slam.place.laser_submap import (
    DescriptorBank,
    SubmapConfig,
    SubmapDescriptor,
    SubmapState,
    descriptor_bank,
    descriptor_distances,
    query_images,
    retrieve,
    ring_key,
    submap_descriptor,
    submap_points,
    submap_push,
)
from fingerprint_slam.place.model import NodeSummary, Reading, register_place_model
from fingerprint_slam.place.submap_match import (
    match_grid,
    match_slack,
    scan_match,
    to_frame,
    verify,
)
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap

__all__ = ["LaserReading", "LaserSubmapModel", "LaserViews", "laser_submap_model"]


class LaserReading(NamedTuple):
    """A reading of the laser-submap model: ``stored`` (what a map keeps), ``queries``
    (A, R, S) float32 its polar images seen from the query origins, and the submap for
    verification: ``points`` (P, 2) float32 endpoints within the match radius in the
    reading's frame (metres), ``owner`` (P,) int32 the scan of each, ``origins`` (K, 2)
    float32 the scans' sensor positions (metres, same frame).  A reading loaded from a map
    file has only ``stored`` (the others empty): it can be matched against, not query.
    ``recent`` (A, R, S) float32 the polar images of the scans of the last ``recent_m``
    metres alone (None when ``recent_m`` is 0)."""

    stored: SubmapDescriptor
    queries: np.ndarray
    points: np.ndarray
    owner: np.ndarray
    origins: np.ndarray
    recent: np.ndarray | None = None

    @property
    def can_query(self) -> bool:
        return self.queries.shape[0] > 0


class LaserViews(NamedTuple):
    """The stacked views of a map's nodes (their medoids and exemplars): the bank, the node
    index of each view (V,) and the number of nodes."""

    bank: DescriptorBank | None
    owner: np.ndarray
    nodes: int


def _encode(array: np.ndarray, dtype: str) -> dict[str, Any]:
    data = np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
    return {"dtype": dtype, "shape": list(data.shape),
            "base64": base64.b64encode(data.tobytes()).decode("ascii")}


def _decode(value: Any, where: str, dtype: str, ndim: int) -> np.ndarray:
    if not isinstance(value, dict) or value.get("dtype") != dtype or not isinstance(
            value.get("base64"), str) or not isinstance(value.get("shape"), list):
        raise DataError(f"{where}: expected {{dtype: {dtype!r}, shape, base64}}")
    shape = value["shape"]
    if len(shape) != ndim or not all(isinstance(n, int) and 0 <= n <= 10**7 for n in shape):
        raise DataError(f"{where}: bad shape {shape!r}")
    try:
        raw = base64.b64decode(value["base64"], validate=True)
    except (ValueError, TypeError):
        raise DataError(f"{where}: the base64 text is damaged") from None
    expected = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if len(raw) != expected:
        raise DataError(f"{where}: {len(raw)} bytes for shape {shape} of {dtype}")
    array = np.frombuffer(raw, dtype=np.dtype(dtype).newbyteorder("<")).reshape(shape)
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise DataError(f"{where}: NaN or infinite values")
    return array.astype(np.float32 if array.dtype.kind == "f" else np.int64)


_EMPTY = (np.zeros((0, 0, 0), np.float32), np.zeros((0, 2), np.float32),
          np.zeros(0, np.int32), np.zeros((0, 2), np.float32))


@dataclass(frozen=True, eq=False)
class LaserSubmapModel:
    """The laser-submap place model (module docstring).

    sharpness: β of OS = exp(β s); exemplars: the members a node is matched by besides its
    medoid; max_views bounds the views of a map (a large map gets fewer exemplars per node);
    reference_support: the support a reading has with the view of the place it is in,
    whose score is loop closing's likelihood of "a place not mapped yet";
    position_sigma_m: σ (metres) of the position term of a verified view's score (module
    docstring; 0 leaves it out), by default half the metre within which two readings are
    one place, so that a view matched 1 m away loses 2 of the score; submap: the
    constants of the submap, descriptor and scan matching (:class:`~fingerprint_slam.place.
    laser_submap.SubmapConfig`).
    """

    sharpness: float = 1.0
    exemplars: int = 30
    max_views: int = 5000
    reference_support: float = 0.35
    position_sigma_m: float = 0.5
    submap: SubmapConfig = field(default_factory=SubmapConfig)
    name: str = field(default="laser-submap", init=False)

    def __post_init__(self) -> None:
        if not self.sharpness > 0 or not math.isfinite(self.sharpness):
            raise DomainError(f"LaserSubmapModel.sharpness = {self.sharpness!r}: must be > 0")
        for name, low in (("exemplars", 0), ("max_views", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise DomainError(f"LaserSubmapModel.{name} = {value!r}: must be an integer "
                                  f">= {low}")
        if not self.position_sigma_m >= 0 or not math.isfinite(self.position_sigma_m):
            raise DomainError(f"LaserSubmapModel.position_sigma_m = {self.position_sigma_m!r}: "
                              "must be >= 0 metres (0: no position term)")
        if not 0.0 <= self.reference_support < 1.0:
            raise DomainError(f"LaserSubmapModel.reference_support = "
                              f"{self.reference_support!r}: must lie in [0, 1)")

    @property
    def reference_score(self) -> float:
        """−(1 − reference_support) / match_scale."""
        return -(1.0 - self.reference_support) / self.submap.match_scale

    @property
    def floor_score(self) -> float:
        """The score of a view that was not verified: −1 / match_scale."""
        return -1.0 / self.submap.match_scale

    # ----------------------------------------------------------------- readings

    def start(self) -> SubmapState:
        """The empty submap."""
        return SubmapState()

    def describe(self, state: SubmapState, reading: Reading) -> tuple[SubmapState, LaserReading]:
        """The submap after the reading's scan, and the reading's descriptor."""
        if reading.scan is None:
            raise DomainError("the laser-submap model needs a laser scan in every reading")
        config = self.submap
        state = submap_push(state, reading.scan, reading.odometry, config)
        points = submap_points(state, config)
        stored = submap_descriptor(points, config)
        raw = to_frame(np.concatenate(state.chunks), state.pose, inverse=True)
        owner = np.repeat(np.arange(len(state.chunks)), [c.shape[0] for c in state.chunks])
        near = np.einsum("ij,ij->i", raw, raw) < config.match_radius_m ** 2
        origins = to_frame(np.stack(state.origins), state.pose, inverse=True)
        recent = (query_images(submap_points(state, config, config.recent_m), config)
                  if config.recent_m > 0 else None)
        return state, LaserReading(stored, query_images(points, config),
                                   raw[near].astype(np.float32), owner[near].astype(np.int32),
                                   origins.astype(np.float32), recent)

    # ----------------------------------------------------------------- nodes

    def summarize(self, descriptors: Sequence[LaserReading]) -> NodeSummary:
        """The medoid reading: least mean descriptor distance to the others."""
        images = np.stack([d.stored.image for d in descriptors])
        if len(descriptors) == 1:
            return NodeSummary(descriptors[0], None, 0)
        totals = [descriptor_distances(image, images)[0].sum() for image in images]
        medoid = int(np.argmin(totals))
        return NodeSummary(descriptors[medoid], None, medoid)

    def exemplars_for(self, nodes: int) -> int:
        """Exemplars per node on a map of ``nodes`` nodes within ``max_views``."""
        return min(self.exemplars, max(0, (self.max_views - nodes) // max(nodes, 1)))

    def views(self, topomap: TopologicalMap, exemplars: int | None = None) -> LaserViews:
        """The bank of the nodes' medoids and, spread along their members, exemplars."""
        count = self.exemplars_for(len(topomap)) if exemplars is None else exemplars
        stored, owner = [], []
        for k, node in enumerate(topomap.nodes):
            picked = [node.mean]
            if count and node.members:
                at = np.unique(np.linspace(0, len(node.members) - 1,
                                           min(count, len(node.members))).round().astype(int))
                picked += [node.members[i] for i in at if node.members[i] is not node.mean]
            stored += [p.stored for p in picked]
            owner += [k] * len(picked)
        bank = descriptor_bank(stored, self.submap) if stored else None
        return LaserViews(bank, np.asarray(owner, dtype=np.int64), len(topomap))

    def refresh(self, views: LaserViews, topomap: TopologicalMap) -> LaserViews:
        """The nodes' medoids never change: the views stay."""
        return views

    def _verified(self, views: LaserViews, descriptor: LaserReading,
                  allowed: np.ndarray | None, top_k: int | None) -> tuple[Any, Any]:
        """(the verification of the ``top_k`` best views by descriptor, the query's match
        grid), (None, None) when nothing is retrieved."""
        if not descriptor.can_query:
            raise DomainError("a laser reading loaded from a map file cannot be matched as a "
                              "query (it has no submap)")
        if views.bank is None:
            return None, None
        config = self.submap if top_k is None else replace(self.submap, top_k=top_k)
        index, _, guesses = retrieve(descriptor.queries, views.bank, config, allowed)
        if config.recent_m > 0 and descriptor.recent is not None:
            more, _, more_guesses = retrieve(descriptor.recent, views.bank,
                                             replace(config, top_k=config.recent_top_k),
                                             allowed)
            new = ~np.isin(more, index)
            index = np.concatenate([index, more[new]])
            guesses = np.concatenate([guesses, more_guesses[new]])
        if index.size == 0:
            return None, None
        grid = match_grid(descriptor.points, config, descriptor.origins, descriptor.owner)
        return verify(grid, views.bank, index, guesses, config), grid

    def view_scores(self, views: LaserViews, descriptor: LaserReading,
                    allowed: np.ndarray | None = None, top_k: int | None = None
                    ) -> tuple[np.ndarray, Any]:
        """(V,) the score of each view by its support alone (the floor unless verified;
        no position term) and the verification of the ``top_k`` best views by descriptor
        (default the configuration's)."""
        out = np.full(views.owner.shape[0], self.floor_score)
        verified, _ = self._verified(views, descriptor, allowed, top_k)
        if verified is not None:
            out[verified.index] = verified.scores
        return out, verified

    def placed_scores(self, scores: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(k,) the scores of verified views less the position term, max(s − ½ |t|² / σ²,
        floor): t (k, 2) the view's position in the reading's frame (metres, from ``poses``
        (k, 3)), σ = ``position_sigma_m`` (0: the scores as they are)."""
        if self.position_sigma_m == 0:
            return np.asarray(scores, dtype=float)
        t = np.asarray(poses, dtype=float)[:, :2]
        placed = scores - 0.5 * np.einsum("ij,ij->i", t, t) / self.position_sigma_m ** 2
        return np.maximum(placed, self.floor_score)

    def scores(self, views: LaserViews, descriptor: LaserReading,
               allowed: np.ndarray | None = None) -> np.ndarray:
        """(N,) s(o, n): the best score of node n's views, with the position term (module
        docstring); ``allowed`` (N,) bool restricts the nodes that may match (the others
        get the floor)."""
        view_allowed = None if allowed is None else np.asarray(allowed, bool)[views.owner]
        per_view, verified = self.view_scores(views, descriptor, view_allowed)
        if verified is not None:
            per_view[verified.index] = self.placed_scores(verified.scores, verified.poses)
        out = np.full(views.nodes, self.floor_score)
        np.maximum.at(out, views.owner, per_view)
        return out

    def matches(self, views: LaserViews, descriptor: LaserReading,
                allowed: np.ndarray | None = None) -> Iterator[tuple[int, float, np.ndarray]]:
        """A loop-closure query: the verified views with some support among the
        ``loop_top_k`` best by descriptor, in the order of their support (which place):
        (view index, score, the view's pose (dx, dy, dθ) in the reading's frame, metres
        and radians), lazily (a caller that stops at the first it accepts pays for no
        more).  The score is the detection's confidence, −(1 − max(v − w · slack, 0)) /
        match_scale with v the support and w = ``slack_weight``
        (:func:`~fingerprint_slam.place.submap_match.match_slack`): a match that slides
        along the query points to a place it cannot tell from its neighbours."""
        config = self.submap
        verified, grid = self._verified(views, descriptor, allowed, config.loop_top_k)
        if verified is None:
            return
        for j, pose, v in zip(verified.index, verified.poses, verified.support, strict=True):
            if v <= 0:
                continue
            slack = (match_slack(grid, views.bank.points[j], pose, config)
                     if config.slack_weight > 0 else 0.0)
            confidence = max(float(v) - config.slack_weight * slack, 0.0)
            yield int(j), -(1.0 - confidence) / config.match_scale, pose

    def dissimilarity(self, descriptor: LaserReading, references: Sequence[LaserReading]
                      ) -> float:
        """1 − exp(−min_r d(o, r) / distance_scale), d the descriptor distance."""
        images = np.stack([r.stored.image for r in references])
        distance = float(descriptor_distances(descriptor.stored.image, images)[0].min())
        return 1.0 - math.exp(-distance / self.submap.distance_scale)

    def update(self, node: MapNode, descriptor: LaserReading) -> None:
        """Nodes keep their readings: no update."""
        return None

    def relative_pose(self, descriptor: LaserReading, node: MapNode
                      ) -> tuple[float, float, float] | None:
        """The reading's pose in the node's frame by scan matching its submap against the
        node's medoid (None when the match has no support)."""
        _, shifts = descriptor_distances(node.mean.stored.image,
                                         descriptor.stored.image[None])
        heading = float(shifts[0]) * 2.0 * math.pi / self.submap.sectors
        guess = np.array([0.0, 0.0, (heading + math.pi) % (2 * math.pi) - math.pi])
        pose, quality = scan_match(node.mean.stored.points, descriptor.stored.points, guess,
                                   self.submap)
        return None if quality <= 0 else (float(pose[0]), float(pose[1]), float(pose[2]))

    def category(self, descriptor: LaserReading) -> None:
        return None

    def with_sharpness(self, sharpness: float) -> LaserSubmapModel:
        return replace(self, sharpness=float(sharpness))

    # ----------------------------------------------------------------- map files

    def to_json(self, descriptor: LaserReading) -> dict[str, Any]:
        """The stored part: the image as bits, the points as float16 (little-endian)."""
        image = descriptor.stored.image > 0
        return {"image": _encode(np.packbits(image, axis=1), "uint8"),
                "sectors": int(image.shape[1]),
                "points": _encode(descriptor.stored.points, "float16")}

    def from_json(self, value: Any, where: str) -> LaserReading:
        if not isinstance(value, dict):
            raise DataError(f"{where}: expected a JSON object")
        bits = _decode(value.get("image"), f"{where}.image", "uint8", 2)
        sectors = value.get("sectors")
        if sectors != self.submap.sectors or bits.shape[0] != self.submap.rings:
            raise DataError(f"{where}: image of {bits.shape[0]} rings × {sectors!r} sectors, "
                            f"the model's are {self.submap.rings} × {self.submap.sectors}")
        image = np.unpackbits(bits.astype(np.uint8), axis=1)[:, :sectors].astype(np.float32)
        points = _decode(value.get("points"), f"{where}.points", "float16", 2)
        if points.shape[1:] != (2,):
            raise DataError(f"{where}.points: expected (P, 2), got {points.shape}")
        stored = SubmapDescriptor(image, ring_key(image), points)
        return LaserReading(stored, *_EMPTY)

    def __repr__(self) -> str:
        return (f"LaserSubmapModel(sharpness={self.sharpness:.3g}, exemplars={self.exemplars}, "
                f"length_m={self.submap.length_m:g}, rings={self.submap.rings}, "
                f"sectors={self.submap.sectors})")


_SUBMAP_FIELDS = {f.name for f in fields(SubmapConfig)}
_OWN_FIELDS = {f.name for f in fields(LaserSubmapModel) if f.init} - {"submap"}


def laser_submap_model(**options: Any) -> LaserSubmapModel:
    """The model from flat options: its own fields, and any :class:`SubmapConfig` field
    (``length_m = 6.0``) for the submap; a :class:`~bayesprog.errors.DomainError` names an
    unknown option."""
    submap = {k: v for k, v in options.items() if k in _SUBMAP_FIELDS}
    own = {k: v for k, v in options.items() if k not in _SUBMAP_FIELDS}
    unknown = set(own) - _OWN_FIELDS
    if unknown:
        raise DomainError(f"laser-submap: unknown option {sorted(unknown)[0]!r}")
    if "query_offsets_m" in submap:
        submap["query_offsets_m"] = tuple(tuple(float(x) for x in o)
                                          for o in submap["query_offsets_m"])
    return LaserSubmapModel(submap=SubmapConfig(**submap), **own)


register_place_model("laser-submap", laser_submap_model)
