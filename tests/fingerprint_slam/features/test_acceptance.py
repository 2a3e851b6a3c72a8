"""Acceptance of the feature extractors against the simulator's ground truth.

200 random poses (seed 0) in the built-in office world, at least 0.4 m from any
obstacle, with the default sensors (720-beam laser, σ = 5 mm; 720 × 60 panorama, pixel
noise σ = 0.02).  Matching is one-to-one, closest pairs first.

* Laser corners: recall over the *observable* true corners (wall ends, junctions, door
  leaf ends and furniture corners within 7.5 m, in line of sight, with at least 6 beams
  on their walls within 1 m), precision over the extracted corners against every corner
  in view (up to the 8 m range); a match is within 0.1 m.  Both must be >= 90 %.
* Vertical edges: recall over the true boundaries of contrast >= 0.03 (mean absolute
  R/G-mix difference per row across the boundary, 1.5 × the pixel noise), precision over
  the extracted edges against boundaries of contrast >= 0.01; a match is within 3°.
  Both must be >= 85 %.
* Colour patches: the true patches are runs of columns where one hue letter covers at
  least 9 of the 60 rows over at least 1.5°; a patch is right when an extracted patch of
  the same letter lies within the run widened by 3°.  >= 85 % must be right, and >= 85 %
  of the extracted patches must lie on a visible patch of their letter.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.features.laser import extract_corners
from fingerprint_slam.features.vision import colour_patches, vertical_edges
from fingerprint_slam.sim.camera import CameraConfig, render_panorama
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.sampling import random_poses
from fingerprint_slam.sim.truth import visible_boundaries, visible_corners, visible_patches
from fingerprint_slam.sim.world_file import load_world

POSES = 200
CORNER_TOL = 0.1
EDGE_TOL = math.radians(3.0)


def _match(distances: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """One-to-one pairs (row, column) with distance <= tol, closest first."""
    if distances.size == 0:
        return []
    rows, cols = np.nonzero(distances <= tol)
    order = np.argsort(distances[rows, cols], kind="stable")
    used_r, used_c, pairs = set(), set(), []
    for k in order:
        r, c = int(rows[k]), int(cols[k])
        if r not in used_r and c not in used_c:
            used_r.add(r)
            used_c.add(c)
            pairs.append((r, c))
    return pairs


def _angle_gaps(a, b) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.abs((a[:, None] - b[None, :] + math.pi) % (2 * math.pi) - math.pi)


def _patch_scores(geometry, pose, image, camera) -> tuple[int, int, int, int]:
    """(right, wanted, on a patch, found): true patches of >= 9 rows and >= 1.5° with an
    extracted patch of their letter within 3°, and extracted patches lying on a visible
    patch of their letter."""
    patches = colour_patches(image)
    visible = visible_patches(geometry, pose, camera, min_rows=1)
    wanted = [
        p for p in visible_patches(geometry, pose, camera, min_rows=9)
        if (p.high - p.low) % (2 * math.pi) >= math.radians(1.5)
    ]  # fmt: skip

    def hit(q, p) -> bool:
        return q.letter == p.letter and p.contains(q.azimuth, EDGE_TOL)

    right = sum(any(hit(q, p) for q in patches) for p in wanted)
    on_patch = sum(any(hit(q, p) for p in visible) for q in patches)
    return right, len(wanted), on_patch, len(patches)


@pytest.fixture(scope="module")
def office_scores() -> dict[str, tuple[int, int]]:
    world = load_world("office")
    geometry = compile_world(world)
    rng = np.random.default_rng(0)
    poses = random_poses(world, geometry, rng, POSES, min_clearance=0.4)
    camera = CameraConfig()
    counts = {k: [0, 0] for k in ("c_rec", "c_prec", "e_rec", "e_prec", "p_right", "p_prec")}
    for pose in poses:
        scan = simulate_scan(geometry, pose, rng=rng)
        image = render_panorama(geometry, pose, camera, rng=rng)
        rotation = np.array(
            [[math.cos(pose[2]), -math.sin(pose[2])], [math.sin(pose[2]), math.cos(pose[2])]]
        )

        in_view = visible_corners(geometry, pose, max_distance=8.0)
        truth_xy = (np.array([[c.x, c.y] for c in in_view]).reshape(-1, 2) - pose[:2]) @ rotation
        observable = np.array([c.observable and c.distance <= 7.5 for c in in_view], dtype=bool)
        found = np.array([[c.x, c.y] for c in extract_corners(scan)]).reshape(-1, 2)
        dist = np.hypot(*(found[:, None, :] - truth_xy[None, :, :]).transpose(2, 0, 1))
        pairs = _match(dist, CORNER_TOL)
        counts["c_prec"][0] += len(pairs)
        counts["c_prec"][1] += len(found)
        counts["c_rec"][0] += sum(observable[c] for _, c in pairs)
        counts["c_rec"][1] += int(observable.sum())

        boundaries = visible_boundaries(geometry, pose, camera)
        weak = [b.bearing for b in boundaries if b.strength >= 0.01]
        strong = np.array(
            [b.strength >= 0.03 for b in boundaries if b.strength >= 0.01], dtype=bool
        )
        edges = [e.azimuth for e in vertical_edges(image)]
        pairs = _match(_angle_gaps(edges, weak).reshape(len(edges), len(weak)), EDGE_TOL)
        counts["e_prec"][0] += len(pairs)
        counts["e_prec"][1] += len(edges)
        counts["e_rec"][0] += sum(strong[c] for _, c in pairs)
        counts["e_rec"][1] += int(strong.sum())

        right, wanted, on_patch, extracted = _patch_scores(geometry, pose, image, camera)
        counts["p_right"][0] += right
        counts["p_right"][1] += wanted
        counts["p_prec"][0] += on_patch
        counts["p_prec"][1] += extracted
    return {k: (v[0], v[1]) for k, v in counts.items()}


def _rate(score: tuple[int, int]) -> float:
    hits, total = score
    assert total > 0
    return hits / total


def test_laser_corners_within_10_cm_recall_and_precision_at_least_90_percent(office_scores):
    recall, precision = _rate(office_scores["c_rec"]), _rate(office_scores["c_prec"])
    assert office_scores["c_rec"][1] >= 1000  # about 8 observable corners per pose
    assert recall >= 0.90, f"corner recall {recall:.3f} {office_scores['c_rec']}"
    assert precision >= 0.90, f"corner precision {precision:.3f} {office_scores['c_prec']}"


def test_vertical_edges_within_3_degrees_recall_and_precision_at_least_85_percent(office_scores):
    recall, precision = _rate(office_scores["e_rec"]), _rate(office_scores["e_prec"])
    assert office_scores["e_rec"][1] >= 1000
    assert recall >= 0.85, f"edge recall {recall:.3f} {office_scores['e_rec']}"
    assert precision >= 0.85, f"edge precision {precision:.3f} {office_scores['e_prec']}"


def test_colour_patches_have_the_right_hue_letter_at_least_85_percent(office_scores):
    right, precision = _rate(office_scores["p_right"]), _rate(office_scores["p_prec"])
    assert office_scores["p_right"][1] >= 200
    assert right >= 0.85, f"right hue letter {right:.3f} {office_scores['p_right']}"
    assert precision >= 0.85, f"patch precision {precision:.3f} {office_scores['p_prec']}"


def test_colour_letters_survive_dimmer_light():
    """Hue and saturation do not change when the light dims (gain 0.6): 60 poses with the
    same criteria still give >= 85 % right letters and >= 85 % precision."""
    world = load_world("office")
    geometry = compile_world(world)
    rng = np.random.default_rng(11)
    camera = CameraConfig(gain=0.6)
    totals = np.zeros(4, dtype=int)
    for pose in random_poses(world, geometry, rng, 60, min_clearance=0.4):
        image = render_panorama(geometry, pose, camera, rng=rng)
        totals += _patch_scores(geometry, pose, image, camera)
    right, wanted_total, on_patch, found_total = (int(v) for v in totals)
    assert wanted_total >= 60 and found_total > 0
    assert right / wanted_total >= 0.85, (right, wanted_total)
    assert on_patch / found_total >= 0.85, (on_patch, found_total)
