"""The static part of a question: which terms matter and which variables are enumerated.

Given Searched and Known, every other variable is Unknown.  A term whose left variables
are all Unknown and feed no remaining term sums (or integrates) to one and is pruned, so
that pruning, repeated from the leaves up, removes whole barren sub-trees — including
continuous variables without a grid.  Every variable left that is not Known is *free*:
summed (Unknown) or kept (Searched) over its axis.  All of this is plain Python, run once
per question.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from bayesprog.errors import QuestionError
from bayesprog.forms.base import Layout
from bayesprog.variables import Observation

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["Plan", "make_plan"]


@dataclass(frozen=True)
class Plan:
    """Searched/Known/free variables, active terms (topological order) and their layouts."""

    searched: tuple[str, ...]
    known: tuple[str, ...]
    free: tuple[str, ...]
    terms: tuple[int, ...]
    pruned: tuple[int, ...]
    layouts: tuple[Layout, ...]

    def layout(self, term: int) -> Layout:
        return self.layouts[self.terms.index(term)]


def make_plan(
    program: Program,
    searched: tuple[str, ...],
    known: tuple[str, ...],
    *,
    continuous_free: bool = False,
) -> Plan:
    """Check the question and plan it.  ``continuous_free`` lets Unknown continuous
    variables without a grid stay free (sampled by likelihood weighting)."""
    if not searched:
        raise QuestionError("a question needs at least one Searched variable")
    for group, names in (("Searched", searched), ("Known", known)):
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise QuestionError(f"variable {dup} is listed twice among the {group} variables")
    both = [n for n in searched if n in known]
    if both:
        raise QuestionError(f"variable {both[0]} is both Searched and Known")
    for name in searched:
        v = program.variable(name)
        term = program.terms[program.defining_term(name)]
        if isinstance(v, Observation) or term.form.known_only:
            raise QuestionError(
                f"variable {name} ({type(v).__name__}"
                f"{', a set' if term.form.known_only else ''}) can only be Known, not Searched"
            )
        if not v.enumerable:
            raise QuestionError(
                f"Searched variable {name} has no finite axis: give it a grid (Real) or bins "
                "(Angle)"
            )
    relevant = set(searched) | set(known)
    active = set(range(len(program.terms)))
    for t in reversed(program.term_order):
        term = program.terms[t]
        if any(n in relevant for n in term.left):
            continue
        consumers = [u for u in active if u != t and any(n in program.terms[u].given
                                                         for n in term.left)]
        if not consumers:
            active.discard(t)
    terms = tuple(t for t in program.term_order if t in active)
    free: list[str] = list(searched)
    for t in terms:
        for name in program.terms[t].left:
            if name in relevant:
                continue
            v = program.variable(name)
            users = [program.terms[u].label for u in terms if name in program.terms[u].given]
            user = users[0] if users else program.terms[t].label
            if isinstance(v, Observation) or program.terms[t].form.known_only:
                raise QuestionError(
                    f"variable {name} is Unknown but {user} needs it; an observation must be "
                    "Known"
                )
            if not v.enumerable and not continuous_free:
                raise QuestionError(
                    f"Unknown variable {name} must be summed over for {user}: give it a grid "
                    "(Real) or bins (Angle), or use method='likelihood_weighting'"
                )
            free.append(name)
    layouts = []
    for t in terms:
        info = program.term_info(t)
        flags = tuple(v.name in free for v in info.variables)
        shape = tuple(v.size or 1 for v, f in zip(info.variables, flags, strict=True) if f)
        layouts.append(Layout(flags, shape))
    pruned = tuple(t for t in program.term_order if t not in active)
    return Plan(tuple(searched), tuple(known), tuple(free), terms, pruned, tuple(layouts))
