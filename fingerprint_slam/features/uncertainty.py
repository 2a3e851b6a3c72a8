"""Uncertainty of extracted features: the probability that a perceived feature is really
there (thesis §3.4.4, eq. 3.6–3.7), from each extractor's own evidence.

Eq. 3.6 maps an extraction value linearly from ``u_min = 0.6`` at ``low_bound`` to
``u_max = 0.99`` at ``high_bound`` (:func:`fingerprint_slam.fingerprint.extraction_uncertainty`).
The bounds per feature type:

* vertical edge: value = the histogram peak (mean |Gx| per row); low = the threshold,
  high = threshold + mean of the histogram (as the thesis fixes them);
* colour patch: value = the peak of the bin's vote histogram; the same rule ("a similar
  method to that applied for the vertical edges");
* laser corner: value = the distance robot–extremity (metres); a near corner is the more
  certain, so the scale is reversed: 0.99 at or below ``near`` metres, 0.6 at or beyond
  ``far`` metres (defaults 1 m and 7 m for the 8 m laser);
* ``f`` (corner + edge) takes the mean of the two, ``n`` grows with the empty arc: both
  are made by ``Fingerprint.from_features``.
"""

from __future__ import annotations

from fingerprint_slam.fingerprint import extraction_uncertainty

__all__ = ["colour_uncertainty", "corner_uncertainty", "edge_uncertainty"]

U_MIN, U_MAX = 0.6, 0.99


def _bounded(value: float, low: float, high: float) -> float:
    if not high > low:  # a flat histogram: anything above the threshold is as sure as it gets
        return U_MAX if value > low else U_MIN
    return extraction_uncertainty(value, low, high, u_min=U_MIN, u_max=U_MAX)


def edge_uncertainty(strength: float, threshold: float, high: float) -> float:
    """P(edge present | extracted with histogram peak ``strength``), eq. 3.6–3.7."""
    return _bounded(strength, threshold, high)


def colour_uncertainty(votes: float, threshold: float, high: float) -> float:
    """P(colour patch present | extracted with peak ``votes``), eq. 3.6–3.7."""
    return _bounded(votes, threshold, high)


def corner_uncertainty(distance: float, near: float = 1.0, far: float = 7.0) -> float:
    """P(corner present | extracted ``distance`` metres away): 0.99 up to ``near``, 0.6
    from ``far`` on, linear in between (eq. 3.6–3.7 on the reversed distance)."""
    return _bounded(-distance, -far, -near)
