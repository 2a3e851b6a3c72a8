"""The laser-submap place model: submap, polar descriptor, retrieval, scan matching."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DataError, DomainError
from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.place import _submap_kernels as K
from fingerprint_slam.place.laser_submap import (
    SubmapConfig,
    SubmapDescriptor,
    descriptor_bank,
    descriptor_distances,
    descriptor_scores,
    polar_descriptor,
    query_grid,
    query_images,
    recognise,
    retrieve,
    ring_key,
    scan_match,
    submap_descriptor,
    submap_points,
    submap_push,
    submap_start,
    verify,
)
from fingerprint_slam.place.submap_match import (
    match_grid,
    match_slack,
    reverse_quality,
    scan_match_grid,
    to_frame,
    voxel_centroids,
)
from fingerprint_slam.sensors import LaserScan
from tests.conftest import shared_path

CONFIG = SubmapConfig()
SECTOR = 2 * math.pi / CONFIG.sectors
RING = CONFIG.radius_m / CONFIG.rings


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose of b in a's frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    d = b[:2] - a[:2]
    theta = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], theta])


def _place(points: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack([c * points[:, 0] - s * points[:, 1] + pose[0],
                     s * points[:, 0] + c * points[:, 1] + pose[1]], axis=1)


@pytest.fixture(scope="module")
def fr079():
    path = shared_path("carmen/freiburg-079-corrected.log.gz")
    return list(itertools.islice(read_carmen_scans(path), 400))


# --------------------------------------------------------------------------- descriptor


@st.composite
def polar_scans(draw):
    """A scan whose endpoints lie at least 1 % of a bin away from every polar bin edge,
    so that rounding cannot move a point across an edge, and a rotation in sectors."""
    sectors = draw(st.lists(st.integers(0, CONFIG.sectors // 2 - 1), min_size=1, max_size=30,
                            unique=True))
    bearings, ranges = [], []
    for j in sorted(sectors):
        fraction = draw(st.floats(0.01, 0.99))
        bearings.append((j + fraction) * SECTOR - math.pi / 2)
        ring = draw(st.integers(0, CONFIG.rings - 1))
        ranges.append((ring + draw(st.floats(0.01, 0.99))) * RING)
    k = draw(st.integers(0, CONFIG.sectors - 1))
    return np.array(bearings), np.array(ranges), k


@settings(max_examples=60, deadline=None)
@given(polar_scans())
def test_rotating_the_scan_rolls_the_descriptor_by_the_reported_shift(case):
    bearings, ranges, k = case
    scan = LaserScan(bearings, ranges, max_range=100.0)
    turned = LaserScan(bearings + k * SECTOR, ranges, max_range=100.0)
    image = polar_descriptor(scan.points(), CONFIG)
    rotated = polar_descriptor(turned.points(), CONFIG)
    np.testing.assert_array_equal(rotated, np.roll(image, k, axis=1))
    distance, shift = descriptor_distances(rotated, image[None])
    assert distance[0] == pytest.approx(0.0, abs=1e-5)
    assert shift[0] == k
    # the key is invariant to the rotation
    np.testing.assert_array_equal(ring_key(rotated), ring_key(image))
    # and the heading the scores report is the rotation, reference in the query's frame
    _, guesses = descriptor_scores(image, descriptor_bank([submap_descriptor(
        turned.points(), CONFIG)]), CONFIG)
    expected = math.remainder(-k * SECTOR, 2 * math.pi)
    assert math.isclose(math.remainder(guesses[0, 2] - expected, 2 * math.pi), 0.0,
                        abs_tol=1e-9)


def test_fft_distances_equal_the_brute_force_over_all_shifts():
    rng = np.random.default_rng(3)
    query = (rng.random((CONFIG.rings, CONFIG.sectors)) < 0.2).astype(np.float32)
    refs = (rng.random((7, CONFIG.rings, CONFIG.sectors)) < 0.2).astype(np.float32)
    refs[3] = 0.0  # an empty reference has distance 1
    distances, shifts = descriptor_distances(query, refs)
    for n, ref in enumerate(refs):
        norm = np.linalg.norm(query) * np.linalg.norm(ref)
        corr = [np.sum(query * np.roll(ref, s, axis=1)) / norm if norm else 0.0
                for s in range(CONFIG.sectors)]
        assert distances[n] == pytest.approx(1.0 - max(corr), abs=1e-5)
        if norm:
            assert corr[shifts[n]] == pytest.approx(max(corr), abs=1e-5)


def test_ring_key_is_the_occupied_fraction_per_ring():
    image = np.zeros((CONFIG.rings, CONFIG.sectors), np.float32)
    image[2, :15] = 1
    key = ring_key(image)
    assert key[2] == pytest.approx(0.25) and key.sum() == pytest.approx(0.25)


# --------------------------------------------------------------------------- submap


def _synthetic_drive(rng, n):
    poses = np.cumsum(np.column_stack([rng.uniform(0.0, 0.6, n), rng.uniform(-0.3, 0.3, n),
                                       rng.uniform(-0.4, 0.4, n)]), axis=0)
    scans = []
    for _ in range(n):
        beams = int(rng.integers(2, 40))
        angles = np.sort(rng.uniform(-math.pi / 2, math.pi / 2, beams)) + np.arange(beams) * 1e-9
        ranges = rng.uniform(0.1, 60.0, beams)
        ranges[rng.random(beams) < 0.1] = 80.0  # no return
        scans.append(LaserScan(angles, ranges, max_range=80.0))
    return poses, scans


@pytest.mark.parametrize("config", [CONFIG, SubmapConfig(length_m=1.5, max_scans=4)])
def test_incremental_submap_equals_the_brute_force_transform(config):
    rng = np.random.default_rng(7)
    poses, scans = _synthetic_drive(rng, 25)
    state = submap_start(config)
    travel = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    for t, (scan, pose) in enumerate(zip(scans, poses, strict=True)):
        state = submap_push(state, scan, pose, config)
        kept = [k for k in range(t + 1) if travel[t] - travel[k] <= config.length_m]
        kept = kept[-config.max_scans:]
        # a scan keeps the endpoints within radius_m of where it was taken
        own = [scans[k].points() for k in kept]
        own = [p[np.hypot(p[:, 0], p[:, 1]) < config.radius_m] for p in own]
        world = np.concatenate([_place(p, poses[k]) for p, k in zip(own, kept, strict=True)])
        c, s = math.cos(pose[2]), math.sin(pose[2])
        d = world - pose[:2]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        local = local[np.hypot(local[:, 0], local[:, 1]) < config.radius_m]
        assert len(state.chunks) == len(kept)
        np.testing.assert_allclose(submap_points(state, config), local, atol=1e-9)
        # the recent scans alone: those of the last 0.75 m of travel
        recent = [k for k in kept if travel[t] - travel[k] <= 0.75 + 1e-12]
        world = np.concatenate([_place(own[kept.index(k)], poses[k]) for k in recent])
        d = world - pose[:2]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        local = local[np.hypot(local[:, 0], local[:, 1]) < config.radius_m]
        np.testing.assert_allclose(submap_points(state, config, 0.75), local, atol=1e-9)


def test_empty_submap_has_no_points():
    assert submap_points(submap_start(CONFIG), CONFIG).shape == (0, 2)


# --------------------------------------------------------------------------- scan matching


def test_branch_and_bound_is_exact():
    rng = np.random.default_rng(11)
    grid = rng.random((40, 48)).astype(np.float32) ** 4
    grid[:4], grid[:, :4], grid[-4:], grid[:, -4:] = 0, 0, 0, 0
    pyramid = K.max_pyramid(grid, 2)
    cells = rng.integers(12, 30, size=(3, 25, 2))
    window = 6
    r, ox, oy, score = K.branch_and_bound(pyramid, cells, np.full(3, 25), window, -1.0)
    best = max((grid[cells[k, :, 1] + y, cells[k, :, 0] + x].mean(), k, x, y)
               for k in range(3) for x in range(-window, window + 1)
               for y in range(-window, window + 1))
    assert score == pytest.approx(best[0], rel=1e-6)
    assert (r, ox, oy) == best[1:]


def test_scan_match_recovers_a_known_offset_of_a_real_scan(fr079):
    points = fr079[100].points()
    truth = np.array([0.42, -0.31, math.radians(7.0)])
    # b's points are a's seen from the pose `truth`: p_a = R p_b + t
    c, s = math.cos(truth[2]), math.sin(truth[2])
    d = points - truth[:2]
    moved = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    pose, quality = scan_match(points, moved, (0.0, 0.0, 0.0), CONFIG)
    assert np.hypot(*(pose[:2] - truth[:2])) < 0.04
    assert abs(pose[2] - truth[2]) < math.radians(0.6)
    assert quality > 0.85


def test_scan_match_recovers_the_offset_between_two_real_scans(fr079):
    a, b = fr079[200], fr079[212]
    truth = _relative(a.pose, b.pose)
    assert np.hypot(*truth[:2]) > 0.3  # the robot moved between the two scans
    guess = truth + np.array([0.5, -0.4, math.radians(-6.0)])
    pose, quality = scan_match(a.points(), b.points(), guess, CONFIG)
    assert np.hypot(*(pose[:2] - truth[:2])) < 0.08
    assert abs(math.remainder(pose[2] - truth[2], 2 * math.pi)) < math.radians(1.5)
    # a scan of another place matches worse
    other = fr079[390]
    assert np.hypot(*(other.pose[:2] - a.pose[:2])) > 5.0
    _, worse = scan_match(a.points(), other.points(), guess, CONFIG)
    assert worse < quality - 0.2


def test_free_space_penalises_points_seen_through(fr079):
    scan = fr079[50]
    points = scan.points()
    grid = match_grid(points, CONFIG, np.zeros((1, 2)), np.zeros(len(points), np.int64))
    plain = match_grid(points, CONFIG)
    half = points * 0.5  # halfway along the rays: free space seen by the scan
    _, q_free = scan_match_grid(grid, half, (0, 0, 0), SubmapConfig(window_m=0.1,
                                                                     window_rad=0.0))
    _, q_plain = scan_match_grid(plain, half, (0, 0, 0), SubmapConfig(window_m=0.1,
                                                                       window_rad=0.0))
    assert q_free < 0 <= q_plain
    assert reverse_quality(grid, points, (0, 0, 0), CONFIG) > 0.8


def test_recognise_finds_the_place_seen_a_few_scans_earlier(fr079):
    state = submap_start(CONFIG)
    states, descriptors = [], []
    for scan in fr079[:300]:
        state = submap_push(state, scan, scan.pose, CONFIG)
        states.append(state)
        descriptors.append(submap_descriptor(submap_points(state, CONFIG), CONFIG))
    bank = descriptor_bank(descriptors[:280])
    query = states[290]
    allowed = np.zeros(280, bool)
    allowed[::3] = True
    _, verified = recognise(query, bank, CONFIG, allowed)
    best = verified.index[0]
    assert allowed[best]
    truth = _relative(fr079[290].pose, fr079[best].pose)
    assert np.hypot(*(verified.poses[0, :2] - truth[:2])) < 0.15
    assert verified.scores[0] <= 0 and np.all(np.diff(verified.support) <= 0)
    index, scores, _ = retrieve(query_images(submap_points(query, CONFIG), CONFIG), bank,
                                CONFIG)
    assert index.size == CONFIG.top_k and np.all(scores <= 0)
    grid = query_grid(query, CONFIG)
    assert grid.points.shape[1] == 2


def _random_bank(n: int, seed: int):
    rng = np.random.default_rng(seed)
    images = (rng.random((n, CONFIG.rings, CONFIG.sectors)) < 0.15).astype(np.float32)
    points = np.zeros((1, 2), np.float32)
    bank = descriptor_bank([SubmapDescriptor(im, ring_key(im), points) for im in images])
    query = (rng.random((len(CONFIG.query_offsets_m), CONFIG.rings, CONFIG.sectors)) < 0.15)
    return bank, query.astype(np.float32), rng


@pytest.mark.parametrize("share", [None, 0.3, 0.8])
def test_exhaustive_retrieval_is_the_top_k_of_every_allowed_descriptor_score(share):
    bank, query, rng = _random_bank(300, 5)
    allowed = None if share is None else rng.random(300) < share
    index, scores, guesses = retrieve(query, bank, CONFIG, allowed)
    every, every_guess = descriptor_scores(query, bank, CONFIG)
    if allowed is not None:
        every = np.where(allowed, every, -np.inf)
    expected = np.argsort(-every, kind="stable")[:CONFIG.top_k]
    np.testing.assert_array_equal(index, expected)
    np.testing.assert_allclose(scores, every[expected], rtol=1e-6)
    np.testing.assert_allclose(guesses, every_guess[expected])
    assert allowed is None or allowed[index].all()


def test_a_bank_above_the_exhaustive_size_is_searched_by_ring_keys_only():
    bank, query, _ = _random_bank(300, 6)
    keyed = SubmapConfig(exhaustive_views=299, candidates=5)
    index, scores, _ = retrieve(query, bank, keyed)
    keys = query.mean(axis=2)
    near = set()
    for key in keys:
        near |= set(np.argsort(np.sum((bank.keys - key) ** 2, axis=1))[:5].tolist())
    assert set(index.tolist()) <= near and index.size == min(keyed.top_k, len(near))
    # the exhaustive search finds references at least as good, rank by rank
    _, best, _ = retrieve(query, bank, CONFIG)
    assert np.all(best[:index.size] >= scores - 1e-9)
    allowed = np.zeros(300, bool)
    allowed[:100] = True
    index, _, _ = retrieve(query, bank, SubmapConfig(exhaustive_views=99, candidates=5),
                           allowed)
    assert np.all(index < 100) and index.size <= 5 * len(keys)


def _corridor_scan(length: float, half_width: float = 1.0) -> LaserScan:
    """A 360° scan of two parallel walls y = ±half_width, x ∈ [−length, length]."""
    bearings = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    with np.errstate(divide="ignore"):
        ranges = half_width / np.abs(np.sin(bearings))
    hit = np.abs(ranges * np.cos(bearings)) <= length
    return LaserScan(bearings, np.where(hit, ranges, 80.0), max_range=80.0)


def test_a_symmetric_corridor_is_ambiguous_and_loses_support():
    state = submap_push(submap_start(CONFIG), _corridor_scan(6.0), (0.0, 0.0, 0.0), CONFIG)
    bank = descriptor_bank([submap_descriptor(submap_points(state, CONFIG), CONFIG)])
    verified = verify(query_grid(state, CONFIG), bank, [0], [(0.0, 0.0, 0.0)], CONFIG)
    assert verified.quality[0] > 0.9
    assert verified.ambiguity[0] > 0.9  # the corridor matches turned by π as well
    assert verified.present[0] == 1.0  # newest_power 0: presence not computed
    assert verified.support[0] == pytest.approx(
        verified.quality[0] - CONFIG.flip_weight * verified.ambiguity[0])
    assert verified.scores[0] == pytest.approx(
        -(1 - verified.support[0]) / CONFIG.match_scale)
    alone = verify(query_grid(state, CONFIG), bank, [0], [(0.0, 0.0, 0.0)],
                   SubmapConfig(flip_weight=0.0, newest_power=0.0))
    assert alone.ambiguity[0] == 0.0 and alone.support[0] == alone.quality[0]


def test_slack_is_the_reverse_quality_a_displaced_match_keeps():
    """A long straight wall slides along itself (slack near 1, its ends lost); a closed
    room does not (moved 0.3 m along one axis it keeps the two walls along that axis,
    half of it); nothing explained: 0.  Against the reverse quality at the 8 displaced
    poses, computed directly."""
    along = np.linspace(-8.0, 8.0, 321)
    wall = np.column_stack([along, np.full_like(along, 1.5)])
    side = np.linspace(-2.0, 2.0, 81)
    room = np.concatenate([np.column_stack([side, np.full_like(side, s)]) for s in (-2, 2)]
                          + [np.column_stack([np.full_like(side, s), side]) for s in (-2, 2)])
    for points, low, high in ((wall, 0.97, 1.0), (room, 0.45, 0.55)):
        grid = match_grid(points, CONFIG)
        slack = match_slack(grid, points, (0.0, 0.0, 0.0), CONFIG)
        assert low <= slack <= high
        at = reverse_quality(grid, points, (0.0, 0.0, 0.0), CONFIG)
        moved = [reverse_quality(grid, points, (sign * 0.3 * math.cos(a),
                                                sign * 0.3 * math.sin(a), 0.0), CONFIG)
                 for a in np.arange(4) * math.pi / 4 for sign in (1, -1)]
        assert slack == pytest.approx(min(max(moved) / at, 1.0))
    far = match_grid(wall + np.array([0.0, 5.0]), CONFIG)
    assert match_slack(far, wall, (0.0, 0.0, 0.0), CONFIG) == 0.0


def test_presence_is_the_share_of_the_newest_scan_a_candidate_explains(fr079):
    # a query submap of scans along 3 m of the log; candidates: the same submap, and the
    # submap of its first scans only, which does not reach what the robot sees now
    poses = np.array([s.pose for s in fr079])
    travel = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    last = int(np.searchsorted(travel, 3.0))
    config = SubmapConfig(length_m=3.5, newest_power=1.0)
    state = submap_start(config)
    for scan in fr079[:last + 1]:
        state = submap_push(state, scan, scan.pose, config)
    early = submap_start(config)
    for scan in fr079[:3]:
        early = submap_push(early, scan, scan.pose, config)
    grid = query_grid(state, config)
    newest = to_frame(state.chunks[-1], state.pose, inverse=True)  # the last scan's points
    newest = newest[np.hypot(*newest.T) < config.match_radius_m]
    np.testing.assert_allclose(grid.newest, voxel_centroids(newest, config.voxel_m))
    assert grid.newest.shape[0] > 50
    bank = descriptor_bank([submap_descriptor(submap_points(state, config), config),
                            submap_descriptor(submap_points(early, config), config)], config)
    truth = _relative(fr079[last].pose, fr079[2].pose)
    verified = verify(grid, bank, [0, 1], [(0.0, 0.0, 0.0), truth], config)
    present = dict(zip(verified.index.tolist(), verified.present.tolist(), strict=True))
    assert present[0] > 0.9
    assert present[1] < present[0] - 0.2
    for k in range(2):
        assert verified.support[k] == pytest.approx(
            (verified.quality[k] - config.flip_weight * verified.ambiguity[k])
            * verified.present[k])
    # a grid without scans has no newest scan: presence 1
    plain = match_grid(submap_points(state, config), config)
    assert plain.newest.shape == (0, 2)
    assert np.all(verify(plain, bank, [0], [(0.0, 0.0, 0.0)], config).present == 1.0)
    # newest_power 0 (the default) leaves the presence out of the support
    off = verify(grid, bank, [0, 1], [(0.0, 0.0, 0.0), truth], replace(config, newest_power=0))
    assert np.all(off.present == 1.0)
    np.testing.assert_allclose(off.support, off.quality - config.flip_weight * off.ambiguity)


# --------------------------------------------------------------------------- bad input


def test_bad_input_raises_typed_errors_naming_the_argument():
    state = submap_start(CONFIG)
    scan = LaserScan([0.0, 0.1], [1.0, 2.0])
    with pytest.raises(DataError, match="scan"):
        submap_push(state, LaserScan(np.zeros(0), np.zeros(0)), (0, 0, 0), CONFIG)
    with pytest.raises(DomainError, match="odometric_pose"):
        submap_push(state, scan, (0.0, float("nan"), 0.0), CONFIG)
    with pytest.raises(DomainError, match="odometric_pose"):
        submap_push(state, scan, (0.0, 0.0), CONFIG)
    with pytest.raises(DataError, match="points"):
        polar_descriptor(np.array([[0.0, np.nan]]), CONFIG)
    with pytest.raises(DomainError, match="points"):
        polar_descriptor(np.zeros((3, 3)), CONFIG)
    with pytest.raises(DomainError, match="initial_guess"):
        scan_match(np.ones((3, 2)), np.ones((3, 2)), (0.0, np.inf, 0.0), CONFIG)
    with pytest.raises(DataError, match="descriptors"):
        descriptor_bank([])
    with pytest.raises(DomainError, match="length_m"):
        SubmapConfig(length_m=0.0)
    with pytest.raises(DomainError, match="references"):
        descriptor_distances(np.zeros((2, 3)), np.zeros((4, 2, 5)))
