"""Fingerprints of places: circular sequences of features around the robot (thesis §3.4).

Placeholder for the ``Feature`` record shared by the feature extractors and the fingerprint
builder; the rest of this module is written with the alignment issue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["HUE_LETTERS", "SYMBOLS", "Feature", "hue_letter_angle", "wrap_angle"]

#: hue letters around the hue circle (thesis Fig. 3.11): A red, C yellow, E light green,
#: G dark green, I light blue, K dark blue, M violet, O magenta; the odd letters are the
#: in-between hues that fusing two neighbouring patches produces.  Letter i sits at 22.5°·i.
HUE_LETTERS = "ABCDEFGHIJKLMNOP"

#: symbols of the fingerprint alphabet: vertical edge, corner, corner+edge, empty space, hues
SYMBOLS = ("v", "c", "f", "n", *HUE_LETTERS)


def hue_letter_angle(letter: str) -> float:
    """The hue of a hue letter, in radians on [0, 2π) (A = 0, B = π/8, …, P = 15π/8)."""
    index = HUE_LETTERS.find(letter)
    if len(letter) != 1 or index < 0:
        raise ValueError(f"hue letter {letter!r} is not one of {HUE_LETTERS}")
    return index * (2.0 * math.pi / len(HUE_LETTERS))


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
