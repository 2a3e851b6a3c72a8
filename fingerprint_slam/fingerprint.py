"""Fingerprints of places: circular sequences of features around the robot (thesis §3.4).

Placeholder for the ``Feature`` record shared by the feature extractors and the fingerprint
builder; the rest of this module is written with the alignment issue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Feature"]

#: symbols of the fingerprint alphabet: vertical edge, corner, corner+edge, empty space, hues
SYMBOLS = ("v", "c", "f", "n", *"ABCDEFGHIJKLMNOP")


def wrap_angle(angle: float) -> float:
    """The angle in radians, wrapped to [-π, π)."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Feature:
    """One feature of a fingerprint.

    symbol: one of ``SYMBOLS``; angle: bearing in radians in the robot frame, wrapped to
    [-π, π); uncertainty: the probability that the feature is present when perceived
    (thesis eq. 3.6–3.7, 0.6..0.99 for extracted features, 1.0 for a certain one);
    sensor: ``"laser"``, ``"camera"``, ``"both"`` (for ``f``) or ``"none"`` (for ``n``).
    """

    symbol: str
    angle: float
    uncertainty: float = 1.0
    sensor: str = "none"
