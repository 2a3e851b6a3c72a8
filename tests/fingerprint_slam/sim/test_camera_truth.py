"""The rendered panorama and the ground truth of visible features, against hand geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.features.vision import rgb_to_hsi
from fingerprint_slam.sim.camera import (
    CEILING,
    FLOOR,
    SKY,
    CameraConfig,
    camera_elevations,
    render_columns,
    render_panorama,
)
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.truth import (
    true_hue,
    visible_boundaries,
    visible_corners,
    visible_patches,
)
from fingerprint_slam.sim.world_file import load_world, parse_world

from .conftest import box_room

CAM = CameraConfig()


def _band(geometry, pose, azimuth=0.0):
    _, ids, _ = render_columns(geometry, pose, np.array([azimuth]), CAM)
    return ids[:, 0]


def test_wall_band_rows_follow_the_elevation_of_its_top_and_bottom(box_world):
    _, g = box_world
    elevations = camera_elevations(CAM)
    for d in (1.0, 2.0, 3.5):  # the wall x = 0 seen looking along -x from x = d
        ids = _band(g, np.array([d, 1.0, math.pi]))
        wall = ids >= 0
        top, bottom = math.atan((2.5 - CAM.camera_height) / d), -math.atan(CAM.camera_height / d)
        expected = (elevations <= top) & (elevations >= bottom)
        assert np.array_equal(wall, expected)
        assert np.all(ids[~wall & (elevations > 0)] == CEILING)
        assert np.all(ids[~wall & (elevations < 0)] == FLOOR)


def test_rotating_the_robot_by_whole_columns_rolls_the_image(box_world):
    _, g = box_world
    step = 2 * math.pi / CAM.width
    a = render_panorama(g, np.array([2.0, 1.5, 0.4]))
    b = render_panorama(g, np.array([2.0, 1.5, 0.4 + 37 * step]))
    np.testing.assert_allclose(np.roll(b.pixels, 37, axis=1), a.pixels, atol=1e-6)


def test_shading_changes_brightness_not_hue(box_world):
    _, g = box_world
    # the box's faces x = 4 (normal -x) and y = 1.5 (normal -y) seen from (3, 0.6)
    pose = np.array([3.0, 0.6, 0.0])
    to_face = [math.atan2(2.0 - 0.6, 4.0 - 3.0), math.atan2(1.5 - 0.6, 4.2 - 3.0)]
    colours, ids, _ = render_columns(g, pose, np.array(to_face), CAM)
    # a row looking 15° down meets the faces below the box's 1 m top
    row = int(np.argmin(np.abs(camera_elevations(CAM) - math.radians(-15))))
    assert ids[row, 0] != ids[row, 1] and g.element[ids[row, 0]] == g.element[ids[row, 1]]
    hue, _, inten = rgb_to_hsi(colours[row])
    expected_hue, _ = true_hue(np.array([0.3, 0.3, 0.8]))
    np.testing.assert_allclose(hue, expected_hue, atol=0.05)
    assert abs(inten[0] - inten[1]) > 0.02


def test_illumination_gain_and_noise():
    world = load_world("office")
    g = compile_world(world)
    pose = np.array([10.0, 12.0, 0.0])
    dim = render_panorama(g, pose, CameraConfig(gain=0.5))
    full = render_panorama(g, pose)
    np.testing.assert_allclose(dim.pixels, 0.5 * full.pixels, atol=1e-6)
    tint = (1.1, 1.0, 0.8)  # a warmer light: red up, blue down
    warm = render_panorama(g, pose, CameraConfig(gain=0.7, tint=tint))
    np.testing.assert_allclose(warm.pixels, np.clip(0.7 * full.pixels * tint, 0, 1), atol=1e-6)
    noisy = render_panorama(g, pose, rng=np.random.default_rng(0))
    assert 0.015 < float((noisy.pixels - full.pixels).std()) < 0.021  # σ = 0.02, clipped at 0/1


def test_outdoors_the_sky_shows_above_the_buildings():
    g = compile_world(load_world("campus"))
    _, ids, _ = render_columns(g, np.array([23.0, 20.0, 0.0]), np.linspace(-3, 3, 12), CAM)
    assert (ids == SKY).any() and not (ids == CEILING).any()


def test_visible_corners_of_the_box_room(box_world):
    _, g = box_world
    corners = visible_corners(g, np.array([2.0, 2.0, 0.0]))
    found = {(round(c.x, 6), round(c.y, 6)) for c in corners}
    # the four room corners and the two box corners facing the robot; the far box corners
    # (5, 1.5) and (5, 2.5) are hidden behind the box
    assert found == {(0, 0), (6, 0), (6, 4), (0, 4), (4.0, 1.5), (4.0, 2.5)}
    assert all(c.observable for c in corners)
    by_pos = {(round(c.x, 6), round(c.y, 6)): c for c in corners}
    c = by_pos[(4.0, 1.5)]
    assert c.distance == pytest.approx(math.hypot(2, 0.5))
    assert c.bearing == pytest.approx(math.atan2(-0.5, 2.0))


def test_a_straight_junction_is_not_a_corner_but_a_free_end_is():
    raw = box_room(furniture=[])
    raw["walls"].append({"id": "stub", "polyline": [[3, 4], [3, 3]]})  # a partition end
    raw["doors"] = [{"id": "d", "from": [1, 0], "to": [2, 0], "state": "closed"}]
    g = compile_world(parse_world(raw))
    found = {(round(c.x, 6), round(c.y, 6)) for c in visible_corners(g, np.array([4.5, 1.5, 0.0]))}
    assert (3, 3) in found  # free end
    assert (3, 4) in found  # T junction: the stub and the wall make a corner seen from below
    assert (1, 0) not in found and (2, 0) not in found  # the closed leaf is flush with the wall


def test_occluded_and_far_corners_are_not_visible():
    raw = box_room(furniture=[])
    raw["walls"][0]["polygon"] = [[0, 0], [20, 0], [20, 4], [0, 4], [0, 0]]
    g = compile_world(parse_world(raw))
    found = {(round(c.x, 6), round(c.y, 6)) for c in visible_corners(g, np.array([2.0, 2.0, 0.0]))}
    assert found == {(0, 0), (0, 4)}  # (20, ·) are 18 m away, beyond the laser


def test_boundaries_are_the_box_edges_and_room_corners(box_world):
    _, g = box_world
    pose = np.array([2.0, 2.0, 0.0])
    strong = [b.bearing for b in visible_boundaries(g, pose) if b.strength >= 0.02]
    expected = [
        math.atan2(y - 2.0, x - 2.0)
        for x, y in ((4, 1.5), (4, 2.5), (0, 0), (6, 0), (6, 4), (0, 4))
    ]
    assert len(strong) == len(expected)
    for e in expected:
        assert min(abs(math.remainder(e - s, 2 * math.pi)) for s in strong) < 1e-6
    # the far corners of the box, hidden behind it, leave no boundary
    hidden = [math.atan2(y - 2.0, x - 2.0) for x, y in ((5, 1.5), (5, 2.5))]
    everything = [b.bearing for b in visible_boundaries(g, pose)]
    assert all(min(abs(h - b) for b in everything) > 1e-3 for h in hidden)


def test_a_poster_is_a_patch_of_its_hue_letter():
    raw = box_room(furniture=[])
    red = [0.6, 0.25, 0.25]
    raw["surfaces"] = [{"id": "p", "from": [2, 4], "to": [3, 4], "side": "right", "rgb": red}]
    g = compile_world(parse_world(raw))
    pose = np.array([2.5, 1.0, 0.0])
    patches = visible_patches(g, pose)
    assert [p.letter for p in patches] == ["A"]
    low, high = math.atan2(3.0, 0.5), math.atan2(3.0, -0.5)
    step = 2 * math.pi / CAM.width
    assert patches[0].low == pytest.approx(low, abs=step) and patches[0].high == pytest.approx(
        high, abs=step
    )
    assert patches[0].contains(math.pi / 2) and not patches[0].contains(0.0)


def test_true_hue_of_primaries():
    hue, sat = true_hue(
        np.array([[0.8, 0.2, 0.2], [0.2, 0.8, 0.2], [0.2, 0.2, 0.8], [0.5, 0.5, 0.5]])
    )
    np.testing.assert_allclose(hue[:3], [0.0, 256 / 3, 512 / 3], atol=1e-9)
    np.testing.assert_allclose(sat, [0.5, 0.5, 0.5, 0.0], atol=1e-12)
