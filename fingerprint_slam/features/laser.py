"""Laser features of the thesis (§3.2): split-and-merge lines and corners.

Lines (Douglas–Peucker split and merge, §3.2.1.2, Fig. 3.3), per scan:

0. the returned beams are cut into clusters where the scan has no return, where two
   bearings are further apart than 1.5 beam steps (a blind zone) or where two neighbouring
   points are further apart than the adaptive breakpoint distance
   r·sin Δφ / sin(λ − Δφ) + 3σ (Borges & Aldon); a full 360° scan wraps around;
1. split: the chord between a cluster's first and last points; if the farthest point is
   more than ``epsilon`` from it, the cluster is split there, recursively;
2. merge: two consecutive pieces whose common chord has no point farther than
   ``epsilon`` are merged, until none is;
3. prune: pieces with fewer than ``min_points`` points or shorter than ``min_length``
   metres are dropped;
4. each piece gets its total-least-squares line (r, α) of eq. 3.1 (x cos α + y sin α = r,
   r >= 0) with the covariance of eq. 3.3, and its extremities: the end points projected
   on the line.

Corners (§3.4.2: "the extremity of a line segment") are the extremities that are
physical: where two kept lines of one cluster meet (the corner is their intersection),
or where a line ends and the next beam beyond it shows that the wall really stops (it
passes behind the line's extension, or has no return where the extension would have
given one).  Extremities that are only where the laser stopped seeing a wall -- the range
limit, a blind zone, a shadow cast by something nearer, or a wall that goes on with
beams too sparse to keep -- are not corners.  For a wall end seen against a farther
background the corner is placed where the line meets the ray halfway between the last
beam on the wall and the first beam past it.

Everything is in the robot frame: metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingerprint_slam.features._laser_kernels import fit_pieces, split_merge_pieces
from fingerprint_slam.features.uncertainty import corner_uncertainty
from fingerprint_slam.sensors import LaserScan

__all__ = [
    "Corner",
    "LineConfig",
    "LineSegment",
    "extract_corners",
    "extract_lines",
    "fit_line",
    "scan_clusters",
    "split_and_merge",
]


@dataclass(frozen=True)
class LineConfig:
    """Parameters of split-and-merge: epsilon (metres), breakpoint angle λ (degrees) and
    noise σ (metres), minimum points and length (metres) of a kept segment, how far
    (metres) a beam may be from a line's extension and still continue the line, and the
    smallest angle (degrees) between two lines meeting at a corner."""

    epsilon: float = 0.03
    breakpoint_lambda_deg: float = 10.0
    sigma: float = 0.005
    min_points: int = 6
    min_length: float = 0.3
    continuation: float = 0.06
    min_corner_angle_deg: float = 20.0


@dataclass(frozen=True)
class LineSegment:
    """A fitted line segment: polar line (r metres >= 0, α radians) of eq. 3.1, its 2×2
    covariance over (r, α) (eq. 3.3), extremities ``start``/``end`` (x, y metres) in beam
    order, the index range ``first..last`` of its beams in the scan and its point count."""

    r: float
    alpha: float
    covariance: np.ndarray
    start: tuple[float, float]
    end: tuple[float, float]
    first: int
    last: int
    n_points: int

    @property
    def length(self) -> float:
        """Distance between the extremities, metres."""
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> float:
        """Bearing of the line (radians, modulo π), α + π/2."""
        return (self.alpha + 0.5 * math.pi) % math.pi


@dataclass(frozen=True)
class Corner:
    """A laser corner: position (x, y metres, robot frame), bearing (radians), distance
    (metres), uncertainty (eq. 3.6–3.7) and kind "junction" (two lines meet) or "end"."""

    x: float
    y: float
    bearing: float
    distance: float
    uncertainty: float
    kind: str


# --------------------------------------------------------------------------- lines


def fit_line(points: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Total-least-squares line of (m, 2) points: (r, α, covariance) with
    x cos α + y sin α = r, r >= 0; the 2×2 covariance of (r, α) (eq. 3.3) assumes
    isotropic point noise of the fit's own residual variance."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    fit = fit_pieces(pts[:, 0].copy(), pts[:, 1].copy(), np.array([[0, pts.shape[0] - 1]]))[0]
    return float(fit[0]), float(fit[1]), np.array([[fit[2], fit[3]], [fit[3], fit[4]]])


def split_and_merge(points: np.ndarray, epsilon: float) -> list[tuple[int, int]]:
    """Pieces (i, j) (inclusive point indices, consecutive pieces share their split
    point) of an ordered cluster of (m, 2) points: recursive split on the chord's
    farthest point beyond ``epsilon`` metres, then merge of consecutive pieces."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.shape[0] == 0:
        return []
    starts, stops = np.array([0]), np.array([pts.shape[0] - 1])
    pieces = split_merge_pieces(pts[:, 0].copy(), pts[:, 1].copy(), starts, stops, float(epsilon))
    return [(int(i), int(j)) for i, j in pieces]


def _beam_steps(scan: LaserScan) -> tuple[float, bool]:
    """The nominal bearing step and whether the scan closes on itself (360°)."""
    a = scan.angles
    if a.size < 2:
        return math.inf, False
    step = float(np.median(np.diff(a)))
    wrap_gap = float(a[0] + 2.0 * math.pi - a[-1])
    return step, wrap_gap <= 1.5 * step


def scan_clusters(scan: LaserScan, config: LineConfig = LineConfig()) -> list[np.ndarray]:
    """Beam indices of each cluster of neighbouring returns, in scan order (step 0)."""
    valid = scan.valid
    beams = np.flatnonzero(valid)
    if beams.size == 0:
        return []
    step, closed = _beam_steps(scan)
    r, a = scan.ranges[beams], scan.angles[beams]
    x, y = r * np.cos(a), r * np.sin(a)
    lam = math.radians(config.breakpoint_lambda_deg)
    n = scan.angles.size
    nxt = np.roll(np.arange(beams.size), -1)
    dphi = (a[nxt] - a) % (2.0 * math.pi)
    jump = np.hypot(x[nxt] - x, y[nxt] - y)
    with np.errstate(invalid="ignore"):
        dmax = r * np.sin(dphi) / np.sin(np.maximum(lam - dphi, 1e-6)) + 3.0 * config.sigma
    consecutive = (beams[nxt] - beams) % n == 1
    cut = ~consecutive | (dphi > 1.5 * step) | (jump > dmax)
    if not closed:
        cut[-1] = True
    if not cut.any():
        # one closed ring of points: open it at the farthest return, which is a wall end
        # (the range along a straight wall has no interior maximum), and repeat that
        # point at the end so the last line and the first meet there
        start = int(np.argmax(r))
        ring = np.roll(beams, -start)
        return [np.concatenate([ring, ring[:1]])]
    # start after a cut, so a cluster running over the wrap-around stays whole
    first = (int(np.flatnonzero(cut)[-1]) + 1) % beams.size
    order = np.roll(np.arange(beams.size), -first)
    cut = cut[order]
    ends = np.flatnonzero(cut)
    clusters, start = [], 0
    for e in ends:
        clusters.append(beams[order[start : e + 1]])
        start = e + 1
    return clusters


def extract_lines(scan: LaserScan, config: LineConfig = LineConfig()) -> list[LineSegment]:
    """The line segments of a scan, cluster by cluster in scan order (steps 0–4)."""
    clusters = [c for c in scan_clusters(scan, config) if c.size >= config.min_points]
    if not clusters:
        return []
    beams = np.concatenate(clusters)
    r, a = scan.ranges[beams], scan.angles[beams]
    x, y = r * np.cos(a), r * np.sin(a)
    sizes = np.array([c.size for c in clusters])
    stops = np.cumsum(sizes) - 1
    starts = stops - sizes + 1
    pieces = split_merge_pieces(x, y, starts, stops, float(config.epsilon))
    pieces = pieces[pieces[:, 1] - pieces[:, 0] + 1 >= config.min_points]
    fits = fit_pieces(x, y, pieces)
    length = np.hypot(fits[:, 7] - fits[:, 5], fits[:, 8] - fits[:, 6])
    lines = []
    for (i, j), f in zip(
        pieces[length >= config.min_length], fits[length >= config.min_length], strict=True
    ):
        lines.append(
            LineSegment(
                r=float(f[0]),
                alpha=float(f[1]),
                covariance=np.array([[f[2], f[3]], [f[3], f[4]]]),
                start=(float(f[5]), float(f[6])),
                end=(float(f[7]), float(f[8])),
                first=int(beams[i]),
                last=int(beams[j]),
                n_points=int(j - i + 1),
            )
        )
    return lines


def _project(p: np.ndarray, r: float, alpha: float) -> tuple[float, float]:
    c, s = math.cos(alpha), math.sin(alpha)
    off = p[0] * c + p[1] * s - r
    return (float(p[0] - off * c), float(p[1] - off * s))


# --------------------------------------------------------------------------- corners


def _ray_line(bearing: float, r: float, alpha: float) -> float:
    """Distance along the ray at ``bearing`` to the line (r, α); inf if it never meets."""
    c = math.cos(bearing - alpha)
    return r / c if c > 1e-9 else math.inf


def _end_corner(
    scan: LaserScan,
    line: LineSegment,
    at_start: bool,
    step: float,
    closed: bool,
    config: LineConfig,
) -> tuple[float, float] | None:
    """Where the line's free end is a physical corner (see the module doc), else None."""
    n = scan.angles.size
    k = line.first if at_start else line.last
    j = k - 1 if at_start else k + 1
    if not closed and not 0 <= j < n:
        return None
    j %= n
    gap = abs((scan.angles[j] - scan.angles[k] + math.pi) % (2.0 * math.pi) - math.pi)
    if gap > 1.5 * step:  # blind zone: nothing is known beyond
        return None
    end = np.asarray(line.start if at_start else line.end)
    t_line = _ray_line(float(scan.angles[j]), line.r, line.alpha)
    valid = bool(scan.valid[j])
    if not valid:
        # the wall would have returned this beam had it gone on within range
        return _bisector_point(scan, k, j, line, at_start) if t_line < scan.max_range else None
    rj = float(scan.ranges[j])
    if abs(rj - t_line) <= config.continuation:
        # on the extension; the wall goes on unless the beam after it leaves the line
        # (then beam j just caught the other wall of a corner)
        j2 = j - 1 if at_start else j + 1
        if not closed and not 0 <= j2 < n:
            return None
        j2 %= n
        t2 = _ray_line(float(scan.angles[j2]), line.r, line.alpha)
        if not scan.valid[j2]:
            return None if t2 >= scan.max_range else tuple(end)
        if abs(float(scan.ranges[j2]) - t2) <= config.continuation:
            return None
        return tuple(end)
    pj = rj * np.array([math.cos(scan.angles[j]), math.sin(scan.angles[j])])
    rk = float(scan.ranges[k])
    dmax = (
        rk * math.sin(gap) / math.sin(max(math.radians(config.breakpoint_lambda_deg) - gap, 1e-6))
    )
    continuous = math.dist(tuple(pj), tuple(end)) <= dmax + 3.0 * config.sigma
    if continuous:
        return tuple(end)  # a short face we did not keep turns off here
    if rj < t_line:
        return None  # a jump to something nearer: a shadow, not an end
    return _bisector_point(scan, k, j, line, at_start)


def _bisector_point(
    scan: LaserScan, k: int, j: int, line: LineSegment, at_start: bool
) -> tuple[float, float]:
    """Where the line meets the ray halfway between its end beam k and the next beam j."""
    ak, aj = float(scan.angles[k]), float(scan.angles[j])
    mid = ak + 0.5 * ((aj - ak + math.pi) % (2.0 * math.pi) - math.pi)
    t = _ray_line(mid, line.r, line.alpha)
    if not math.isfinite(t):
        return line.start if at_start else line.end
    return (t * math.cos(mid), t * math.sin(mid))


def _intersection(p: LineSegment, q: LineSegment) -> tuple[float, float] | None:
    det = math.sin(q.alpha - p.alpha)
    if abs(det) < 1e-9:
        return None
    x = (p.r * math.sin(q.alpha) - q.r * math.sin(p.alpha)) / det
    y = (q.r * math.cos(p.alpha) - p.r * math.cos(q.alpha)) / det
    return (x, y)


def extract_corners(
    scan: LaserScan,
    lines: list[LineSegment] | None = None,
    config: LineConfig = LineConfig(),
    merge_distance: float = 0.1,
) -> list[Corner]:
    """The corners of a scan (see the module doc), sorted by bearing; corners closer than
    ``merge_distance`` metres are one."""
    if lines is None:
        lines = extract_lines(scan, config)
    step, closed = _beam_steps(scan)
    min_angle = math.radians(config.min_corner_angle_deg)
    points: list[tuple[tuple[float, float], str]] = []
    joined_start = set()
    for i, p in enumerate(lines):
        q = lines[(i + 1) % len(lines)] if lines else None
        if q is not None and q is not p and p.last == q.first:  # they share a split point
            angle = abs((q.alpha - p.alpha + math.pi / 2) % math.pi - math.pi / 2)
            if angle >= min_angle:
                point = _intersection(p, q)
                shared = np.asarray(p.end)
                if point is None or math.dist(point, tuple(shared)) > 0.3:
                    point = tuple(shared)
                points.append((point, "junction"))
            joined_start.add((i + 1) % len(lines))
            continue
        end = _end_corner(scan, p, False, step, closed, config)
        if end is not None:
            points.append((end, "end"))
    for i, p in enumerate(lines):
        if i in joined_start:
            continue
        start = _end_corner(scan, p, True, step, closed, config)
        if start is not None:
            points.append((start, "end"))
    corners: list[Corner] = []
    for (x, y), kind in points:
        if any(math.hypot(x - c.x, y - c.y) < merge_distance for c in corners):
            continue
        distance = math.hypot(x, y)
        corners.append(Corner(x, y, math.atan2(y, x), distance, corner_uncertainty(distance), kind))
    return sorted(corners, key=lambda c: c.bearing)
