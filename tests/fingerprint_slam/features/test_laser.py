"""Split-and-merge lines and corners (thesis §3.2), on synthetic and real scans."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fingerprint_slam.features.laser import (
    LineConfig,
    extract_corners,
    extract_lines,
    fit_line,
    scan_clusters,
    split_and_merge,
)
from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.sensors import LaserScan
from tests.conftest import shared_path


def _svd_line(points: np.ndarray) -> tuple[float, float]:
    """Oracle: the TLS normal is the right singular vector of the smallest singular value."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre)[2][-1]
    r = float(centre @ normal)
    if r < 0:
        r, normal = -r, -normal
    return r, math.atan2(normal[1], normal[0])


@settings(max_examples=50, deadline=None)
@given(
    st.floats(0.1, 5.0), st.floats(-math.pi, math.pi), st.floats(0.5, 4.0), st.integers(5, 60),
    st.integers(0, 2**31),
)  # fmt: skip
def test_fit_line_matches_the_svd_total_least_squares(r, alpha, length, n, seed):
    rng = np.random.default_rng(seed)
    normal = np.array([math.cos(alpha), math.sin(alpha)])
    tangent = np.array([-normal[1], normal[0]])
    s = rng.uniform(-length / 2, length / 2, n)
    pts = r * normal + s[:, None] * tangent + rng.normal(0, 0.01, (n, 2))
    got_r, got_alpha, cov = fit_line(pts)
    want_r, want_alpha = _svd_line(pts)
    assert got_r == pytest.approx(want_r, abs=1e-9)
    assert abs(math.remainder(got_alpha - want_alpha, 2 * math.pi)) < 1e-7
    assert got_r >= 0 and -math.pi <= got_alpha < math.pi
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_line_covariance_matches_monte_carlo():
    """eq. 3.3 by the fit's formula against the spread of 4000 noisy fits."""
    rng = np.random.default_rng(0)
    s = np.linspace(-1.0, 2.0, 40)
    base = np.column_stack([s, np.full_like(s, 1.5)])  # the line y = 1.5: r = 1.5, α = π/2
    fits = np.array([fit_line(base + rng.normal(0, 0.01, base.shape))[:2] for _ in range(4000)])
    empirical = np.cov(fits.T)
    predicted = fit_line(base + rng.normal(0, 0.01, base.shape))[2]
    np.testing.assert_allclose(np.diag(empirical), np.diag(predicted), rtol=0.15)
    assert empirical[0, 1] == pytest.approx(predicted[0, 1], rel=0.25)


def test_split_and_merge_finds_the_corners_of_a_polyline():
    # an L and then a straight run cut into many collinear points
    a = np.column_stack([np.linspace(0, 2, 21), np.zeros(21)])
    b = np.column_stack([np.full(20, 2.0), np.linspace(0.1, 2, 20)])
    c = np.column_stack([np.linspace(2.1, 4, 20), np.full(20, 2.0)])
    pts = np.concatenate([a, b, c])
    assert split_and_merge(pts, 0.01) == [(0, 20), (20, 40), (40, 60)]


def _max_offset(pts: np.ndarray) -> float:
    a, b = pts[0], pts[-1]
    e = (b - a) / np.linalg.norm(b - a)
    d = pts - a
    return float(np.abs(d[:, 0] * e[1] - d[:, 1] * e[0]).max())


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(2, 6))
def test_split_and_merge_laws_on_noisy_polylines(seed, corners):
    """Every piece fits within ε of its chord, consecutive pieces share their end point,
    and no two consecutive pieces could be merged (the merge step ran to the end)."""
    rng = np.random.default_rng(seed)
    vertices = np.cumsum(rng.uniform(-2, 2, (corners + 1, 2)), axis=0)
    pts = np.concatenate(
        [np.linspace(vertices[k], vertices[k + 1], 25, endpoint=False) for k in range(corners)]
    )
    pts = pts + rng.normal(0, 0.005, pts.shape)
    eps = 0.02
    pieces = split_and_merge(pts, eps)
    assert pieces[0][0] == 0 and pieces[-1][1] == len(pts) - 1
    for (_, j), (k, _) in itertools.pairwise(pieces):
        assert j == k
    for i, j in pieces:
        assert j - i < 2 or _max_offset(pts[i : j + 1]) <= eps
    for (i, _), (_, j) in itertools.pairwise(pieces):
        assert _max_offset(pts[i : j + 1]) > eps


def _scan_of(segments, pose=(0.0, 0.0, 0.0), max_range=8.0, res_deg=0.5):
    """A noise-free 360° scan of segments by brute-force intersection."""
    angles = np.radians(-180 + np.arange(round(360 / res_deg)) * res_deg)
    ranges = np.full(angles.size, max_range)
    for (x0, y0), (x1, y1) in segments:
        for i, a in enumerate(angles + pose[2]):
            d = np.array([math.cos(a), math.sin(a)])
            m = np.column_stack([d, [x0 - x1, y0 - y1]])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            t, s = np.linalg.solve(m, [x0 - pose[0], y0 - pose[1]])
            if t > 0 and 0 <= s <= 1 and t < ranges[i]:
                ranges[i] = t
    return LaserScan(angles, ranges, max_range=max_range)


def test_corners_of_a_room_are_its_vertices():
    room = [((-2, -1.5), (3, -1.5)), ((3, -1.5), (3, 2)), ((3, 2), (-2, 2)), ((-2, 2), (-2, -1.5))]
    scan = _scan_of(room)
    lines = extract_lines(scan)
    assert len(lines) == 4
    corners = extract_corners(scan, lines)
    got = sorted((round(c.x, 3), round(c.y, 3)) for c in corners)
    assert got == sorted([(-2, -1.5), (3, -1.5), (3, 2), (-2, 2)])
    assert all(c.kind == "junction" for c in corners)
    assert all(0.6 <= c.uncertainty <= 0.99 for c in corners)


def test_wall_end_against_background_is_a_corner_but_shadows_and_range_ends_are_not():
    # a near wall from (1, 1) to (1, 3) in front of a far wall x = 4 (y from -3 to 6)
    near = ((1, 1), (1, 3))
    far = ((4, -3), (4, 6))
    scan = _scan_of([near, far], max_range=8.0)
    corners = extract_corners(scan)
    pos = [(c.x, c.y) for c in corners]
    # the near wall's ends (1, 1) and (1, 3) are corners (seen against the far wall)
    for end in ((1, 1), (1, 3)):
        assert min(math.dist(p, end) for p in pos) < 0.05
    # the far wall's shadow edges (where the near wall hides it) are not corners
    for shadow in ((4, 4.0), (4, 12.0 / 3.0)):
        assert min(math.dist(p, shadow) for p in pos) > 0.3
    # the far wall's lower end (4, -3) is 5 m away and free; its upper end (4, 6) is
    # hidden behind the near wall
    assert min(math.dist(p, (4, -3)) for p in pos) < 0.05
    assert len(corners) == 3


def test_clusters_wrap_around_a_full_scan():
    room = [((-2, -1.5), (3, -1.5)), ((3, -1.5), (3, 2)), ((3, 2), (-2, 2)), ((-2, 2), (-2, -1.5))]
    clusters = scan_clusters(_scan_of(room))
    # one ring opened at the farthest return, a room corner, which closes it again
    assert len(clusters) == 1 and clusters[0].size == 721
    assert clusters[0][0] == clusters[0][-1]
    assert len(set(clusters[0].tolist())) == 720


def _freiburg():
    return list(read_carmen_scans(shared_path("carmen/freiburg-079-corrected.log.gz")))


@pytest.fixture(scope="module")
def freiburg():
    return _freiburg()


def test_split_and_merge_runs_on_every_freiburg_scan(freiburg):
    config = LineConfig()
    total = 0
    for scan in freiburg:
        lines = extract_lines(scan, config)
        total += len(lines)
        for line in lines:
            assert line.n_points >= config.min_points and line.length >= config.min_length
            assert math.isfinite(line.r) and math.isfinite(line.alpha)
    assert len(freiburg) == 4791
    assert total > 4791 * 3  # an office building: several walls in view from every pose


def test_corridor_lines_of_freiburg_are_parallel(freiburg):
    """Scans 220–340 of freiburg-079: the logged pose runs 13 m straight along a corridor
    (heading ≈ 176°, within 0.15 m of a straight line).  Every line of at least 1.5 m
    running within 20° of that direction is, in the world frame (logged pose), within 3°
    of the median direction of them all, and in each scan the lines are parallel within
    3° of each other."""
    directions = []
    for scan in freiburg[220:341]:
        heading = scan.pose[2]
        mine = []
        for line in extract_lines(scan):
            if line.length < 1.5:
                continue
            world = math.degrees((line.direction + heading) % math.pi)
            offset = (world - 176.0 + 90.0) % 180.0 - 90.0
            if abs(offset) < 20.0:
                mine.append(offset)
        if len(mine) >= 2:
            assert max(mine) - min(mine) <= 3.0
        directions += mine
    directions = np.array(directions)
    assert directions.size >= 50
    assert np.all(np.abs(directions - np.median(directions)) <= 3.0)
