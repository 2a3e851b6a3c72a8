"""The registry of the thesis's Bayesian Programs, for ``fpslam programs`` and notebooks.

Each entry names a program of :mod:`programs`, the figure it follows and how to build an
example of it with the domain's terms and placeholder values (the real ones come from data
or a map): ``entry.build()`` returns a Program whose ``decomposition_string()`` reads like
the thesis.  The registry lives with the domain: the programs themselves import only the
engine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import bayesprog as bp

__all__ = ["ProgramEntry", "entries", "entry"]


@dataclass(frozen=True)
class ProgramEntry:
    """A registered program: its name, thesis reference, one-line summary and a builder."""

    name: str
    reference: str
    summary: str
    build: Callable[[], bp.Program]


def _localization() -> bp.Program:
    from programs.localization import localization

    return localization(["loc1", "loc2", "loc3"])


def _fusion() -> bp.Program:
    from fingerprint_slam import CostModel, Fingerprint
    from fingerprint_slam.likelihood import alignment_likelihood, fingerprint_encoder
    from programs.fusion import fusion

    cost = CostModel.plain()
    references = [Fingerprint.from_string(s) for s in ("cIfvnvcvfnvv", "vvncvnncvBnv")]
    return fusion(["loc1", "loc2"], alignment_likelihood(references, cost),
                  fingerprint_encoder(cost))


def _structures() -> bp.Program:
    from fingerprint_slam.vocabulary import STRUCTURES
    from programs.structure import structure

    return structure(STRUCTURES)


def _doors() -> bp.Program:
    from fingerprint_slam.vocabulary import DOORS
    from programs.structure import structure

    return structure(DOORS)


def _pomdp_localization() -> bp.Program:
    import numpy as np

    from programs.pomdp_localization import pomdp_localization

    # the real terms come from a map (fingerprint_slam.slam.localizer.localization_program:
    # the motion over its edges and the place model's match); for the listing, a uniform
    # move and a reading encoded as its scores against the three nodes
    nodes = ["node0", "node1", "node2"]
    move = bp.TransitionKernel(bp.DenseTransition.from_array(np.full((3, 3), 1 / 3)),
                               name="uniform move")
    return pomdp_localization(nodes, move, bp.LikelihoodVector(name="place model match"))


def _sensor_fusion() -> bp.Program:
    from programs.sensor_fusion import sensor_fusion

    return sensor_fusion()


_ENTRIES = (
    ProgramEntry("localization", "thesis Fig. 4.4",
                 "P(Loc | C VE CP): places from angle mixtures of corners, edges, colours",
                 _localization),
    ProgramEntry("fusion", "thesis Fig. 4.14",
                 "P(Loc | C VE CP Fp): Fig. 4.4 fused with 1 / (global alignment + 1)", _fusion),
    ProgramEntry("structure", "thesis Fig. 5.7 (State = indoor structures)",
                 "P(State | O1..O8): corridor, L, T, X crossings from sector range maxima",
                 _structures),
    ProgramEntry("doors", "thesis Fig. 5.7 (State = door types)",
                 "P(State | O1..O8): none, closed, open, partly open left/right per zone", _doors),
    ProgramEntry("pomdp_localization", "paper 001 §III.B",
                 "P(S | SE D Fp): the POMDP belief update over the nodes of a topological map",
                 _pomdp_localization),
    ProgramEntry("sensor_fusion", "thesis Appendix A (Lebeltel)",
                 "P(Dir Prox | L1..L8): a light source from eight light sensors", _sensor_fusion),
)


def entries() -> tuple[ProgramEntry, ...]:
    """All registered programs, in the thesis's order."""
    return _ENTRIES


def entry(name: str) -> ProgramEntry:
    """The registered program called ``name``; KeyError naming the known ones otherwise."""
    for e in _ENTRIES:
        if e.name == name:
            return e
    raise KeyError(f"no program {name!r}; registered: {', '.join(e.name for e in _ENTRIES)}")
