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
    """Searched/Known/free variables, active terms (topological order) and their layouts.

    ``relevant`` holds the positions (in ``terms``) of the terms an answer P(S | K) needs:
    those whose free variables are connected to a Searched one through shared free
    variables, and those with no free variable (scalars, cheap).  The other terms only
    multiply the joint by a constant that the normalisation removes (Known values
    d-separated from the Searched ones), so answers contract them apart, into that scalar,
    only to catch Known values of probability zero there; ``log_joint`` contracts every
    active term.
    """

    searched: tuple[str, ...]
    known: tuple[str, ...]
    free: tuple[str, ...]
    terms: tuple[int, ...]
    layouts: tuple[Layout, ...]
    relevant: tuple[int, ...] = ()
    order: tuple[int, ...] = ()  # every term of the program, in topological order

    @property
    def pruned(self) -> tuple[int, ...]:
        """The terms left out (barren: they sum to one), in topological order."""
        active = set(self.terms)
        return tuple(t for t in self.order if t not in active)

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
    variables without a grid stay free (sampled by likelihood weighting).  Linear in the
    size of the decomposition."""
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
    for name in known:
        program.variable(name)
    relevant = set(searched) | set(known)
    # Pruning barren terms from the leaves up keeps exactly the terms with a left variable
    # among the ancestors of the Searched and Known variables (or those variables): walk up.
    parent_terms, position = program._parent_terms, program._order_position
    active: set[int] = set()
    stack = [program.defining_term(n) for n in relevant]
    while stack:
        t = stack.pop()
        if t not in active:
            active.add(t)
            stack.extend(parent_terms[t])
    terms = tuple(sorted(active, key=position.__getitem__))
    free: list[str] = list(searched)
    for t in terms:
        for name in program.terms[t].left:
            if name in relevant:
                continue
            v = program.variable(name)
            if isinstance(v, Observation) or program.terms[t].form.known_only:
                raise QuestionError(
                    f"variable {name} is Unknown but {_user(program, terms, t, name)} needs "
                    "it; an observation must be Known"
                )
            if not v.enumerable and not continuous_free:
                raise QuestionError(
                    f"Unknown variable {name} must be summed over for "
                    f"{_user(program, terms, t, name)}: give it a grid (Real) or bins (Angle), "
                    "or use method='likelihood_weighting'"
                )
            free.append(name)
    free_set = set(free)
    layouts = []
    for t in terms:
        info = program.term_info(t)
        flags = tuple(v.name in free_set for v in info.variables)
        shape = tuple(v.size or 1 for v, f in zip(info.variables, flags, strict=True) if f)
        layouts.append(Layout(flags, shape))
    return Plan(tuple(searched), tuple(known), tuple(free), terms, tuple(layouts),
                _relevant(program, terms, layouts, searched), program.term_order)


def _user(program: Program, terms: tuple[int, ...], t: int, name: str) -> str:
    """The label of the first active term that has ``name`` on its right (for messages)."""
    for u in terms:
        if name in program.terms[u].given:
            return program.terms[u].label
    return program.terms[t].label


def _relevant(program: Program, terms: tuple[int, ...], layouts: list[Layout],
              searched: tuple[str, ...]) -> tuple[int, ...]:
    """Positions of the terms connected to a Searched variable by shared free variables, and
    of the terms without free variables (union-find over the free variables)."""
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        root = x
        while parent.setdefault(root, root) != root:
            root = parent[root]
        while parent[x] != root:
            parent[x], x = root, parent[x]
        return root

    scopes = []
    for t, layout in zip(terms, layouts, strict=True):
        info = program.term_info(t)
        scope = [v.name for v, f in zip(info.variables, layout.free, strict=True) if f]
        scopes.append(scope)
        for name in scope[1:]:
            a, b = find(scope[0]), find(name)
            if a != b:
                parent[a] = b
    roots = {find(n) for n in searched}
    return tuple(i for i, scope in enumerate(scopes) if not scope or find(scope[0]) in roots)
