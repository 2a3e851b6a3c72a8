"""Appendix A's light-sensor fusion against brute-force enumeration of the joint."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np
from scipy.stats import norm

from programs.sensor_fusion import (
    DIRECTIONS_DEG,
    PROXIMITIES,
    READING_STD,
    SENSOR_BEARINGS_DEG,
    plot_fused_posterior,
    sensor_fusion,
    simulate_readings,
)


def _brute_force(readings: dict[str, float]) -> np.ndarray:
    post = np.zeros((len(DIRECTIONS_DEG), len(PROXIMITIES)))
    for i, d in enumerate(DIRECTIONS_DEG):
        for j, p in enumerate(PROXIMITIES):
            log_p = 0.0
            for s, bearing in enumerate(SENSOR_BEARINGS_DEG):
                facing = max(0.0, math.cos(math.radians(d - bearing))) ** 2
                mean = 511.0 - 511.0 * (p / 15.0) * facing
                log_p += norm.logpdf(readings[f"L{s + 1}"], mean, READING_STD)
            post[i, j] = log_p
    post = np.exp(post - post.max())
    return post / post.sum()


def test_fused_posterior_equals_enumeration() -> None:
    rng = np.random.default_rng(0)
    question = sensor_fusion().ask(["Dir", "Prox"], known=[f"L{i + 1}" for i in range(8)])
    for direction, proximity in ((30.0, 12), (-120.0, 6), (170.0, 15)):
        readings = simulate_readings(direction, proximity, rng)
        d = question(readings)
        assert d.probs.shape == (len(DIRECTIONS_DEG), len(PROXIMITIES))
        np.testing.assert_allclose(d.probs, _brute_force(readings), rtol=1e-7, atol=1e-12)
        # a close light is found where it is
        best = d.argmax()
        assert abs((best["Dir"] - direction + 180) % 360 - 180) <= 20


def test_marginal_direction_and_plot() -> None:
    rng = np.random.default_rng(1)
    program = sensor_fusion()
    readings = [simulate_readings(60.0, 14, rng), simulate_readings(-90.0, 9, rng)]
    question = program.ask(["Dir", "Prox"], known=[f"L{i + 1}" for i in range(8)])
    marginal = question(readings[0]).marginal("Dir")
    np.testing.assert_allclose(marginal.probs, _brute_force(readings[0]).sum(axis=1), rtol=1e-7)
    figure = plot_fused_posterior(program, readings)
    assert len(figure.axes) == 2
