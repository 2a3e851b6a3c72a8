"""Conversion between fully discrete programs and pgmpy Bayesian networks.

pgmpy is imported lazily (it takes seconds), so ``import bayesprog`` stays fast; BIF files
are read by :mod:`bayesprog.interop.bif`, without pgmpy.  A
Discrete variable keeps pgmpy's state names as its values, in pgmpy's order; a CPD's
axes are (variable, evidence...) in the CPD's own order, which becomes the term's
(left, given...) order, and a CPD that lists a parent's states in another order than the
parent's own CPD is permuted to the parent's order.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from bayesprog.description import P, Program
from bayesprog.errors import DataError, FormError
from bayesprog.forms.dirac import Dirac
from bayesprog.forms.table import Table
from bayesprog.forms.uniform import Uniform
from bayesprog.variables import Discrete

__all__ = ["from_pgmpy", "read_bif", "to_pgmpy"]


def from_pgmpy(model: Any, name: str | None = None) -> Program:
    """The program P(X1 … Xn) = Π_i P(X_i | parents(X_i)) of a pgmpy discrete Bayesian
    network, one Table term per CPD (terms in topological order, variables in
    ``model.nodes()`` order)."""
    cpds = {cpd.variable: cpd for cpd in model.get_cpds()}
    missing = [n for n in model.nodes() if n not in cpds]
    if missing:
        raise DataError(f"pgmpy model: node {missing[0]!r} has no CPD")
    variables = {
        node: Discrete(str(node), tuple(cpds[node].state_names[node])) for node in model.nodes()
    }
    terms = []
    order = list(nx.topological_sort(_digraph(model)))
    for node in order:
        cpd = cpds[node]
        evidence = list(cpd.variables[1:])
        values = np.asarray(cpd.values, dtype=float).reshape(
            [len(cpd.state_names[v]) for v in cpd.variables]
        )
        # Put every axis in the order of its variable's own states.
        for axis, var in enumerate(cpd.variables):
            theirs = list(cpd.state_names[var])
            ours = list(variables[var].values)
            if theirs != ours:
                if sorted(map(str, theirs)) != sorted(map(str, ours)):
                    raise DataError(
                        f"pgmpy model: CPD of {node!r} lists states {theirs} for {var!r}, whose "
                        f"own states are {ours}"
                    )
                perm = [theirs.index(s) for s in ours]
                values = np.take(values, perm, axis=axis)
        terms.append(P(variables[node], given=[variables[e] for e in evidence],
                       form=Table(probs=values)))
    return Program(list(variables.values()), terms, name=name)


def _digraph(model: Any) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(model.nodes())
    g.add_edges_from(model.edges())
    return g


def read_bif(path: str | Path, name: str | None = None) -> Program:
    """The program of a BIF file: :func:`bayesprog.interop.bif.read_bif` (kept here for
    the callers that import it from this module)."""
    from bayesprog.interop.bif import read_bif as read

    return read(path, name=name)


def to_pgmpy(program: Program):
    """The pgmpy DiscreteBayesianNetwork of a fully discrete program whose terms each have one
    left variable and a Table, Uniform or constant Dirac form."""
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    model = DiscreteBayesianNetwork()
    model.add_nodes_from(v.name for v in program.variables)
    cpds = []
    for i, term in enumerate(program.terms):
        info = program.term_info(i)
        if len(info.left) != 1:
            raise FormError(f"term {term.label}: pgmpy needs one left variable per term")
        for v in info.variables:
            if not isinstance(v, Discrete):
                raise FormError(f"term {term.label}: {v.name} is not Discrete")
        shape = tuple(v.size for v in info.variables)
        form = term.form
        if isinstance(form, Table):
            theta = program.params[i]["theta"]
            if theta is None:
                raise FormError(f"term {term.label} has free parameters: identify first")
            probs = np.exp(np.asarray(theta["log_probs"], dtype=float))
        elif isinstance(form, Uniform):
            probs = np.full(shape, 1.0 / shape[0])
        elif isinstance(form, Dirac) and form.fn is None:
            probs = np.zeros(shape)
            probs[info.left[0].index(form.value)] = 1.0
        else:
            raise FormError(f"term {term.label}: {form.describe()} has no pgmpy counterpart")
        left, right = info.left[0], info.right
        model.add_edges_from((r.name, left.name) for r in right)
        cpds.append(TabularCPD(
            left.name, left.size, probs.reshape(left.size, -1),
            evidence=[r.name for r in right] or None,
            evidence_card=[r.size for r in right] or None,
            state_names={v.name: list(v.values) for v in info.variables},
        ))
    model.add_cpds(*cpds)
    model.check_model()
    return model
