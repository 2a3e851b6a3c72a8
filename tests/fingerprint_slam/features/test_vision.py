"""Colour space, hue letters, vertical edges and colour patches (thesis §3.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fingerprint_slam.features.uncertainty import (
    colour_uncertainty,
    corner_uncertainty,
    edge_uncertainty,
)
from fingerprint_slam.features.vision import (
    HUE_LETTERS,
    colour_patches,
    hsi_to_rgb,
    hue_letter,
    letter_rgb,
    rgb_to_hsi,
    vertical_edges,
)
from fingerprint_slam.fingerprint import hue_letter_angle
from fingerprint_slam.sensors import PanoramicImage
from fingerprint_slam.sim.truth import true_hue

W, H = 720, 60


def _panorama(pixels: np.ndarray) -> PanoramicImage:
    return PanoramicImage(pixels, -math.pi + (np.arange(W) + 0.5) * 2 * math.pi / W)


def _column(azimuth_deg: float) -> int:
    return round((azimuth_deg + 180.0) / 360.0 * W - 0.5)


unit = st.integers(0, 1000).map(lambda k: k / 1000)  # image values (no denormals)


@settings(max_examples=200, deadline=None)
@given(unit, unit, unit)
def test_rgb_to_hsi_agrees_with_the_chromaticity_angle(r, g, b):
    hue, sat, inten = rgb_to_hsi(np.array([r, g, b]))
    want_hue, want_sat = true_hue(np.array([r, g, b]))
    assert float(inten) == pytest.approx((r + g + b) / 3, abs=1e-6)
    assert float(sat) == pytest.approx(float(want_sat), abs=1e-5)
    if float(want_sat) > 1e-3:
        assert abs((float(hue) - float(want_hue) + 128) % 256 - 128) < 0.02


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 359.9), st.floats(0.05, 0.9), st.floats(0.1, 1.0))
def test_hsi_round_trip(hue_deg, saturation, fraction):
    intensity = fraction / (1 + 2 * saturation)  # inside the RGB cube for every hue
    rgb = hsi_to_rgb(hue_deg, saturation, intensity)
    hue, sat, inten = rgb_to_hsi(np.array(rgb))
    # the hue is an arccos in float32: near 0° its error grows to sqrt(2 ε32) ≈ 5e-4 rad
    # (0.02 of the 256 steps), which the example hue 0.002° reached
    assert abs((float(hue) - hue_deg * 256 / 360 + 128) % 256 - 128) < 0.03
    assert float(sat) == pytest.approx(saturation, abs=1e-5)
    assert float(inten) == pytest.approx(intensity, abs=1e-6)
    with pytest.raises(ValueError, match="outside the RGB cube"):
        hsi_to_rgb(hue_deg, saturation, 1.0)  # a saturated colour cannot be that bright


def test_hue_letter_table_of_fig_3_11():
    # the 8 bins of Fig. 3.11 at hue 32·b and the in-between letters at 16·(2b + 1)
    for i, letter in enumerate(HUE_LETTERS):
        assert hue_letter(16.0 * i) == letter
        assert hue_letter_angle(letter) == pytest.approx(i * math.pi / 8)
        assert rgb_to_hsi(np.array(letter_rgb(letter)))[0] == pytest.approx(16.0 * i, abs=1e-3)
    assert [hue_letter(h) for h in (0, 32, 64, 96, 128, 160, 192, 224)] == list("ACEGIKMO")
    assert hue_letter(7.9) == "A" and hue_letter(8.1) == "B" and hue_letter(250) == "A"


def _scene(rng, noise=0.02):
    """A grey wall band with three vertical boundaries at -100°, 10°, 95°."""
    pixels = np.full((H, W, 3), 0.8)
    pixels[40:] = 0.35  # floor
    pixels[:8] = 0.95  # ceiling
    pixels[8:40, _column(-100) : _column(10)] = 0.55
    pixels[8:40, _column(10) : _column(95)] = 0.7
    return _panorama(np.clip(pixels + rng.normal(0, noise, pixels.shape), 0, 1))


def test_vertical_edges_are_found_at_the_boundaries():
    edges = vertical_edges(_scene(np.random.default_rng(0)))
    got = sorted(math.degrees(e.azimuth) for e in edges)
    assert len(got) == 3
    for want, g in zip((-100, 10, 95), got, strict=True):
        assert abs(g - want) < 1.0
    assert all(0.6 <= e.uncertainty <= 0.99 for e in edges)


def test_a_uniform_noisy_image_has_no_edges():
    rng = np.random.default_rng(1)
    pixels = np.full((H, W, 3), 0.7) + rng.normal(0, 0.02, (H, W, 3))
    assert vertical_edges(_panorama(np.clip(pixels, 0, 1))) == []


def test_edges_are_regrouped_within_the_minimum_separation():
    rng = np.random.default_rng(2)
    pixels = np.full((H, W, 3), 0.8)
    a, b = _column(20.0), _column(21.0)  # two boundaries 1° apart: one edge
    pixels[:, a:b] = 0.3
    edges = vertical_edges(_panorama(np.clip(pixels + rng.normal(0, 0.01, pixels.shape), 0, 1)))
    assert len(edges) == 1 and abs(math.degrees(edges[0].azimuth) - 20.5) < 1.0


def _patch_image(blocks, rng, noise=0.02):
    pixels = np.full((H, W, 3), 0.75)
    for (lo, hi), rgb in blocks:
        pixels[10:45, _column(lo) : _column(hi)] = rgb
    return _panorama(np.clip(pixels + rng.normal(0, noise, pixels.shape), 0, 1))


@pytest.mark.parametrize("letter", HUE_LETTERS)
def test_a_block_of_one_hue_gives_its_letter(letter):
    """Even letters come from one bin; odd ones from fusing the votes of two (Fig. 3.15)."""
    image = _patch_image([((-30, -10), letter_rgb(letter))], np.random.default_rng(3))
    patches = colour_patches(image)
    assert [p.letter for p in patches] == [letter]
    assert abs(math.degrees(patches[0].azimuth) + 20) < 1.5
    assert 0.6 <= patches[0].uncertainty <= 0.99


def test_grey_and_washed_out_colours_give_no_patch():
    grey = (0.5, 0.5, 0.5)
    pale = hsi_to_rgb(0.0, 0.1, 0.6)  # saturation below the threshold
    dark = hsi_to_rgb(120.0, 0.6, 0.04)  # too dark for its hue to count
    image = _patch_image(
        [((-60, -40), grey), ((0, 20), pale), ((60, 80), dark)], np.random.default_rng(4)
    )
    assert colour_patches(image) == []


def test_separate_patches_keep_their_letters_and_order():
    blocks = [
        ((-150, -130), letter_rgb("A")),
        ((-20, 0), letter_rgb("E")),
        ((100, 115), letter_rgb("K")),
    ]
    patches = colour_patches(_patch_image(blocks, np.random.default_rng(5)))
    assert [p.letter for p in patches] == ["A", "E", "K"]


def test_uncertainty_follows_eq_3_6_3_7():
    assert edge_uncertainty(0.1, 0.1, 0.3) == pytest.approx(0.6)
    assert edge_uncertainty(0.2, 0.1, 0.3) == pytest.approx(0.6 + 0.5 * 0.39)
    assert edge_uncertainty(0.5, 0.1, 0.3) == pytest.approx(0.99)
    assert colour_uncertainty(5.0, 8.0, 8.0) == pytest.approx(0.6)  # flat histogram
    assert corner_uncertainty(0.5) == pytest.approx(0.99)
    assert corner_uncertainty(4.0) == pytest.approx(0.6 + 0.5 * 0.39)
    assert corner_uncertainty(9.0) == pytest.approx(0.6)


def test_extractors_refuse_a_partial_panorama():
    image = PanoramicImage(np.zeros((H, 100, 3)), np.linspace(-0.5, 0.5, 100))
    with pytest.raises(ValueError, match="full 360° panorama"):
        vertical_edges(image)
    with pytest.raises(ValueError, match="full 360° panorama"):
        colour_patches(image)
