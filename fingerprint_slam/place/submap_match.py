"""Correlative scan matching of laser submaps (Olson 2009; branch and bound, Hess et al. 2016).

The reference submap a becomes a :class:`MatchGrid`: a Gaussian likelihood field of its
endpoints, L(c) = max_k exp(−|c − p_k|² / 2σ²), in which the cells its rays crossed (free
space seen by a) hold −``free_penalty`` instead, and cells it never observed hold 0.  The
quality of a pose T of point set b in a's frame is the mean field value over b's points,
q(T) = (1/P) Σ_p F(T p) ∈ [−free_penalty, 1]: +1 for a point on a's surfaces, 0 for a
point where a saw nothing, negative for a point inside a's free space.  The best T is found
exactly, coarse (branch and bound over a max pyramid) then fine (exhaustive around the
coarse optimum).  See :func:`scan_match_grid` for the window and the two stages.

Frames: the pose (dx, dy, dθ) of b in a's frame maps b's points by
p_a = R(dθ) p_b + (dx, dy), metres and radians.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from bayesprog.errors import DataError, DomainError
from fingerprint_slam.place import _submap_kernels as K

if TYPE_CHECKING:
    from fingerprint_slam.place.laser_submap import DescriptorBank, SubmapConfig, SubmapState

__all__ = [
    "MatchGrid",
    "Verification",
    "check_points",
    "check_pose",
    "match_grid",
    "match_slack",
    "query_grid",
    "reverse_quality",
    "scan_match",
    "scan_match_grid",
    "to_frame",
    "verify",
    "voxel_centroids",
]


class Verification(NamedTuple):
    """Verified candidates, best first.

    index (k,) into the bank; poses (k, 3) each candidate's pose in the query's frame;
    quality (k,) ∈ [0, 1] the match quality at that pose (see :func:`verify`); ambiguity
    (k,) ∈ [0, 1] the quality of the best match with the candidate turned by π; present
    (k,) ∈ [0, 1] how much of the query's newest scan the placed candidate explains (1 when
    the query has no newest scan to explain, or newest_power is 0: not computed); support
    (k,) = (quality − flip_weight · ambiguity) · present^newest_power, the ranking key;
    scores (k,) = −(1 − max(support, 0)) / match_scale ≤ 0.
    """

    index: np.ndarray
    poses: np.ndarray
    quality: np.ndarray
    ambiguity: np.ndarray
    present: np.ndarray
    support: np.ndarray
    scores: np.ndarray


class MatchGrid(NamedTuple):
    """The fields of a reference submap.  pyramid (levels + 1, rows, cols) float32: the
    coarse field (cells of coarse_resolution_m) and its max pyramid; fine (3, f·rows,
    f·cols) float32: the fine field (cells of match_resolution_m, f = coarse / fine) and
    its max pyramid of 2 levels; x0, y0 their lower-left corner (metres, the reference's
    frame); points (P, 2) float64 the reference's voxel centroids; newest (Q, 2) float64
    the voxel centroids of its newest scan's endpoints ((0, 2) when the scans are not
    known or ``newest_power`` is 0)."""

    pyramid: np.ndarray
    fine: np.ndarray
    x0: float
    y0: float
    points: np.ndarray
    newest: np.ndarray = np.zeros((0, 2))


def check_pose(pose, name: str) -> np.ndarray:
    """``pose`` as a finite (3,) float array; DomainError naming ``name`` otherwise."""
    array = np.asarray(pose, dtype=float)
    if array.shape != (3,):
        raise DomainError(f"{name} must be (x, y, theta), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise DomainError(f"{name} must be finite, got {array.tolist()}")
    return array


def check_points(points, name: str) -> np.ndarray:
    """``points`` as a finite (P, 2) float array; DomainError (shape) or DataError (NaN/inf)
    naming ``name`` otherwise."""
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        raise DomainError(f"{name} must be (P, 2) x, y in metres, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise DataError(f"{name} contains NaN or inf")
    return array


def to_frame(points: np.ndarray, pose: np.ndarray, inverse: bool) -> np.ndarray:
    """(P, 2) points (P, 2) mapped by the pose (x, y, θ): p' = R(θ) p + (x, y), or by its
    inverse, p' = R(θ)ᵀ (p − (x, y)), when ``inverse`` (from the world into the pose's frame)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    if inverse:
        d = points - pose[:2]
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    return np.stack([c * points[:, 0] - s * points[:, 1] + pose[0],
                     s * points[:, 0] + c * points[:, 1] + pose[1]], axis=1)


def voxel_centroids(points: np.ndarray, edge: float) -> np.ndarray:
    """(V, 2) the centroid of the points (P, 2) in each occupied square voxel of ``edge``
    metres (axis-aligned in the points' frame)."""
    if points.shape[0] == 0:
        return np.zeros((0, 2))
    ij = np.floor(points / edge).astype(np.int64)
    code = (ij[:, 0] + (1 << 20)) * (1 << 21) + (ij[:, 1] + (1 << 20))
    _, inverse, counts = np.unique(code, return_inverse=True, return_counts=True)
    sums = np.zeros((counts.size, 2))
    np.add.at(sums, inverse.ravel(), points)
    return sums / counts[:, None]


def _within(points: np.ndarray, radius: float) -> np.ndarray:
    return points[np.einsum("ij,ij->i", points, points) < radius * radius]


def match_grid(points, config: SubmapConfig, origins=None, owner=None) -> MatchGrid:
    """The fields of a reference submap for :func:`scan_match_grid`.

    Field value at a cell centre c: L(c) = max_k exp(−|c − p_k|² / 2σ²) over the voxel
    centroids p_k (edge ``voxel_m``) of the points, set to 0 where below 0.05; the coarse
    field has σ = ``coarse_sigma_m``, the fine one σ = ``match_sigma_m``.

    Args:
        points: (P, 2) the reference's endpoints in its frame (metres); those beyond
            ``match_radius_m`` are left out.
        config: resolutions, spreads, window, pyramid depth, ``free_margin_m``,
            ``free_penalty``.
        origins: optional (K, 2) sensor positions (metres, same frame), oldest first; with
            ``owner`` (P,) int, the origin of each point: the coarse cells each ray
            crossed, up to ``free_margin_m`` short of its endpoint, hold −free_penalty
            where L is 0, in both fields, and the points of origin K − 1 are the newest
            scan (kept when ``newest_power`` > 0).  Without them the fields have no free
            space and there is no newest scan.

    Returns:
        The :class:`MatchGrid` over the bounding box of the points and origins, widened so
        that every cell outside it is 0 in every field and pyramid level.
    """
    points = check_points(points, "points")
    keep = np.einsum("ij,ij->i", points, points) < config.match_radius_m ** 2
    centroids = voxel_centroids(points[keep], config.voxel_m)
    fine = config.match_resolution_m
    factor = config.coarse_factor
    coarse = factor * fine
    extent = centroids if origins is None else np.concatenate(
        [centroids, np.asarray(origins, dtype=float).reshape(-1, 2)])
    if extent.shape[0] == 0:
        extent = np.zeros((1, 2))
    margin = 3.0 * max(config.coarse_sigma_m, config.match_sigma_m) + (
        (1 << config.levels) + 2) * coarse
    low = extent.min(axis=0) - margin
    shape = np.ceil((extent.max(axis=0) + margin - low) / coarse).astype(int)
    rows, cols = int(shape[1]), int(shape[0])
    x0, y0 = float(low[0]), float(low[1])
    newest = np.zeros((0, 2))
    fields = []
    for res, sigma, n in ((coarse, config.coarse_sigma_m, 1), (fine, config.match_sigma_m,
                                                                factor)):
        grid = K.splat_likelihood(centroids, x0, y0, res, rows * n, cols * n, sigma,
                                  math.ceil(3.0 * sigma / res))
        grid[grid < 0.05] = 0.0
        fields.append(grid)
    if origins is not None and owner is not None:
        free = K.mark_free(np.zeros((rows, cols), np.float32), np.asarray(origins, float),
                           points[keep], np.asarray(owner, dtype=np.int64)[keep], x0, y0,
                           coarse, config.free_margin_m, 1.0)
        penalty = np.float32(-config.free_penalty)
        fields[0] = np.where(fields[0] > 0, fields[0], penalty * free)
        free = np.repeat(np.repeat(free, factor, axis=0), factor, axis=1)
        fields[1] = np.where(fields[1] > 0, fields[1], penalty * free)
        if config.newest_power > 0:  # only verification's presence reads it
            last = np.asarray(owner)[keep] == len(origins) - 1
            newest = voxel_centroids(points[keep][last], config.voxel_m)
    return MatchGrid(K.max_pyramid(fields[0], config.levels), K.max_pyramid(fields[1], 2),
                     x0, y0, centroids, newest)


def _search(pyramid, points, thetas, dx, dy, grid, res, window, min_score):
    cells = K.discretise(points, thetas, float(dx), float(dy), grid.x0, grid.y0, res)
    counts = np.full(thetas.size, points.shape[0], dtype=np.int64)
    return K.branch_and_bound(pyramid, cells, counts, window, float(min_score))


def _match(grid: MatchGrid, pts: np.ndarray, search: np.ndarray, guess: np.ndarray,
           config: SubmapConfig, min_score: float) -> tuple[np.ndarray, float]:
    """:func:`scan_match_grid` on checked points within match_radius_m and their search
    voxel centroids."""
    if pts.shape[0] == 0:
        return guess, -config.free_penalty
    fine = config.match_resolution_m
    coarse = config.coarse_factor * fine
    n = math.floor(config.window_rad / config.angular_step_rad + 1e-9)
    thetas = guess[2] + config.angular_step_rad * np.arange(-n, n + 1)
    window = round(config.window_m / coarse)
    r, ox, oy, _ = _search(grid.pyramid, search, thetas, guess[0], guess[1], grid, coarse,
                           window, min_score)
    if r < 0:
        return guess, -config.free_penalty
    dx, dy = guess[0] + ox * coarse, guess[1] + oy * coarse
    thetas = thetas[r] + (config.angular_step_rad / 4.0) * np.arange(-2, 3)
    r, ox, oy, _ = _search(grid.fine, pts[::config.refine_stride], thetas, dx, dy, grid, fine,
                           config.refine_cells, -np.inf)
    dx, dy = dx + ox * fine, dy + oy * fine
    _, _, _, q = _search(grid.fine[:1], pts, thetas[r:r + 1], dx, dy, grid, fine, 0, -np.inf)
    theta = math.atan2(math.sin(thetas[r]), math.cos(thetas[r]))
    return np.array([dx, dy, theta]), float(q)


def scan_match_grid(grid: MatchGrid, points_b, initial_guess, config: SubmapConfig,
                    min_score: float = -np.inf) -> tuple[np.ndarray, float]:
    """Correlative scan matching of points b in a reference's :class:`MatchGrid`.

    The quality of a pose T of b is q(T) = (1/P) Σ_p F(T p), F a field, P b's points.
    Coarse stage: the exact best T (branch and bound) on the coarse field for b's points
    on a ``search_voxel_m`` voxel grid, over translations on coarse cells within ±window_m
    of the guess on each axis and rotations within ±window_rad every angular_step_rad.
    Fine stage: the exact best T on the fine field for every ``refine_stride``-th of b's
    points, translations on fine cells within ±``refine_cells`` fine cells and rotations
    within ±angular_step_rad / 2 (steps of angular_step_rad / 4) of the coarse optimum; its
    quality is then that of all of b's points.

    Args:
        grid: the reference's fields (:func:`match_grid`).
        points_b: (P, 2) b's points in b's frame (metres); those beyond ``match_radius_m``
            are dropped.
        initial_guess: (3,) (dx, dy, dθ), the centre of the search window.
        config: the window, resolutions and pyramid depth.
        min_score: the coarse stage only looks for poses whose coarse quality exceeds it.

    Returns:
        pose (3,) (dx, dy, dθ) of b in the reference's frame (dθ in [−π, π]) and its fine
        quality q ∈ [−free_penalty, 1]; the guess and −free_penalty when no coarse pose
        beats ``min_score`` or b has no point.
    """
    guess = check_pose(initial_guess, "initial_guess")
    pts = _within(check_points(points_b, "points_b"), config.match_radius_m)
    return _match(grid, pts, voxel_centroids(pts, config.search_voxel_m), guess, config,
                  min_score)


def reverse_quality(grid: MatchGrid, points_b, pose, config: SubmapConfig) -> float:
    """How much of the reference b explains at ``pose``: the mean over the reference's
    voxel centroids of exp(−d² / 2σ²), d the distance to the nearest of b's points placed at
    ``pose`` (0 beyond 3σ), σ = ``match_sigma_m``; in [0, 1]."""
    pts = _within(check_points(points_b, "points_b"), config.match_radius_m)
    pose = check_pose(pose, "pose")
    return float(K.mean_nearest_likelihood(grid.points, pts, pose[0], pose[1], pose[2],
                                           config.match_sigma_m))


def scan_match(points_a, points_b, initial_guess, config: SubmapConfig
               ) -> tuple[np.ndarray, float]:
    """The pose (dx, dy, dθ) of point set b in a's frame and its quality q ∈ [0, 1], the
    mean likelihood of b's points in a's Gaussian likelihood field (no free space; see
    :func:`scan_match_grid` for the search).

    Args:
        points_a: (Pa, 2) the reference points in a's frame (metres).
        points_b: (Pb, 2) the points to place, in b's frame (metres).
        initial_guess: (3,) the window's centre (dx, dy, dθ).
        config: search window and grids.
    """
    return scan_match_grid(match_grid(points_a, config), points_b, initial_guess, config)


#: the unit directions (query frame) a match is displaced along to measure its slack
_SLACK_DIRECTIONS = tuple((math.cos(a), math.sin(a))
                          for a in (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4))


def match_slack(grid: MatchGrid, points_b, pose, config: SubmapConfig) -> float:
    """How loosely a match is pinned down in translation: max over the 8 displacements δ
    of ±``slack_m`` metres along 0°, 45°, 90° and 135° (the query's frame) of
    q_r(pose + δ) / q_r(pose), clipped to [0, 1], q_r the reverse quality of
    :func:`reverse_quality` (how much of the query the placed reference b explains); 0
    when q_r(pose) is 0.

    Near 1 when b slides along the query without losing what it explains (a corridor
    without doors, a street between long walls): the match's position, and so the place
    it points to, is then known no better than the slide."""
    pts = _within(check_points(points_b, "points_b"), config.match_radius_m)
    x, y, theta = (float(v) for v in check_pose(pose, "pose"))
    sigma = config.match_sigma_m
    at = K.mean_nearest_likelihood(grid.points, pts, x, y, theta, sigma)
    if at <= 0:
        return 0.0
    step = config.slack_m
    moved = max(K.mean_nearest_likelihood(grid.points, pts, x + sign * step * cx,
                                          y + sign * step * cy, theta, sigma)
                for cx, cy in _SLACK_DIRECTIONS for sign in (1.0, -1.0))
    return min(moved / at, 1.0)


# --------------------------------------------------------------------------- verification


def query_grid(state: SubmapState, config: SubmapConfig) -> MatchGrid:
    """The matching fields of the live submap in its newest frame: the likelihood of its
    endpoints and the free space of its rays (see :func:`match_grid`)."""
    if state.pose is None:
        raise DataError("state is an empty submap: push a scan first")
    points = to_frame(np.concatenate(state.chunks), state.pose, inverse=True)
    owner = np.repeat(np.arange(len(state.chunks)), [c.shape[0] for c in state.chunks])
    origins = to_frame(np.stack(state.origins), state.pose, inverse=True)
    return match_grid(points, config, origins, owner)


def _match_quality(grid: MatchGrid, points: np.ndarray, search: np.ndarray,
                   guess: np.ndarray, config: SubmapConfig) -> tuple[np.ndarray, float]:
    pose, forward = _match(grid, points, search, guess, config, -np.inf)
    if forward <= 0:
        return pose, 0.0
    reverse = K.mean_nearest_likelihood(grid.points, points, pose[0], pose[1], pose[2],
                                        config.match_sigma_m)
    return pose, math.sqrt(forward * reverse)


def verify(grid: MatchGrid, bank: DescriptorBank, index, guesses, config: SubmapConfig
           ) -> Verification:
    """Scan-match the bank's candidates ``index`` (k,) in the query's fields ``grid``.

    Each candidate's points (``bank.points[n]``) are matched around its guess (``guesses``
    (k, 3) from :func:`~fingerprint_slam.place.laser_submap.retrieve`).  Its quality is
    √(max(q_f, 0) · q_r) ∈ [0, 1]: q_f the forward quality of :func:`scan_match_grid` (the
    candidate's points in the query's likelihood and free space), q_r the reverse quality
    of :func:`reverse_quality` (the query's points near the placed candidate's).  Its
    ambiguity is the same quality for the search around the
    guess turned by π (a corridor or a symmetric room also matches the wrong way round),
    searched only when the quality exceeds ``flip_floor`` (else 0).  Its presence is the
    mean over the query's newest scan (``grid.newest``) of exp(−d² / 2σ²), d the distance
    to the nearest of the placed candidate's points, σ = ``match_sigma_m``: a submap also
    holds the path that led to the place, and a candidate that shares that path but not
    what the robot sees now (a neighbouring place, the same crossing reached another way)
    explains the history and not the present.

    Returns:
        :class:`Verification`, re-ranked by support (best first).
    """
    index = np.asarray(index, dtype=np.int64).reshape(-1)
    guesses = np.asarray(guesses, dtype=float).reshape(-1, 3)
    poses = np.zeros((index.size, 3))
    quality = np.zeros(index.size)
    ambiguity = np.zeros(index.size)
    present = np.ones(index.size)
    for k, n in enumerate(index):
        points, search = bank.points[n], bank.search_points[n]
        poses[k], quality[k] = _match_quality(grid, points, search, guesses[k], config)
        if config.flip_weight > 0 and quality[k] > config.flip_floor:
            turned = guesses[k] + np.array([0.0, 0.0, math.pi])
            ambiguity[k] = _match_quality(grid, points, search, turned, config)[1]
        if config.newest_power > 0 and grid.newest.shape[0] and quality[k] > 0:
            present[k] = K.mean_nearest_likelihood(grid.newest, points, poses[k, 0],
                                                   poses[k, 1], poses[k, 2],
                                                   config.match_sigma_m)
    support = (quality - config.flip_weight * ambiguity) * present ** config.newest_power
    order = np.argsort(-support, kind="stable")
    return Verification(index[order], poses[order], quality[order], ambiguity[order],
                        present[order], support[order],
                        -(1.0 - np.maximum(support[order], 0.0)) / config.match_scale)
