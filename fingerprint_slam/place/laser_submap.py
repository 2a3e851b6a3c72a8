"""The laser-submap place model: a causal local submap, a polar descriptor, verification.

A reading is the scan endpoints of the last ``length_m`` metres of odometric travel,
gathered in the odometry frame as scans arrive (:func:`submap_start`, :func:`submap_push`)
and seen from the newest pose (:func:`submap_points`): a 180° front laser so covers what
was in front of the robot along its recent path, towards 360°.  What a reading becomes,
to be stored in a map node, is a :class:`SubmapDescriptor` (:func:`submap_descriptor`):

* a polar occupancy image, rings × sectors around the robot (scan context, Kim & Kim
  2018), rotation-invariant up to a circular shift of its columns (:func:`polar_descriptor`);
* a ring key, the occupied fraction of each ring, invariant to such shifts (:func:`ring_key`),
  for candidate retrieval with a KD-tree in a bank too large to score in full;
* the submap's endpoints on a voxel grid, for verification.

A query compares images seen from a few origins around the robot (:func:`query_images`,
which tolerates the metre of offset between two visits of a place) with the stored ones by
the best normalised circular cross-correlation, all column shifts at once by FFT
(:func:`descriptor_distances`, :func:`descriptor_scores`); the best shift and origin give
an initial relative pose.  The best references by descriptor (:func:`retrieve`: every
stored one, or in a large bank those of the nearest ring keys) are verified by
correlative scan matching in the query's likelihood-and-free-space field
(:func:`verify`, :mod:`~fingerprint_slam.place.submap_match`), which gives their relative
poses and a quality.  :func:`recognise` is the whole query step.

Poses (x, y, θ) are metres and radians; the relative pose (dx, dy, dθ) of reading b in
reading a's frame maps b's points by p_a = R(dθ) p_b + (dx, dy).  Every function is pure;
states and descriptors are immutable NamedTuples of numpy arrays (npz/JSON friendly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DataError, DomainError
from fingerprint_slam.place import _submap_kernels as K
from fingerprint_slam.place.submap_match import (
    MatchGrid,
    Verification,
    check_points,
    check_pose,
    match_grid,
    query_grid,
    scan_match,
    scan_match_grid,
    to_frame,
    verify,
    voxel_centroids,
)
from fingerprint_slam.sensors import LaserScan

__all__ = [
    "DescriptorBank",
    "MatchGrid",
    "SubmapConfig",
    "SubmapDescriptor",
    "SubmapState",
    "Verification",
    "descriptor_bank",
    "descriptor_distances",
    "descriptor_scores",
    "match_grid",
    "polar_descriptor",
    "query_grid",
    "query_images",
    "recognise",
    "retrieve",
    "ring_key",
    "scan_match",
    "scan_match_grid",
    "submap_descriptor",
    "submap_points",
    "submap_push",
    "submap_start",
    "verify",
]


@dataclass(frozen=True)
class SubmapConfig:
    """Constants of the laser-submap place model (the same for every log).

    Submap: the scans of the last ``length_m`` metres of odometric travel (the newest
    always), at most ``max_scans``; endpoints farther than ``radius_m`` metres from the
    newest pose are left out.

    Descriptor: ``rings`` × ``sectors`` polar bins over ``radius_m`` metres (rings of
    radius_m / rings metres); ``voxel_m`` the voxel edge (metres) of the stored points, those
    within ``match_radius_m`` metres; ``query_offsets_m`` the (dx, dy) origins (metres,
    robot frame) of the query's images; ``distance_scale`` turns a descriptor distance
    d ∈ [0, 1] into the score −d / distance_scale.

    Retrieval: the ``top_k`` best references by descriptor are verified (``loop_top_k``
    for a loop-closure query, which has no belief to narrow it and is not timed per step:
    :meth:`~fingerprint_slam.place.laser_model.LaserSubmapModel.matches`).  A bank of at
    most ``exhaustive_views`` references (allowed ones) is compared by descriptor in full;
    a larger one only at the ``candidates`` nearest ring keys of each query image.  With
    ``recent_m`` > 0 the ``recent_top_k`` best by the images of the scans of the last
    ``recent_m`` metres alone are verified too (a place re-entered from unmapped ground,
    whose submap holds a path the map never saw).

    Scan matching (:mod:`~fingerprint_slam.place.submap_match`): fine cells of
    ``match_resolution_m`` metres, coarse cells ``coarse_factor`` times that, with spreads
    ``match_sigma_m`` (fine) and ``coarse_sigma_m`` (coarse) metres; search points on a
    ``search_voxel_m`` grid; window ±``window_m`` metres per axis and ±``window_rad`` radians
    around the guess, rotations every ``angular_step_rad``; ``levels`` pyramid levels;
    free space ends ``free_margin_m`` metres short of an endpoint and scores
    −``free_penalty``; the fine stage searches ±``refine_cells`` fine cells with every
    ``refine_stride``-th point.  Verification ranks candidates by their support, (quality −
    ``flip_weight`` · ambiguity) · presence^``newest_power`` (ambiguity: the quality of the
    candidate turned by π, searched when the quality exceeds ``flip_floor``; presence: the
    share of the query's newest scan the candidate explains; 0, the default, leaves it
    out); ``match_scale`` turns that support v into the score −(1 − max(v, 0)) /
    match_scale.  A loop-closure detection's confidence can also discount
    ``slack_weight`` × the match's slack, the share of its reverse quality kept when it is
    displaced by ``slack_m`` metres (:func:`~fingerprint_slam.place.submap_match.
    match_slack`; 0, the default, leaves it out).
    """

    length_m: float = 4.0
    max_scans: int = 64
    radius_m: float = 40.0
    match_radius_m: float = 10.0
    voxel_m: float = 0.1
    rings: int = 20
    sectors: int = 60
    query_offsets_m: tuple[tuple[float, float], ...] = (
        (0.0, 0.0), (0.7, 0.0), (-0.7, 0.0), (0.0, 0.5), (0.0, -0.5))
    distance_scale: float = 0.1
    candidates: int = 50
    exhaustive_views: int = 5000
    top_k: int = 10
    loop_top_k: int = 25
    recent_m: float = 0.75
    recent_top_k: int = 3
    match_resolution_m: float = 0.05
    coarse_factor: int = 4
    match_sigma_m: float = 0.1
    coarse_sigma_m: float = 0.25
    search_voxel_m: float = 0.2
    window_m: float = 1.0
    window_rad: float = math.radians(10.0)
    angular_step_rad: float = math.radians(2.0)
    levels: int = 2
    refine_cells: int = 4
    refine_stride: int = 2
    free_margin_m: float = 0.3
    free_penalty: float = 1.0
    flip_weight: float = 0.4
    flip_floor: float = 0.3
    slack_m: float = 0.3
    slack_weight: float = 0.0
    newest_power: float = 0.0
    match_scale: float = 0.1

    def __post_init__(self) -> None:
        positive = ("length_m", "radius_m", "match_radius_m", "voxel_m", "distance_scale",
                    "match_resolution_m", "match_sigma_m", "coarse_sigma_m", "search_voxel_m",
                    "window_m", "angular_step_rad", "match_scale", "slack_m")
        for name in positive:
            if not getattr(self, name) > 0:
                raise DomainError(f"SubmapConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("max_scans", "rings", "sectors", "candidates", "top_k", "loop_top_k",
                     "recent_top_k", "coarse_factor", "refine_cells", "refine_stride"):
            if not getattr(self, name) >= 1:
                raise DomainError(f"SubmapConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("window_rad", "free_margin_m", "free_penalty", "flip_weight",
                     "flip_floor", "exhaustive_views", "newest_power", "slack_weight",
                     "recent_m"):
            if not getattr(self, name) >= 0:
                raise DomainError(f"SubmapConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.levels <= 8:
            raise DomainError(f"SubmapConfig.levels must be in 0..8, got {self.levels}")
        offsets = np.asarray(self.query_offsets_m, dtype=float)
        if offsets.ndim != 2 or offsets.shape[1] != 2 or not np.all(np.isfinite(offsets)):
            raise DomainError("SubmapConfig.query_offsets_m must be (dx, dy) pairs in metres, "
                              f"got {self.query_offsets_m!r}")


class SubmapState(NamedTuple):
    """A causal local submap, oldest scan first.

    chunks: per kept scan, its (m, 2) endpoints in the odometry frame (metres);
    origins: per kept scan, its (2,) sensor position in the odometry frame; travel: per
    kept scan, the odometric path length (metres) from the first push; pose: (3,) the
    odometric pose of the newest scan, None before the first push.
    """

    chunks: tuple[np.ndarray, ...] = ()
    origins: tuple[np.ndarray, ...] = ()
    travel: tuple[float, ...] = ()
    pose: np.ndarray | None = None


class SubmapDescriptor(NamedTuple):
    """What a reading becomes: image (rings, sectors) float32 polar occupancy; key (rings,)
    float32 occupied fraction per ring; points (P, 2) float32 the submap's voxel centroids
    within match_radius_m in the robot frame (metres)."""

    image: np.ndarray
    key: np.ndarray
    points: np.ndarray


class DescriptorBank(NamedTuple):
    """N stored descriptors stacked for scoring: spectra (S//2 + 1, R, N) complex64 the
    complex conjugate of the FFT along sectors of the images normalised to unit Frobenius
    norm (zero images stay zero);
    keys (N, R) float32 and tree, a KD-tree over them; points the N verification point sets
    (P_n, 2) float64 within match_radius_m; search_points their voxel centroids on the
    search_voxel_m grid."""

    spectra: np.ndarray
    keys: np.ndarray
    tree: cKDTree
    points: tuple[np.ndarray, ...]
    search_points: tuple[np.ndarray, ...]


# --------------------------------------------------------------------------- submap


def submap_start(config: SubmapConfig) -> SubmapState:
    """The empty submap (before the first scan)."""
    if not isinstance(config, SubmapConfig):
        raise DomainError(f"config must be a SubmapConfig, got {type(config).__name__}")
    return SubmapState()


def submap_push(state: SubmapState, scan: LaserScan, odometric_pose, config: SubmapConfig
                ) -> SubmapState:
    """The submap after ``scan`` taken at ``odometric_pose``.

    Args:
        state: the submap so far.
        scan: the new scan; its endpoints within ``config.radius_m`` join the submap.
        odometric_pose: (3,) the robot's odometric pose (x, y metres, θ radians) at the scan.
        config: the model's constants.

    Returns:
        A new state: the scans whose odometric travel lies more than ``config.length_m``
        metres behind the new one are dropped (and the oldest beyond ``config.max_scans``);
        the new scan's endpoints are added in the odometry frame.  Cost O(beams + kept
        scans): nothing is rebuilt.
    """
    pose = check_pose(odometric_pose, "odometric_pose")
    if not isinstance(scan, LaserScan):
        raise DomainError(f"scan must be a LaserScan, got {type(scan).__name__}")
    if len(scan) == 0:
        raise DataError("scan has no beams")
    points = scan.points()
    points = points[np.einsum("ij,ij->i", points, points) < config.radius_m ** 2]
    world = to_frame(points, pose, inverse=False)
    world.setflags(write=False)
    pose.setflags(write=False)
    step = 0.0 if state.pose is None else math.hypot(*(pose[:2] - state.pose[:2]))
    now = (state.travel[-1] if state.travel else 0.0) + step
    first = max(0, len(state.chunks) + 1 - config.max_scans)
    while first < len(state.travel) and now - state.travel[first] > config.length_m:
        first += 1
    return SubmapState((*state.chunks[first:], world), (*state.origins[first:], pose[:2]),
                       (*state.travel[first:], now), pose)


def submap_points(state: SubmapState, config: SubmapConfig, within_m: float | None = None
                  ) -> np.ndarray:
    """(P, 2) float64 endpoints of the submap in the frame of its newest pose (metres),
    those within ``config.radius_m``, oldest scan first; (0, 2) for an empty submap.
    ``within_m``: only the scans of the last so many metres of travel."""
    if state.pose is None:
        return np.zeros((0, 2))
    chunks = state.chunks
    if within_m is not None:
        chunks = [c for c, t in zip(chunks, state.travel, strict=True)
                  if t >= state.travel[-1] - within_m]
    local = to_frame(np.concatenate(chunks), state.pose, inverse=True)
    return local[np.einsum("ij,ij->i", local, local) < config.radius_m ** 2]


# --------------------------------------------------------------------------- descriptor


def polar_descriptor(points, config: SubmapConfig) -> np.ndarray:
    """(rings, sectors) float32 polar occupancy of robot-frame points.

    Bin (i, j) is 1 when some point lies at range r ∈ [i, i + 1) · radius_m / rings and
    bearing φ ∈ [j, j + 1) · 2π / sectors (φ ∈ [0, 2π) counter-clockwise from ahead),
    else 0.  Rotating the points by k · 2π / sectors rolls the columns by k.

    Args:
        points: (P, 2) x, y in metres (robot frame).
        config: rings, sectors, radius_m.
    """
    points = check_points(points, "points")
    counts = K.polar_counts(points, config.radius_m, config.rings, config.sectors)
    return (counts > 0).astype(np.float32)


def ring_key(image) -> np.ndarray:
    """(rings,) float32 occupied fraction of each ring of a polar image (rings, sectors):
    invariant to any circular shift of its columns (a rotation by whole sectors)."""
    image = np.asarray(image, dtype=np.float32)
    if image.ndim != 2:
        raise DomainError(f"image must be (rings, sectors), got shape {image.shape}")
    return image.mean(axis=1)


def submap_descriptor(points, config: SubmapConfig) -> SubmapDescriptor:
    """The descriptor of a submap given by its robot-frame endpoints (P, 2), metres: polar
    image, ring key and the voxel centroids (edge ``voxel_m``) of the endpoints within
    ``match_radius_m``."""
    points = check_points(points, "points")
    image = polar_descriptor(points, config)
    near = points[np.einsum("ij,ij->i", points, points) < config.match_radius_m ** 2]
    return SubmapDescriptor(image, ring_key(image),
                            voxel_centroids(near, config.voxel_m).astype(np.float32))


def query_images(points, config: SubmapConfig) -> np.ndarray:
    """(A, rings, sectors) float32 polar images of robot-frame points (P, 2) seen from the A
    origins ``config.query_offsets_m`` (image a is :func:`polar_descriptor` of
    points − offset_a)."""
    points = check_points(points, "points")
    return np.stack([polar_descriptor(points - np.asarray(o), config)
                     for o in config.query_offsets_m])


def _normalise(images: np.ndarray) -> np.ndarray:
    norm = np.sqrt(np.einsum("...ij,...ij->...", images, images))
    return images / np.where(norm > 0, norm, 1.0)[..., None, None]


def _correlate(images: np.ndarray, conj_spectra: np.ndarray, sectors: int):
    """The best normalised correlation of A query images (A, R, S) with each of N references
    given by their conjugate spectra (K, R, N), over the images and the circular shifts:
    (best (N,), its image (N,), its shift (N,)); ties go to the first image and shift."""
    q = np.fft.rfft(_normalise(images.astype(np.float32)), axis=2)  # (A, R, K)
    cross = np.matmul(q.transpose(2, 0, 1), conj_spectra)           # (K, A, N)
    corr = np.fft.irfft(cross, n=sectors, axis=0)                    # (S, A, N)
    image = np.argmax(corr.max(axis=0), axis=0)
    columns = np.arange(corr.shape[2])
    best = corr[:, image, columns]                                   # (S, N)
    shift = np.argmax(best, axis=0)
    return best[shift, columns], image, shift


def descriptor_distances(query, references) -> tuple[np.ndarray, np.ndarray]:
    """Distances between a polar image and N others, minimised over circular column shifts.

    d_n = 1 − max_s Σ_ij q[i, j] · r_n[i, j − s] / (‖q‖ ‖r_n‖): the cosine distance of the
    images under the best shift (1 when either is empty), all shifts at once by FFT.

    Args:
        query: (R, S) image.
        references: (N, R, S) images.

    Returns:
        distances (N,) in [0, 1]; shifts (N,) int, the best s ∈ 0..S − 1: the query is
        the reference rolled by s columns, i.e. the reference's heading in the query's
        frame is s · 2π / S radians.
    """
    query = np.asarray(query, dtype=np.float32)
    references = np.asarray(references, dtype=np.float32)
    if query.ndim != 2 or references.ndim != 3 or references.shape[1:] != query.shape:
        raise DomainError(f"query (R, S) and references (N, R, S) disagree: shapes "
                          f"{query.shape} and {references.shape}")
    spectra = np.fft.rfft(_normalise(references), axis=2).transpose(2, 1, 0)
    best, _, shift = _correlate(query[None], np.conj(spectra), query.shape[1])
    return np.clip(1.0 - best, 0.0, 1.0), shift


def descriptor_bank(descriptors: Sequence[SubmapDescriptor],
                    config: SubmapConfig | None = None) -> DescriptorBank:
    """The N descriptors stacked for :func:`descriptor_scores`, :func:`retrieve` and
    :func:`verify` (build once per map change; O(N)); ``config`` (default
    ``SubmapConfig()``) gives match_radius_m and search_voxel_m for the stored points."""
    if len(descriptors) == 0:
        raise DataError("descriptors is empty: a bank needs at least one descriptor")
    config = config or SubmapConfig()
    images = _normalise(np.stack([d.image for d in descriptors]).astype(np.float32))
    spectra = np.ascontiguousarray(np.conj(np.fft.rfft(images, axis=2).transpose(2, 1, 0)))
    keys = np.stack([d.key for d in descriptors]).astype(np.float32)
    points = []
    for n, d in enumerate(descriptors):
        p = check_points(d.points, f"descriptors[{n}].points")
        points.append(p[np.einsum("ij,ij->i", p, p) < config.match_radius_m ** 2])
    return DescriptorBank(spectra.astype(np.complex64), keys, cKDTree(keys), tuple(points),
                          tuple(voxel_centroids(p, config.search_voxel_m) for p in points))


def _as_images(query, config: SubmapConfig) -> np.ndarray:
    images = np.asarray(query.image if isinstance(query, SubmapDescriptor) else query,
                        dtype=np.float32)
    if images.ndim == 2:
        images = images[None]
    if images.ndim != 3 or images.shape[1:] != (config.rings, config.sectors):
        raise DomainError(f"query images must be (A, {config.rings}, {config.sectors}), got "
                          f"shape {images.shape}")
    return images


def descriptor_scores(query, bank: DescriptorBank, config: SubmapConfig,
                      index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Log-likelihood-like descriptor scores of a query against the bank.

    s_n = −min_a d(image_a, stored_n) / distance_scale ≤ 0, d the distance of
    :func:`descriptor_distances` and a over the query's images.

    Args:
        query: a :class:`SubmapDescriptor`, an (R, S) image or (A, R, S) images from
            :func:`query_images` (image a seen from ``config.query_offsets_m[a]``).
        bank: N stored descriptors.
        config: distance_scale, sectors, query_offsets_m.
        index: (M,) int the references to score, default all N.

    Returns:
        scores (M,); guesses (M, 3) each reference's pose in the query's frame implied by
        the best image and shift: (offset_x, offset_y, shift · 2π / S wrapped to (−π, π]).
    """
    images = _as_images(query, config)
    spectra = bank.spectra if index is None else bank.spectra[:, :, index]
    best, a, shift = _correlate(images, spectra, config.sectors)
    heading = shift * (2.0 * math.pi / config.sectors)
    heading = np.where(heading > math.pi, heading - 2.0 * math.pi, heading)
    offsets = np.asarray(config.query_offsets_m, dtype=float)[:images.shape[0]]
    guesses = np.column_stack([offsets[a], heading])
    d = np.clip(1.0 - best, 0.0, 1.0)
    return -d / config.distance_scale, guesses


def retrieve(query, bank: DescriptorBank, config: SubmapConfig, allowed=None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The best ``config.top_k`` references for a query by :func:`descriptor_scores`.

    When at most ``config.exhaustive_views`` references may be returned, every one of them
    is scored (the exact top k by descriptor).  Otherwise the candidates scored are the
    union over the query's images of the ``config.candidates`` nearest ring keys
    (Euclidean, KD-tree): the ring key is a coarse summary, and a reference whose
    descriptor matches well but whose rings are filled differently (a submap seen over a
    shorter path, as at a log's start) can fall outside them.

    Args:
        query: as for :func:`descriptor_scores`.
        bank: N stored descriptors.
        config: exhaustive_views, candidates, top_k and the descriptor constants.
        allowed: optional (N,) bool, the references that may be returned (e.g. those far
            enough back in time); the key search then runs over them only.

    Returns:
        index (k,) into the bank, best first; scores (k,) descriptor scores; guesses (k, 3).
    """
    images = _as_images(query, config)
    n = bank.keys.shape[0]
    if allowed is not None:
        mask = np.asarray(allowed, dtype=bool)
        allowed = np.flatnonzero(mask)
        if allowed.size == 0:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
    total = n if allowed is None else allowed.size
    if total > config.exhaustive_views:
        keys = images.mean(axis=2)
        m = min(config.candidates, total)
        if allowed is None:
            _, near = bank.tree.query(keys, k=m)
            near = np.unique(np.asarray(near).reshape(-1))
        else:
            d = np.sum(np.square(bank.keys[allowed][None] - keys[:, None]), axis=2)
            near = np.unique(allowed[np.argpartition(d, m - 1, axis=1)[:, :m]].reshape(-1))
    elif allowed is None or 2 * total > n:
        near = None  # most of the bank: score all of it (no copy of its spectra)
    else:
        near = allowed
    scores, guesses = descriptor_scores(images, bank, config, near)
    if near is None:
        near = np.arange(n)
        if allowed is not None:
            scores = np.where(mask, scores, -np.inf)
    order = np.argsort(-scores, kind="stable")[: min(config.top_k, total)]
    return near[order], scores[order], guesses[order]


# --------------------------------------------------------------------------- verification


def recognise(state: SubmapState, bank: DescriptorBank, config: SubmapConfig, allowed=None
              ) -> tuple[SubmapDescriptor, Verification]:
    """One query step on the live submap: its descriptor, the bank's best candidates by
    descriptor (:func:`retrieve`, restricted to ``allowed`` (N,) bool when given) and their
    verification (:func:`verify`)."""
    points = submap_points(state, config)
    descriptor = submap_descriptor(points, config)
    index, _, guesses = retrieve(query_images(points, config), bank, config, allowed)
    return descriptor, verify(query_grid(state, config), bank, index, guesses, config)
