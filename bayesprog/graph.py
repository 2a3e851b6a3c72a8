"""The decomposition of a program as a directed graph, and a drawing of it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import networkx as nx

if TYPE_CHECKING:
    from bayesprog.description import Program

__all__ = ["decomposition_graph", "draw"]


def decomposition_graph(program: Program) -> nx.DiGraph:
    """A DiGraph with one node per variable (attributes ``variable``: the Variable,
    ``term``: the label of the term that defines it, ``form``: its form's description) and
    an edge r → l for every right-hand variable r and left variable l of a term."""
    g = nx.DiGraph(name=program.name or "Program")
    for v in program.variables:
        t = program.defining_term(v.name)
        term = program.terms[t]
        g.add_node(v.name, variable=v, term=term.label, form=term.form.describe())
    for term in program.terms:
        for r in term.given:
            for left in term.left:
                g.add_edge(r, left, term=term.label)
    return g


def draw(program: Program, ax: Any = None):
    """Draw the decomposition graph, parents above children; returns the matplotlib axes."""
    import matplotlib.pyplot as plt

    g = decomposition_graph(program)
    if ax is None:
        _, ax = plt.subplots()
    for depth, layer in enumerate(nx.topological_generations(g)):
        for node in layer:
            g.nodes[node]["layer"] = depth
    pos = nx.multipartite_layout(g, subset_key="layer", align="horizontal")
    pos = {n: (x, -y) for n, (x, y) in pos.items()}
    nx.draw_networkx(g, pos=pos, ax=ax, node_color="#dde8f5", edgecolors="#335",
                     node_size=900, font_size=8, arrows=True)
    ax.set_title(program.decomposition_string(), fontsize=8)
    ax.set_axis_off()
    return ax
