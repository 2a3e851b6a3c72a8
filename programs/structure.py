"""Indoor structures and doors from the maximum laser range per sector (thesis Fig. 5.7).

    P(State O1 … On) = P(State) Π_i P(O_i | State)
    P(State) uniform;  P(O_i | State) = G(O_i; μ_i(State), σ_i(State))  (eq. 5.20–5.24)

O_i is the largest range (metres) the laser sees in sector i of n = 8.  The same program
serves twice: State = the seven indoor structures on the 360° view, and State = the five
door types on each of the four zones of the view, each split into n slices.  Question:
P(State | O1 … On).  Swapping the sensor model is one argument: ``sensor_model=bp.Table()``
with ``range_bins`` turns every O_i into a learned histogram over binned ranges.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

import bayesprog as bp

__all__ = ["bin_ranges", "observation_names", "structure"]


def observation_names(n: int = 8) -> list[str]:
    """Names of the observation variables O1 … On."""
    return [f"O{i + 1}" for i in range(n)]


def structure(
    states: Sequence[Hashable],
    n: int = 8,
    sensor_model: bp.Form | None = None,
    range_bins: Sequence[float] | None = None,
) -> bp.Program:
    """The Fig. 5.7 program over ``states`` (the indoor structures or the door types, e.g.
    :data:`fingerprint_slam.vocabulary.STRUCTURES`) with n observations.

    By default each P(O_i | State) is a Gaussian learned incrementally (eq. 5.23–5.24) and
    O_i is a Real in metres.  With ``range_bins`` (bin edges in metres) every O_i is the
    Discrete index of its bin (see :func:`bin_ranges`) and ``sensor_model`` (for instance
    ``bp.Table(alpha=1.0)``, a histogram with a Laplace prior) replaces the Gaussian.
    """
    state = bp.Discrete("State", list(states))
    if range_bins is None:
        obs = [bp.Real(name) for name in observation_names(n)]
    else:
        bins = range(len(range_bins) + 1)
        obs = [bp.Discrete(name, list(bins)) for name in observation_names(n)]
    model = sensor_model if sensor_model is not None else bp.Gaussian(min_std=0.01)
    return bp.Program(
        [state, *obs],
        [bp.P(state, form=bp.Uniform()), *[bp.P(o, given=state, form=model) for o in obs]],
    )


def bin_ranges(ranges: np.ndarray, range_bins: Sequence[float]) -> np.ndarray:
    """The bin index (0 … len(range_bins)) of each range in metres, for the histogram model."""
    return np.digitize(np.asarray(ranges, dtype=float), np.asarray(range_bins, dtype=float))
