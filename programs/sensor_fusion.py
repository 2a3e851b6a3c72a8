"""Lebeltel's light-sensor fusion, the classic Bayesian Program of the thesis's Appendix A.

A Khepera-like robot has eight ambient-light sensors around its body; a light source lies
at bearing Dir and proximity Prox.  The program fuses the eight readings:

    P(Dir Prox L1 … L8) = P(Dir) P(Prox) Π_i P(L_i | Dir Prox)
    P(Dir), P(Prox) uniform;  P(L_i | Dir Prox) = G(L_i; μ_i(Dir, Prox), σ)

with the sensor model μ_i = 511 − 511 · (Prox / 15) · max(0, cos(Dir − θ_i))²: readings
run from 511 (dark) down to 0 (facing a light at contact), θ_i is sensor i's bearing and
the cosine law says a sensor only sees lights in front of it.  Question: P(Dir Prox | L1 … L8).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

import bayesprog as bp

__all__ = [
    "DIRECTIONS_DEG",
    "PROXIMITIES",
    "SENSOR_BEARINGS_DEG",
    "expected_reading",
    "plot_fused_posterior",
    "sensor_fusion",
    "simulate_readings",
]

#: bearings of the eight sensors in degrees (robot frame, counter-clockwise, 0 = ahead)
SENSOR_BEARINGS_DEG = (85.0, 45.0, 10.0, -10.0, -45.0, -85.0, -165.0, 165.0)
#: the values of Dir (degrees) and Prox (0 = far … 15 = touching)
DIRECTIONS_DEG = tuple(float(d) for d in range(-180, 180, 10))
PROXIMITIES = tuple(range(16))
#: reading noise (the same unit as the readings, 0 … 511)
READING_STD = 25.0


def expected_reading(direction_rad, proximity, sensor_bearing_rad):
    """μ_i(Dir, Prox): the mean reading of a sensor at ``sensor_bearing_rad`` (radians) for a
    light at ``direction_rad`` (radians) and ``proximity`` (0 … 15); works on arrays."""
    facing = jnp.maximum(0.0, jnp.cos(direction_rad - sensor_bearing_rad)) ** 2
    return 511.0 - 511.0 * (proximity / 15.0) * facing


def _mean_of(bearing_rad: float):
    dirs = jnp.radians(jnp.asarray(DIRECTIONS_DEG))
    prox = jnp.asarray(PROXIMITIES, dtype=float)

    def mean(dir_index, prox_index):
        return expected_reading(dirs[dir_index], prox[prox_index], bearing_rad)

    return mean


def sensor_fusion(std: float = READING_STD) -> bp.Program:
    """Appendix A's program: P(Dir Prox L1 … L8) with the sensor model of the module doc."""
    direction = bp.Discrete("Dir", list(DIRECTIONS_DEG))
    proximity = bp.Discrete("Prox", list(PROXIMITIES))
    lights = [bp.Real(f"L{i + 1}") for i in range(len(SENSOR_BEARINGS_DEG))]
    return bp.Program(
        [direction, proximity, *lights],
        [
            bp.P(direction, form=bp.Uniform()),
            bp.P(proximity, form=bp.Uniform()),
            *[
                bp.P(
                    light,
                    given=[direction, proximity],
                    form=bp.Gaussian(mean=_mean_of(math.radians(b)), std=std),
                )
                for light, b in zip(lights, SENSOR_BEARINGS_DEG, strict=True)
            ],
        ],
    )


def simulate_readings(
    direction_deg: float, proximity: float, rng: np.random.Generator, std: float = READING_STD
) -> dict[str, float]:
    """Noisy readings {L1: …, …, L8: …} of a light at ``direction_deg`` and ``proximity``."""
    mean = np.asarray(
        expected_reading(
            math.radians(direction_deg), float(proximity), np.radians(SENSOR_BEARINGS_DEG)
        )
    )
    values = mean + rng.normal(0.0, std, mean.shape)
    return {f"L{i + 1}": float(v) for i, v in enumerate(values)}


def plot_fused_posterior(
    program: bp.Program, readings: Sequence[dict[str, float]], axes=None
):
    """Heat maps of P(Dir Prox | L1 … L8) for each set of ``readings``; returns the figure."""
    import matplotlib.pyplot as plt

    question = program.ask(["Dir", "Prox"], known=[f"L{i + 1}" for i in range(8)])
    if axes is None:
        _, axes = plt.subplots(1, len(readings), figsize=(4 * len(readings), 3.2), squeeze=False)
        axes = axes[0]
    for ax, reading in zip(axes, readings, strict=True):
        d = question(reading)
        ax.imshow(
            d.probs.T,
            origin="lower",
            aspect="auto",
            extent=(DIRECTIONS_DEG[0] - 5, DIRECTIONS_DEG[-1] + 5, -0.5, 15.5),
            cmap="magma",
        )
        best = d.argmax()
        ax.set_title(f"argmax Dir={best['Dir']:.0f}°, Prox={best['Prox']}")
        ax.set_xlabel("Dir (degrees)")
        ax.set_ylabel("Prox")
    axes[0].figure.tight_layout()
    return axes[0].figure
