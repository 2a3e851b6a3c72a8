"""The description of a Bayesian Program: variables, decomposition, forms, parameters.

``Program(variables, decomposition)`` is validated on construction: every variable on the
left of exactly one term, right-hand variables defined and acyclic, every form fitting its
term.  Parameters learned by :meth:`Program.identify` live in a separate pytree
(``program.params``); the specification itself holds no learned state, and every method
that learns returns a new program.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from bayesprog.errors import FormError, QuestionError, SpecError
from bayesprog.forms.base import Form, TermInfo
from bayesprog.forms.subprogram import SubProgram
from bayesprog.variables import Variable

__all__ = ["P", "Program", "Term"]


@dataclass(frozen=True, eq=False)
class Term:
    """One term P(left | given) of a decomposition with its parametric form.

    ``left`` and ``given`` hold variable names; the Variable objects passed to :func:`P`
    are kept to check that they agree with the program's declaration.
    """

    left: tuple[str, ...]
    given: tuple[str, ...]
    form: Any
    declared: tuple[Variable, ...] = ()

    @property
    def label(self) -> str:
        if not self.given:
            return f"P({' '.join(self.left)})"
        return f"P({' '.join(self.left)} | {' '.join(self.given)})"


def P(left: Any, given: Any = (), form: Any = None) -> Term:
    """The term P(left | given) with parametric ``form``.

    ``left`` and ``given`` are a variable (object or name) or a sequence of them; ``form`` is a
    :class:`~bayesprog.forms.base.Form` or a Question of another program (a sub-program).
    """
    left_names, left_vars = _names(left, "left")
    given_names, given_vars = _names(given, "given")
    if hasattr(form, "log_joint_impl") and hasattr(form, "searched"):
        form = SubProgram(form)
    return Term(left_names, given_names, form, left_vars + given_vars)


def _names(spec: Any, where: str) -> tuple[tuple[str, ...], tuple[Variable, ...]]:
    items = [spec] if isinstance(spec, str | Variable) else list(spec)
    names, declared = [], []
    for item in items:
        if isinstance(item, Variable):
            names.append(item.name)
            declared.append(item)
        elif isinstance(item, str):
            names.append(item)
        else:
            raise SpecError(f"P(): {where} must hold variables or names, got {item!r}")
    return tuple(names), tuple(declared)


@dataclass(frozen=True, eq=False)
class Program:
    """A Bayesian Program's description: P(X1 … Xn | δ π) = Π_k P(L_k | R_k δ π).

    ``params`` holds, per term, ``{"theta": parameters or None, "stats": sufficient
    statistics or None}``; it is filled from the forms' given parameters on construction
    and by :meth:`identify` / :meth:`update`, which return new programs.
    """

    variables: tuple[Variable, ...]
    terms: tuple[Term, ...]
    params: tuple[dict, ...] | None = None
    name: str | None = None
    _infos: tuple[TermInfo, ...] = field(init=False, repr=False)
    _by_name: dict = field(init=False, repr=False)
    _defining: dict = field(init=False, repr=False)
    _order: tuple[int, ...] = field(init=False, repr=False)
    _parent_terms: tuple[tuple[int, ...], ...] = field(init=False, repr=False)
    _order_position: dict = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False)
    _plans: dict = field(init=False, repr=False)

    def __init__(
        self,
        variables: Sequence[Variable],
        decomposition: Sequence[Term],
        params: tuple[dict, ...] | None = None,
        name: str | None = None,
    ) -> None:
        object.__setattr__(self, "variables", tuple(variables))
        object.__setattr__(self, "terms", tuple(decomposition))
        object.__setattr__(self, "name", name)
        self._validate()
        if params is None:
            params = tuple(
                {"theta": self.terms[i].form.given(info), "stats": None}
                for i, info in enumerate(self._infos)
            )
        object.__setattr__(self, "params", tuple(params))
        object.__setattr__(self, "_cache", {})
        # Plans and contraction paths depend on the structure only: shared with the copies
        # that identify/update make (same variables and terms), so a question is planned once.
        object.__setattr__(self, "_plans", {})

    # -- validation -------------------------------------------------------------------------

    def _validate(self) -> None:
        by_name: dict[str, Variable] = {}
        for v in self.variables:
            if not isinstance(v, Variable):
                raise SpecError(f"Program variables must be Variables, got {v!r}")
            if v.name in by_name:
                raise SpecError(f"variable name {v.name} is declared twice")
            by_name[v.name] = v
        defining: dict[str, int] = {}
        infos = []
        for i, term in enumerate(self.terms):
            if not isinstance(term, Term):
                raise SpecError(f"decomposition item {i} is not a term P(...): {term!r}")
            if not term.left:
                raise SpecError(f"term {i} has no left variable")
            for v in term.declared:
                if v.name in by_name and by_name[v.name] != v:
                    raise SpecError(
                        f"term {term.label}: variable {v.name} differs from its declaration "
                        f"({v.describe()} vs {by_name[v.name].describe()})"
                    )
            seen = set()
            for name in term.left + term.given:
                if name in seen:
                    raise SpecError(f"term {term.label}: variable {name} appears twice")
                seen.add(name)
            for name in term.left:
                if name not in by_name:
                    raise SpecError(
                        f"term {term.label}: left variable {name} is not among the program's "
                        "variables"
                    )
                if name in defining:
                    first = self.terms[defining[name]].label
                    raise SpecError(
                        f"variable {name} is on the left of two terms: {first} and {term.label}"
                    )
                defining[name] = i
            infos.append(
                TermInfo(i, tuple(by_name[n] for n in term.left),
                         tuple(by_name.get(n) for n in term.given))
            )
        for term in self.terms:
            for name in term.given:
                if name not in by_name:
                    raise SpecError(
                        f"term {term.label}: right-hand variable {name} is never defined (it is "
                        "not among the program's variables)"
                    )
                if name not in defining:
                    raise SpecError(
                        f"term {term.label}: right-hand variable {name} is never defined (no "
                        "term has it on its left)"
                    )
        for v in self.variables:
            if v.name not in defining:
                raise SpecError(f"variable {v.name} is on the left of no term")
        object.__setattr__(self, "_by_name", by_name)
        object.__setattr__(self, "_defining", defining)
        object.__setattr__(self, "_infos", tuple(infos))
        order = _term_order(self.terms, defining)
        object.__setattr__(self, "_order", order)
        # Per term, the terms defining its right-hand variables (for planning questions).
        object.__setattr__(self, "_parent_terms", tuple(
            tuple({defining[n] for n in t.given}) for t in self.terms))
        object.__setattr__(self, "_order_position", {t: i for i, t in enumerate(order)})
        for term, info in zip(self.terms, infos, strict=True):
            if not isinstance(term.form, Form):
                raise FormError(f"term {term.label}: {term.form!r} is not a parametric form")
            term.form.check(info)

    # -- access -----------------------------------------------------------------------------

    def variable(self, name: str | Variable) -> Variable:
        """The variable called ``name``; QuestionError naming it if there is none."""
        key = name.name if isinstance(name, Variable) else name
        try:
            return self._by_name[key]
        except (KeyError, TypeError):
            raise QuestionError(
                f"{key!r} is not a variable of the program (variables: "
                f"{', '.join(self._by_name)})"
            ) from None

    def term_info(self, index: int) -> TermInfo:
        return self._infos[index]

    def defining_term(self, name: str) -> int:
        """Index of the term with ``name`` on its left."""
        return self._defining[name]

    @property
    def term_order(self) -> tuple[int, ...]:
        """Term indices in a topological order (parents before children)."""
        return self._order

    def thetas(self, indices: Sequence[int] | None = None) -> tuple:
        """The parameter pytree of the terms ``indices`` (default all); FormError naming the
        first term whose parameters are still to be learned."""
        indices = range(len(self.terms)) if indices is None else indices
        out = []
        for i in indices:
            theta = self.params[i]["theta"]
            if theta is None:
                raise FormError(
                    f"term {self.terms[i].label} has free parameters: call identify(data) first"
                )
            out.append(theta)
        return tuple(out)

    # -- identification ---------------------------------------------------------------------

    def identify(self, data: Any) -> Program:
        """A new program whose free parameters are learned from ``data``: a mapping name →
        column (a column of sets, one per row, for a SetOf term) or a pandas DataFrame whose
        columns are named after variables (a column that names no variable is an error)."""
        from bayesprog.identification import learn

        return self._with_params(learn(self, data, incremental=False))

    def update(self, new_data: Any) -> Program:
        """A new program whose parameters are learned from the previous data plus
        ``new_data`` (exact incremental learning from the kept sufficient statistics)."""
        from bayesprog.identification import learn

        return self._with_params(learn(self, new_data, incremental=True))

    def _with_params(self, params: tuple[dict, ...]) -> Program:
        new = Program(self.variables, self.terms, params=params, name=self.name)
        object.__setattr__(new, "_plans", self._plans)
        return new

    def _planned(self, key: tuple, build: Any) -> Any:
        """The structure-only object (plan, contraction) stored under ``key``, built once by
        ``build()`` for this program and its identified copies."""
        try:
            return self._plans[key]
        except KeyError:
            value = self._plans[key] = build()
            return value

    # -- questions --------------------------------------------------------------------------

    def ask(
        self,
        searched: Any,
        known: Any = (),
        *,
        method: str = "exact",
        samples: int = 10_000,
    ):
        """The compiled question P(Searched | Known δ π) (see :class:`bayesprog.Question`).

        ``method`` is "exact" (variable elimination in log space) or "likelihood_weighting"
        (``samples`` weighted forward samples per answer; calls take ``key=``).  Questions are
        cached per (searched, known, method, samples) on the program.
        """
        from bayesprog.question import Question

        s = tuple(self.variable(v).name for v in _as_list(searched, "searched"))
        k = tuple(self.variable(v).name for v in _as_list(known, "known"))
        key = (s, frozenset(k), method, samples if method != "exact" else None)
        if key not in self._cache:
            self._cache[key] = Question(self, s, k, method=method, samples=samples)
        return self._cache[key]

    # -- graph and display ------------------------------------------------------------------

    def graph(self):
        """The decomposition as a networkx DiGraph: an edge r → l for every right-hand
        variable r and left variable l of a term; nodes carry ``variable`` and ``term``."""
        from bayesprog.graph import decomposition_graph

        return decomposition_graph(self)

    def draw(self, ax: Any = None):
        """Draw the decomposition graph with matplotlib; returns the axes."""
        from bayesprog.graph import draw

        return draw(self, ax=ax)

    def decomposition_string(self) -> str:
        """The decomposition in the thesis notation, e.g. ``P(Loc C) = P(Loc) P(C | Loc)``."""
        lhs = " ".join(v.name for v in self.variables)
        return f"P({lhs}) = " + " ".join(t.label for t in self.terms)

    def _form_lines(self) -> list[str]:
        lines = []
        for term, p in zip(self.terms, self.params, strict=True):
            state = "" if p["theta"] is not None else "  [to identify]"
            lines.append(f"{term.label} = {term.form.describe()}{state}")
        return lines

    def __repr__(self) -> str:
        head = f"Program {self.name}" if self.name else "Program"
        out = [head, "  variables:"]
        out += [f"    {v.describe()}" for v in self.variables]
        out += ["  decomposition:", f"    {self.decomposition_string()}", "  forms:"]
        out += [f"    {line}" for line in self._form_lines()]
        return "\n".join(out)

    def _repr_html_(self) -> str:
        esc = html.escape
        rows = "".join(f"<li>{esc(v.describe())}</li>" for v in self.variables)
        forms = "".join(f"<li>{esc(line)}</li>" for line in self._form_lines())
        title = esc(self.name or "Program")
        return (
            f"<div><b>{title}</b><br><i>variables</i><ul>{rows}</ul>"
            f"<i>decomposition</i><br><code>{esc(self.decomposition_string())}</code><br>"
            f"<i>forms</i><ul>{forms}</ul></div>"
        )


def _as_list(spec: Any, role: str) -> list:
    """``spec`` (None, one variable or name, or an iterable of them) as a list; a
    QuestionError naming ``role`` ("searched", "known") for anything else."""
    if spec is None:
        return []
    if isinstance(spec, str | Variable):
        return [spec]
    try:
        return list(spec)
    except TypeError:
        raise QuestionError(
            f"{role} must be a variable, a variable's name or a list of them, got "
            f"{type(spec).__name__} {spec!r}"
        ) from None


def _term_order(terms: Sequence[Term], defining: dict[str, int]) -> tuple[int, ...]:
    """Kahn's topological order of the terms; SpecError naming a cycle if there is one."""
    parents = [{defining[n] for n in t.given} for t in terms]
    done: list[int] = []
    placed: set[int] = set()
    remaining = list(range(len(terms)))
    while remaining:
        ready = [i for i in remaining if parents[i] <= placed]
        if not ready:
            cycle = _find_cycle(terms, defining, remaining)
            raise SpecError(
                f"the decomposition has a cycle: {' → '.join(cycle)} (term "
                f"{terms[defining[cycle[-1]]].label})"
            )
        for i in ready:
            done.append(i)
            placed.add(i)
        remaining = [i for i in remaining if i not in placed]
    return tuple(done)


def _find_cycle(terms: Sequence[Term], defining: dict[str, int], remaining: list[int]) -> list:
    import networkx as nx

    g = nx.DiGraph()
    for i in remaining:
        for r in terms[i].given:
            for left in terms[i].left:
                g.add_edge(r, left)
    edges = nx.find_cycle(g)
    return [e[0] for e in edges] + [edges[-1][1]]

