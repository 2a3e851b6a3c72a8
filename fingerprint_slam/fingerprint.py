"""Fingerprints of places: circular sequences of features around the robot (thesis §3.4).

A fingerprint lists the features a robot perceives around it, ordered by bearing: ``v``
vertical edge (camera), ``c`` corner (laser), ``f`` a corner and an edge at the same bearing
(both sensors), ``n`` an empty angular space wider than 20°, and the hue letters ``A``..``P``
of colour patches (camera).  Each feature carries its bearing in radians in the robot frame,
wrapped to [-π, π), and its uncertainty: the probability that the feature is present when
the robot perceives it (eq. 3.6–3.7).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from bayesprog.errors import DomainError, finite_real, short_repr

__all__ = [
    "DEFAULT_SENSOR",
    "HUE_LETTERS",
    "MAX_FEATURES",
    "SENSORS",
    "SYMBOLS",
    "Feature",
    "Fingerprint",
    "extraction_uncertainty",
    "hue_letter_angle",
    "wrap_angle",
]

#: hue letters around the hue circle (thesis Fig. 3.11): A red, C yellow, E light green,
#: G dark green, I light blue, K dark blue, M violet, O magenta; the odd letters are the
#: in-between hues that fusing two neighbouring patches produces.  Letter i sits at 22.5°·i.
HUE_LETTERS = "ABCDEFGHIJKLMNOP"

#: symbols of the fingerprint alphabet: vertical edge, corner, corner+edge, empty space, hues
SYMBOLS = ("v", "c", "f", "n", *HUE_LETTERS)

#: the sensors a feature can come from
SENSORS = ("laser", "camera", "both", "none")

#: the sensor that produces each symbol, used where a string gives no sensor
DEFAULT_SENSOR = {"v": "camera", "c": "laser", "f": "both", "n": "none"} | {
    letter: "camera" for letter in HUE_LETTERS
}

#: upper bound on the features of a fingerprint string (a 360° laser at 0.5° has 720 beams)
MAX_FEATURES = 4096

_TWO_PI = 2.0 * math.pi


def hue_letter_angle(letter: str) -> float:
    """The hue of a hue letter, in radians on [0, 2π) (A = 0, B = π/8, …, P = 15π/8)."""
    index = HUE_LETTERS.find(letter)
    if len(letter) != 1 or index < 0:
        raise ValueError(f"hue letter {letter!r} is not one of {HUE_LETTERS}")
    return index * (_TWO_PI / len(HUE_LETTERS))


def wrap_angle(angle: float) -> float:
    """The angle in radians, wrapped to [-π, π)."""
    wrapped = (float(angle) + math.pi) % _TWO_PI - math.pi
    # the modulo of a tiny negative number rounds up to 2π, which would give +π
    return wrapped - _TWO_PI if wrapped >= math.pi else wrapped


def extraction_uncertainty(
    value: float, low: float, high: float, *, u_min: float = 0.6, u_max: float = 0.99
) -> float:
    """The uncertainty of an extracted feature, eq. 3.6–3.7 of the thesis.

    ``u_min`` when the extraction value (gradient, hue strength, distance) is at most ``low``,
    ``u_max`` at or above ``high``, linear in between.  Dimensionless, in [u_min, u_max].
    """
    if not high > low:
        raise DomainError(f"extraction bounds: high ({high}) must exceed low ({low})")
    t = min(max((float(value) - low) / (high - low), 0.0), 1.0)
    return u_min + t * (u_max - u_min)


@dataclass(frozen=True)
class Feature:
    """One feature of a fingerprint.

    symbol: one of ``SYMBOLS``; angle: bearing in radians in the robot frame, wrapped to
    [-π, π) on construction; uncertainty: the probability that the feature is present when
    perceived (thesis eq. 3.6–3.7, 0.6..0.99 for extracted features, 1.0 for a certain one),
    in [0, 1]; sensor: ``"laser"``, ``"camera"``, ``"both"`` (for ``f``) or ``"none"`` (for
    ``n``).  Bad values raise :class:`~bayesprog.errors.DomainError` naming the feature.
    """

    symbol: str
    angle: float
    uncertainty: float = 1.0
    sensor: str = "none"

    def __post_init__(self) -> None:
        if not isinstance(self.symbol, str) or self.symbol not in SYMBOLS:
            raise DomainError(
                f"feature {short_repr(self.symbol)} at {short_repr(self.angle)} rad: unknown "
                f"symbol; the alphabet is {''.join(SYMBOLS)}"
            )
        angle = finite_real(self.angle, f"feature {self.symbol!r}: angle")
        uncertainty = finite_real(self.uncertainty, f"feature {self.symbol!r} at {angle:.4f} rad: "
                            "uncertainty")
        if not 0.0 <= uncertainty <= 1.0:
            raise DomainError(
                f"feature {self.symbol!r} at {angle:.4f} rad: uncertainty {self.uncertainty!r} "
                "is outside [0, 1]"
            )
        if not isinstance(self.sensor, str) or self.sensor not in SENSORS:
            raise DomainError(
                f"feature {self.symbol!r} at {angle:.4f} rad: sensor {short_repr(self.sensor)} "
                f"is not one of {SENSORS}"
            )
        object.__setattr__(self, "angle", wrap_angle(angle))
        object.__setattr__(self, "uncertainty", uncertainty)


def _circular_distance(a: float, b: float) -> float:
    """The unsigned angular distance between two bearings, in radians on [0, π]."""
    return abs(wrap_angle(a - b))


def _circular_midpoint(a: float, b: float) -> float:
    """The bearing halfway along the shorter arc from ``a`` to ``b``, in radians."""
    return wrap_angle(a + 0.5 * wrap_angle(b - a))


def _fuse_corners_and_edges(features: Sequence[Feature], tolerance: float) -> list[Feature]:
    """Replace each laser corner and camera edge closer than ``tolerance`` by one ``f``.

    Pairs are taken closest first and each feature joins at most one pair, so the result
    does not depend on the input order.
    """
    corners = [i for i, f in enumerate(features) if f.symbol == "c"]
    edges = [i for i, f in enumerate(features) if f.symbol == "v"]
    candidates = sorted(
        (_circular_distance(features[i].angle, features[j].angle), i, j)
        for i in corners
        for j in edges
        if _circular_distance(features[i].angle, features[j].angle) <= tolerance
    )
    used: set[int] = set()
    fused: list[Feature] = []
    for _, i, j in candidates:
        if i in used or j in used:
            continue
        used.update((i, j))
        corner, edge = features[i], features[j]
        fused.append(
            Feature(
                "f",
                _circular_midpoint(corner.angle, edge.angle),
                0.5 * (corner.uncertainty + edge.uncertainty),
                "both",
            )
        )
    return [f for i, f in enumerate(features) if i not in used] + fused


def _empty_spaces(angles: Sequence[float], gap: float, u_min: float, u_max: float) -> list[Feature]:
    """The ``n`` features that leave no empty arc wider than ``gap`` between sorted bearings.

    An empty arc of width W > gap gets the fewest evenly spaced ``n`` that split it into
    pieces no wider than ``gap``: ceil(W / gap) − 1 of them.  Their uncertainty is
    proportional to W, u = min(u_max, u_min · W / gap): an arc just over the threshold is as
    doubtful as the weakest extracted feature, a wide one as certain as the strongest.
    """
    spaces: list[Feature] = []
    count = len(angles)
    for k in range(count):
        start = angles[k]
        # the last arc wraps around to the first feature; with one feature it is the circle
        end = angles[k + 1] if k + 1 < count else angles[0] + _TWO_PI
        width = end - start
        if width <= gap:
            continue
        # the tolerance keeps an arc of exactly k·gap from gaining one more n by rounding
        pieces = math.ceil(width / gap - 1e-9)
        uncertainty = min(u_max, u_min * width / gap)
        spaces.extend(
            Feature("n", start + width * p / pieces, uncertainty, "none") for p in range(1, pieces)
        )
    return spaces


@dataclass(frozen=True)
class Fingerprint:
    """A fingerprint of a place: an immutable circular sequence of :class:`Feature`.

    The order of ``features`` is the circular order of the string; fingerprints built by
    :meth:`from_features` or :meth:`from_string` start at the smallest bearing in [-π, π).
    ``str(fp)`` is the string form, e.g. ``cIfvnvcvfnvvncvnncvBnvBccE``.
    """

    features: tuple[Feature, ...]

    def __post_init__(self) -> None:
        features = tuple(self.features)
        if not features:
            raise DomainError("fingerprint: empty (a fingerprint needs at least one feature)")
        for index, feature in enumerate(features):
            if not isinstance(feature, Feature):
                raise DomainError(f"fingerprint feature {index}: {feature!r} is not a Feature")
        object.__setattr__(self, "features", features)

    # --- construction -------------------------------------------------------------------

    @classmethod
    def from_features(
        cls,
        features: Iterable[Feature],
        *,
        gap: float = math.radians(20.0),
        f_tolerance: float = math.radians(3.0),
        n_uncertainty: tuple[float, float] = (0.6, 0.99),
    ) -> Fingerprint:
        """The fingerprint generated from extracted features (thesis §3.4.3, Fig. 3.17).

        1. each laser corner ``c`` and camera edge ``v`` whose bearings differ by at most
           ``f_tolerance`` radians become one ``f`` at their circular midpoint, with the mean
           of their uncertainties and sensor ``"both"`` (closest pairs first, one-to-one);
        2. features are sorted by bearing on [-π, π);
        3. every empty arc wider than ``gap`` radians (20° in the thesis) between successive
           features, the wrap-around arc included, receives the fewest evenly spaced ``n``
           that leave no arc wider than ``gap``; each ``n`` has uncertainty
           min(u_max, u_min · W / gap) for an arc of width W, ``n_uncertainty = (u_min,
           u_max)``: proportional to the arc as §3.4.4 says, capped at the eq. 3.6 maximum.

        A single feature leaves a 2π arc and so ceil(2π / gap) − 1 ``n``.  Input features of
        any symbol are kept (``f`` and ``n`` already present are not rebuilt).
        """
        features = list(features)
        if not features:
            raise DomainError("fingerprint: no features to build it from")
        for index, feature in enumerate(features):
            if not isinstance(feature, Feature):
                raise DomainError(f"fingerprint feature {index}: {feature!r} is not a Feature")
        if not gap > 0.0:
            raise DomainError(f"fingerprint: empty-space gap {gap!r} rad must be positive")
        if not f_tolerance >= 0.0:
            raise DomainError(f"fingerprint: f_tolerance {f_tolerance!r} rad must be >= 0")
        u_min, u_max = n_uncertainty
        kept = sorted(_fuse_corners_and_edges(features, f_tolerance), key=lambda f: f.angle)
        spaces = _empty_spaces([f.angle for f in kept], gap, u_min, u_max)
        # stable sort: at equal bearings the extracted features come before the n
        return cls(tuple(sorted(kept + spaces, key=lambda f: f.angle)))

    @classmethod
    def from_string(
        cls,
        text: str,
        *,
        uncertainties: Sequence[float] | None = None,
        sensors: Sequence[str] | None = None,
    ) -> Fingerprint:
        """The fingerprint of a string such as ``"cIfvnvcvfnvvncvnncvBnvBccE"``.

        Feature k of m sits at bearing −π + 2πk/m radians; uncertainties default to 1
        (certain features) and sensors to the one that produces each symbol
        (:data:`DEFAULT_SENSOR`).

        Args:
            text: one symbol of :data:`SYMBOLS` per feature, at most :data:`MAX_FEATURES`.
            uncertainties: one finite number in [0, 1] per symbol, or None.
            sensors: one name of :data:`SENSORS` per symbol (a string of them is not
                accepted), or None.

        Returns:
            The fingerprint.  Any bad argument raises
            :class:`~bayesprog.errors.DomainError` naming the position in the string.
        """
        if not isinstance(text, str):
            raise DomainError(f"fingerprint string must be a str, got {type(text).__name__}")
        if not text:
            raise DomainError("fingerprint: empty string")
        count = len(text)
        shown = text if count <= 80 else f"{text[:80]}... ({count} symbols)"
        if count > MAX_FEATURES:
            raise DomainError(
                f"fingerprint string {shown!r}: {count} symbols, above the limit of "
                f"{MAX_FEATURES} (MAX_FEATURES)"
            )
        for position, symbol in enumerate(text):
            if symbol not in SYMBOLS:
                raise DomainError(
                    f"fingerprint string {shown!r}: unknown symbol {symbol!r} at position "
                    f"{position}; the alphabet is {''.join(SYMBOLS)}"
                )
        for name, values in (("uncertainties", uncertainties), ("sensors", sensors)):
            if values is None:
                continue
            if isinstance(values, str | bytes) or not isinstance(values, Sequence | np.ndarray):
                raise DomainError(
                    f"fingerprint string {shown!r}: {name} must be a sequence with one entry "
                    f"per symbol, got {type(values).__name__}"
                )
            if len(values) != count:
                raise DomainError(
                    f"fingerprint string {shown!r}: {len(values)} {name} for {count} symbols"
                )
        features = []
        for k, symbol in enumerate(text):
            u = 1.0 if uncertainties is None else uncertainties[k]
            sensor = DEFAULT_SENSOR[symbol] if sensors is None else sensors[k]
            try:
                features.append(Feature(symbol, -math.pi + _TWO_PI * k / count, u, sensor))
            except DomainError as error:
                raise DomainError(f"fingerprint string {shown!r}, position {k}: {error}") from None
        return cls(tuple(features))

    # --- views -----------------------------------------------------------------------

    def __str__(self) -> str:
        return "".join(f.symbol for f in self.features)

    def _repr_html_(self) -> str:
        """The string as coloured cells in a notebook: hue letters in their hue, corners red,
        edges blue, ``f`` purple, ``n`` grey; opacity follows the uncertainty; the bearing in
        degrees shows on hover."""
        fixed = {"c": "#d62728", "v": "#1f77b4", "f": "#9467bd", "n": "#bbbbbb"}
        cells = []
        for f in self.features:
            if f.symbol in fixed:
                colour = fixed[f.symbol]
            else:
                colour = f"hsl({math.degrees(hue_letter_angle(f.symbol)):.0f}, 75%, 50%)"
            cells.append(
                f'<span title="{math.degrees(f.angle):.1f}°, u = {f.uncertainty:.2f}, '
                f'{f.sensor}" style="display:inline-block;width:1.3em;text-align:center;'
                f"font-family:monospace;color:white;background:{colour};"
                f'opacity:{0.35 + 0.65 * f.uncertainty:.2f}">{f.symbol}</span>'
            )
        return f"<div>Fingerprint ({len(self)} features)<br>{''.join(cells)}</div>"

    def __len__(self) -> int:
        return len(self.features)

    @property
    def symbols(self) -> str:
        """The string form, one character per feature."""
        return str(self)

    @property
    def angles(self) -> np.ndarray:
        """The bearings of the features, in radians on [-π, π), in string order."""
        return np.array([f.angle for f in self.features], dtype=float)

    @property
    def uncertainties(self) -> np.ndarray:
        """The uncertainties (probabilities of presence) of the features, in string order."""
        return np.array([f.uncertainty for f in self.features], dtype=float)

    @property
    def sensors(self) -> tuple[str, ...]:
        """The sensor of each feature, in string order."""
        return tuple(f.sensor for f in self.features)

    # --- rotations -------------------------------------------------------------------

    def roll(self, shift: int) -> Fingerprint:
        """The same circular string started at feature ``shift`` (bearings unchanged).

        ``fp.roll(k)`` is what :func:`~fingerprint_slam.alignment.best_rotation` calls the
        rotation by ``k``: feature k comes first.
        """
        k = int(shift) % len(self.features)
        return Fingerprint(self.features[k:] + self.features[:k])

    def rotate(self, angle: float) -> Fingerprint:
        """The fingerprint seen after the robot turns by −``angle`` radians.

        Every bearing becomes wrap(θ + angle) and the features are re-sorted from −π, so
        the string is a circular shift of this one.
        """
        turned = [
            Feature(f.symbol, f.angle + float(angle), f.uncertainty, f.sensor)
            for f in self.features
        ]
        return Fingerprint(tuple(sorted(turned, key=lambda f: f.angle)))
