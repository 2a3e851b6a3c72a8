"""Bayesian localization with fingerprints of places (thesis Fig. 4.4).

    P(Loc C VE CP) = P(Loc) P(C | Loc) P(VE | Loc) P(CP | Loc)
    P(Loc) uniform;  P(f | loc) = Π_i P_MOG(f_i | θ_f,loc)  for f ∈ {C, VE, CP}

Each feature set f is the set of bearings (radians, robot frame) of one kind of feature;
P_MOG is a mixture of k Gaussians in angle space learned by EM from the training
fingerprints of each location.  Question: P(Loc | C VE CP).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import bayesprog as bp

__all__ = ["FEATURES", "localization"]

#: the feature sets of Fig. 4.4: corners (laser), vertical edges and colour patches (camera)
FEATURES = ("C", "VE", "CP")


def localization(
    places: Sequence[Hashable], features: Sequence[str] = FEATURES, k: int = 3
) -> bp.Program:
    """The Fig. 4.4 program over ``places`` with one angle-mixture term per feature set.

    Identify it with ``{"Loc": [...], "C": [angles...], ...}`` (one row per training
    fingerprint, ragged sets of bearings in radians), then ask P(Loc | C VE CP).
    """
    loc = bp.Discrete("Loc", list(places))
    sets = [bp.Angle(name) for name in features]
    return bp.Program(
        [loc, *sets],
        [
            bp.P(loc, form=bp.Uniform()),
            *[bp.P(f, given=loc, form=bp.SetOf(bp.AngleMixture(k))) for f in sets],
        ],
    )
