"""The cost model of fingerprint alignment: substitution and occlusion costs with uncertainty.

The thesis (§4.3.2, Fig. 4.9) aligns strings with cost 0 for a match, 1 for a mismatch and
0.6 for an occlusion (a feature aligned with the occlusion symbol ε), and its "global
alignment with uncertainty" (§4.3.2.2, §4.4) changes only the cost function: doubtful
features and camera features count less than certain laser ones.  A :class:`CostModel` holds
that cost function; :meth:`CostModel.encode` turns a fingerprint into the per-position cost
arrays that every alignment kernel of :mod:`fingerprint_slam.alignment` consumes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.fingerprint import HUE_LETTERS, SENSORS, SYMBOLS, Feature, Fingerprint

__all__ = ["SYMBOL_INDEX", "CostModel", "EncodedFingerprint"]

#: the integer code of every symbol, its row and column in the substitution matrix
SYMBOL_INDEX = {symbol: code for code, symbol in enumerate(SYMBOLS)}

_HUE_STEPS = len(HUE_LETTERS) // 2  # the largest circular distance between two hue letters


class EncodedFingerprint(NamedTuple):
    """A fingerprint as arrays for the alignment kernels (a pytree for JAX).

    ``codes``: the symbol codes (:data:`SYMBOL_INDEX`), int32, shape (m,); ``weight``: the
    feature weights w that scale substitution costs; ``gap``: the occlusion cost w·g of each
    feature, both float64 of shape (m,); ``length``: an int32 scalar, the number of features.
    Positions from ``length`` on are padding (see :meth:`padded`), so that fingerprints of
    different lengths stack into one batch.
    """

    codes: np.ndarray
    weight: np.ndarray
    gap: np.ndarray
    length: np.ndarray

    def padded(self, size: int) -> EncodedFingerprint:
        """The same fingerprint padded with zeros to ``size`` positions (no cost changes)."""
        n = int(self.length)
        if size < n:
            raise DomainError(f"fingerprint of {n} features: cannot pad it to {size}")
        pad = size - self.codes.shape[0]
        if pad < 0:
            return EncodedFingerprint(
                self.codes[:size], self.weight[:size], self.gap[:size], self.length
            )
        return EncodedFingerprint(
            np.pad(self.codes, (0, pad)),
            np.pad(self.weight, (0, pad)),
            np.pad(self.gap, (0, pad)),
            self.length,
        )


#: the largest uncertainty the occlusion weight distinguishes (eq. 3.7's max)
_MAX_CERTAINTY = 0.99


def _information(u: float) -> float:
    """log(1 − min(u, U)) / log(1 − U): the information of a missed feature, 1 at u ≥ U."""
    return math.log1p(-min(u, _MAX_CERTAINTY)) / math.log1p(-_MAX_CERTAINTY)


def _hue_steps(a: str, b: str) -> int:
    """The circular distance between two hue letters, in steps of 22.5° (0..8)."""
    d = abs(HUE_LETTERS.index(a) - HUE_LETTERS.index(b))
    return min(d, len(HUE_LETTERS) - d)


def _substitution_table(mismatch: float, partial: float | None, hue: bool) -> tuple:
    """The symbol-by-symbol substitution costs of the plain and hue-aware models."""
    rows = []
    for x in SYMBOLS:
        row = []
        for y in SYMBOLS:
            if x == y:
                c = 0.0
            elif hue and x in HUE_LETTERS and y in HUE_LETTERS:
                c = mismatch * _hue_steps(x, y) / _HUE_STEPS
            elif partial is not None and {x, y} in ({"f", "c"}, {"f", "v"}):
                c = partial
            else:
                c = mismatch
            row.append(float(c))
        rows.append(tuple(row))
    return tuple(rows)


@dataclass(frozen=True)
class CostModel:
    """The cost function of global alignment, with or without feature uncertainty.

    With ``uncertainty`` on, every feature x of a fingerprint gets an occlusion weight

        w(x) = s(sensor(x)) · log(1 − min(u(x), U)) / log(1 − U),   U = 0.99,

    with u(x) its uncertainty (the probability that the feature is perceived, eq. 3.6–3.7)
    and s the ``sensor_weights`` (laser above camera, §4.4); w(x) = 1 without uncertainty.
    The costs are

        cost(x, y) = M[x, y]                    (substitution: x aligned with y)
        cost(x, ε) = cost(ε, x) = w(x) · g[x]   (occlusion: x aligned with ε)

    with M = ``substitution`` (symbol by symbol, rows and columns in ``SYMBOLS`` order) and
    g = ``occlusion`` (one cost per symbol).  An occlusion is the event "x was not
    perceived", of probability 1 − u(x), so its cost follows its information
    −log(1 − u(x)), scaled so that a feature of the largest certainty U costs g: a missing
    certain feature costs g (0.6 in Fig. 4.9), a missing doubtful one (u = 0.6) costs 0.2 g,
    and camera features count less than laser ones.  A substitution is evidence against the
    match whatever the certainties, so it is not discounted.  With uncertainty off this is
    the thesis's Fig. 4.9 cost function.  When every entry of M is at most 2·min(g), a
    substitution never costs more than occluding both features of a certain pair.  Costs
    are dimensionless.  Structure only: tuples, no arrays; :meth:`matrix` gives the array.
    (This form was chosen over the product w(x)·w(y), w = u · s, on calibration seeds of
    the Table 4.7 experiment.)
    """

    substitution: tuple[tuple[float, ...], ...]
    occlusion: tuple[float, ...]
    uncertainty: bool = False
    sensor_weights: tuple[tuple[str, float], ...] = tuple((s, 1.0) for s in SENSORS)

    def __post_init__(self) -> None:
        size = len(SYMBOLS)
        rows = tuple(tuple(float(c) for c in row) for row in self.substitution)
        if len(rows) != size or any(len(row) != size for row in rows):
            raise DomainError(
                f"CostModel.substitution: must be {size}×{size} (one row and column per "
                f"symbol of {''.join(SYMBOLS)})"
            )
        for x, row in zip(SYMBOLS, rows, strict=True):
            for y, c in zip(SYMBOLS, row, strict=True):
                if not (math.isfinite(c) and c >= 0.0):
                    raise DomainError(
                        f"CostModel.substitution[{x!r}][{y!r}] = {c!r}: must be finite and >= 0"
                    )
        occlusion = tuple(float(g) for g in self.occlusion)
        if len(occlusion) != size:
            raise DomainError(f"CostModel.occlusion: needs one cost per symbol ({size})")
        for x, g in zip(SYMBOLS, occlusion, strict=True):
            if not (math.isfinite(g) and g >= 0.0):
                raise DomainError(f"CostModel.occlusion[{x!r}] = {g!r}: must be finite and >= 0")
        weights = dict(self.sensor_weights)
        if set(weights) != set(SENSORS):
            raise DomainError(
                f"CostModel.sensor_weights: needs exactly the sensors {SENSORS}, "
                f"got {tuple(weights)}"
            )
        for sensor, s in weights.items():
            if not (math.isfinite(s) and 0.0 <= s <= 1.0):
                raise DomainError(f"CostModel.sensor_weights[{sensor!r}] = {s!r}: not in [0, 1]")
        object.__setattr__(self, "substitution", rows)
        object.__setattr__(self, "occlusion", occlusion)
        object.__setattr__(self, "sensor_weights", tuple((s, float(weights[s])) for s in SENSORS))

    # --- the models of the thesis ---------------------------------------------------

    @classmethod
    def plain(cls, gap: float = 0.6, mismatch: float = 1.0) -> CostModel:
        """Fig. 4.9: match 0, any mismatch ``mismatch``, any occlusion ``gap``; no uncertainty."""
        return cls(_substitution_table(mismatch, None, hue=False), (float(gap),) * len(SYMBOLS))

    @classmethod
    def hue_aware(cls, gap: float = 0.6, mismatch: float = 1.0, partial: float = 0.5) -> CostModel:
        """Fig. 4.9 costs refined by the nature of the features (§4.3.2); no uncertainty.

        Two hue letters cost ``mismatch`` · d / 8 for a circular distance of d steps of 22.5°
        (red/orange A–B 0.125, red/blue A–K 0.75, opposite hues the full mismatch); ``f``
        against ``c`` or ``v`` costs ``partial`` (one of its two sensors agrees); every
        other mismatch costs ``mismatch`` and every occlusion ``gap``.
        """
        return cls(_substitution_table(mismatch, partial, hue=True), (float(gap),) * len(SYMBOLS))

    @classmethod
    def with_uncertainty(
        cls,
        gap: float = 0.6,
        mismatch: float = 1.0,
        partial: float = 0.5,
        *,
        hue: bool = True,
        laser: float = 1.0,
        camera: float = 0.8,
        both: float = 1.0,
        none: float = 1.0,
    ) -> CostModel:
        """Global alignment with uncertainty (§4.3.2.2): the hue-aware costs (or the plain
        ones with ``hue=False``), occlusions weighted by w(x) of the class doc with the
        sensor weights s = ``laser``, ``camera``, ``both`` (``f``) and ``none`` (``n``)."""
        base = cls.hue_aware(gap, mismatch, partial) if hue else cls.plain(gap, mismatch)
        weights = (("laser", laser), ("camera", camera), ("both", both), ("none", none))
        return cls(base.substitution, base.occlusion, True, weights)

    # --- arrays and per-feature costs -------------------------------------------------

    @property
    def symmetric(self) -> bool:
        """Whether cost(x, y) = cost(y, x) for all features, hence GA(a, b) = GA(b, a)."""
        m = self.matrix()
        return bool(np.array_equal(m, m.T))

    def matrix(self) -> np.ndarray:
        """The substitution matrix M, float64, shape (20, 20), in ``SYMBOLS`` order."""
        return np.array(self.substitution, dtype=np.float64)

    def occlusion_costs(self) -> np.ndarray:
        """The occlusion costs g per symbol, float64, shape (20,), in ``SYMBOLS`` order."""
        return np.array(self.occlusion, dtype=np.float64)

    def weight(self, feature: Feature) -> float:
        """The occlusion weight w(x) of a feature (1 when the model ignores uncertainty)."""
        if not self.uncertainty:
            return 1.0
        return dict(self.sensor_weights)[feature.sensor] * _information(feature.uncertainty)

    def substitution_cost(self, x: Feature, y: Feature) -> float:
        """cost(x, y) = M[x, y]: the cost of aligning feature x with y."""
        return self.substitution[SYMBOL_INDEX[x.symbol]][SYMBOL_INDEX[y.symbol]]

    def occlusion_cost(self, x: Feature) -> float:
        """cost(x, ε) = w(x) · g[x]: the cost of aligning feature x with an occlusion."""
        return self.weight(x) * self.occlusion[SYMBOL_INDEX[x.symbol]]

    def encode(self, fingerprint: Fingerprint) -> EncodedFingerprint:
        """The per-position arrays of a fingerprint under this model (see the class doc)."""
        if not isinstance(fingerprint, Fingerprint):
            raise DomainError(f"CostModel.encode: {fingerprint!r} is not a Fingerprint")
        features = fingerprint.features
        codes = np.array([SYMBOL_INDEX[f.symbol] for f in features], np.int32)
        weight = np.array([self.weight(f) for f in features], np.float64)
        gap = weight * self.occlusion_costs()[codes]
        # substitutions are never discounted: the kernels' per-position substitution
        # weights are all one
        return EncodedFingerprint(codes, np.ones(len(features)), gap, np.int32(len(codes)))
