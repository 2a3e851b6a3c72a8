"""Pictures of densities the engine learns, for notebooks and reports."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bayesprog.angles import mixture_logpdf

__all__ = ["plot_angle_mixture"]


def plot_angle_mixture(
    weights: Any, means: Any, sigmas: Any, samples: Any = None, ax: Any = None, **line: Any
):
    """P_MOG(x) over the circle (eq. 4.3, per radian) against the angle in degrees, with
    the components dashed and, when given, a histogram of ``samples`` (radians) as a density;
    returns the axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 2.6))
    x = np.linspace(-math.pi, math.pi, 721)
    w, mu, sd = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (weights, means, sigmas))
    if samples is not None:
        ax.hist(np.degrees(np.asarray(samples, dtype=float)), bins=72, range=(-180, 180),
                density=True, color="lightgrey", label="data")
    # the histogram is a density per degree: the mixture is per radian
    per_degree = math.pi / 180.0
    for k in range(w.size):
        component = w[k] * np.exp(np.asarray(mixture_logpdf(x, [1.0], mu[k:k + 1], sd[k:k + 1])))
        ax.plot(np.degrees(x), component * per_degree, "--", lw=0.8)
    density = np.exp(np.asarray(mixture_logpdf(x, w, mu, sd)))
    ax.plot(np.degrees(x), density * per_degree, lw=1.6, label="P_MOG", **line)
    ax.set(xlim=(-180, 180), xlabel="angle (degrees)", ylabel="density (per degree)")
    ax.legend(loc="upper right", fontsize=8)
    return ax
