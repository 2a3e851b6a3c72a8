"""Fusion of Bayesian Programming and global alignment (thesis Fig. 4.14).

    P(Loc C VE CP Fp) = P(Loc) P(C | Loc) P(VE | Loc) P(CP | Loc) P(Fp | Loc)
    P(Fp | loc) = 1 / (GlobalAlignment(Fp, fp_loc) + 1)

The first four terms are those of :mod:`programs.localization`; the last compares the
observed fingerprint string with the stored fingerprint of each place.  Question:
P(Loc | C VE CP Fp).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import bayesprog as bp
from programs.localization import FEATURES

__all__ = ["fusion"]


def fusion(
    places: Sequence[Hashable],
    fingerprint_term: bp.Functional,
    encode_fingerprint=None,
    features: Sequence[str] = FEATURES,
    k: int = 3,
) -> bp.Program:
    """The Fig. 4.14 program: Fig. 4.4's terms and P(Fp | Loc) given by ``fingerprint_term``.

    ``fingerprint_term`` is a Functional over (encoded Fp, Loc index), such as
    ``fingerprint_slam.likelihood.alignment_likelihood(references, cost)``, whose log is
    −log(GA(Fp, fp_loc) + 1); ``encode_fingerprint`` turns a Fingerprint into its arrays.
    """
    loc = bp.Discrete("Loc", list(places))
    sets = [bp.Angle(name) for name in features]
    fp = bp.Observation("Fp", encode=encode_fingerprint)
    return bp.Program(
        [loc, *sets, fp],
        [
            bp.P(loc, form=bp.Uniform()),
            *[bp.P(f, given=loc, form=bp.SetOf(bp.AngleMixture(k))) for f in sets],
            bp.P(fp, given=loc, form=fingerprint_term),
        ],
    )
