"""Descriptions: variables and their encodings, the decomposition graph, thesis notation,
reprs, and barren-term pruning."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

import bayesprog as bp
from tests.conftest import shared_path

LOC = bp.Discrete("Loc", ["l1", "l2"])
FEATURES = [bp.Angle(n) for n in ("C", "VE", "CP")]


def _localization() -> bp.Program:
    """Fig. 4.4 of the thesis."""
    return bp.Program(
        [LOC, *FEATURES],
        [bp.P(LOC, form=bp.Uniform()),
         *[bp.P(f, given=LOC, form=bp.SetOf(bp.AngleMixture(2))) for f in FEATURES]],
        name="localization",
    )


def test_decomposition_in_thesis_notation() -> None:
    assert _localization().decomposition_string() == (
        "P(Loc C VE CP) = P(Loc) P(C | Loc) P(VE | Loc) P(CP | Loc)"
    )


def test_graph_of_the_decomposition() -> None:
    g = _localization().graph()
    assert isinstance(g, nx.DiGraph)
    assert set(g.nodes) == {"Loc", "C", "VE", "CP"}
    assert set(g.edges) == {("Loc", "C"), ("Loc", "VE"), ("Loc", "CP")}
    assert g.nodes["VE"]["term"] == "P(VE | Loc)"
    assert g.nodes["VE"]["variable"] == FEATURES[1]
    assert g.nodes["Loc"]["form"] == "Uniform"


def test_draw_returns_axes() -> None:
    import matplotlib

    matplotlib.use("Agg")
    ax = _localization().draw()
    assert "P(Loc C VE CP)" in ax.get_title()


def test_program_repr_shows_variables_decomposition_and_forms() -> None:
    program = _localization()
    text = repr(program)
    assert "Program localization" in text
    assert "Loc ∈ {l1, l2}" in text and "VE ∈ [-π, π)" in text
    assert "P(VE | Loc) = SetOf(AngleMixture(k=2, learned))  [to identify]" in text
    html = program._repr_html_()
    assert "<code>P(Loc C VE CP) = P(Loc) P(C | Loc)" in html


def test_variable_by_name() -> None:
    program = _localization()
    assert program.variable("VE") is FEATURES[1]
    assert program.variable(LOC) is LOC
    with pytest.raises(bp.QuestionError, match="'Door' is not a variable"):
        program.variable("Door")


def test_terms_accept_names_as_well_as_variables() -> None:
    a = bp.Discrete("A", [0, 1])
    b = bp.Discrete("B", [0, 1])
    by_name = bp.Program([a, b], [bp.P("A", form=bp.Uniform()),
                                  bp.P("B", given="A", form=bp.Table(np.eye(2)))])
    assert by_name.ask("B", "A")({"A": 1}).probs.tolist() == [0.0, 1.0]


def test_terms_are_put_in_topological_order() -> None:
    a, b, c = (bp.Discrete(n, [0, 1]) for n in "ABC")
    program = bp.Program([a, b, c], [bp.P(c, given=b, form=bp.Table(np.eye(2))),
                                     bp.P(b, given=a, form=bp.Table(np.eye(2))),
                                     bp.P(a, form=bp.Table([0.25, 0.75]))])
    assert [program.terms[i].left[0] for i in program.term_order] == ["A", "B", "C"]
    assert program.ask("C")().prob(C=1) == pytest.approx(0.75)


def test_barren_terms_are_pruned_recursively() -> None:
    a, b, c, d = (bp.Discrete(n, [0, 1]) for n in "ABCD")
    program = bp.Program([a, b, c, d], [bp.P(a, form=bp.Uniform()),
                                        bp.P(b, given=a, form=bp.Uniform()),
                                        bp.P(c, given=b, form=bp.Uniform()),
                                        bp.P(d, given=a, form=bp.Uniform())])
    q = program.ask("A", "D")
    pruned = {program.terms[t].label for t in q.plan.pruned}
    assert pruned == {"P(B | A)", "P(C | B)"}


# -- variables ------------------------------------------------------------------------------


def test_discrete_encoding() -> None:
    v = bp.Discrete("V", ["x", "y", 3])
    assert int(v.encode("y")) == 1 and int(v.encode(np.int64(3))) == 2
    np.testing.assert_array_equal(v.encode_many(np.array(["y", "x", "y"], dtype=object)),
                                  [1, 0, 1])
    np.testing.assert_array_equal(bp.Discrete("W", ["a", "b"]).encode_many(["b", "a"]), [1, 0])


def test_real_grid_cells_and_angle_bins() -> None:
    r = bp.Real("R", grid=[0.0, 1.0, 3.0])
    np.testing.assert_allclose(np.exp(r.log_cell_widths()), [1.0, 1.5, 2.0])
    a = bp.Angle("A", bins=4)
    np.testing.assert_allclose(a.axis_values, [-3 * math.pi / 4, -math.pi / 4, math.pi / 4,
                                               3 * math.pi / 4])
    assert float(a.encode(3 * math.pi / 2)) == pytest.approx(-math.pi / 2)
    with pytest.raises(bp.SpecError, match="bins must be a positive integer"):
        bp.Angle("B", bins=0)


def test_observation_encoding() -> None:
    o = bp.Observation("O", encode=lambda s: np.array([len(s)]))
    np.testing.assert_array_equal(o.encode("abc"), [3])
    with pytest.raises(bp.DomainError, match="Observation P: 'x' is not numeric"):
        bp.Observation("P").encode("x")


def test_read_bif_names_the_program_after_the_file() -> None:
    program = bp.read_bif(shared_path("bif/cancer.bif"))
    assert program.name == "cancer"
    assert program.variable("Smoker").values == ("True", "False")
    assert program.decomposition_string().startswith("P(Pollution Smoker Cancer Xray Dyspnoea)")


def test_import_bayesprog_loads_neither_jax_nor_pgmpy_and_keeps_its_names() -> None:
    import subprocess
    import sys
    from pathlib import Path

    script = (
        "import sys, bayesprog as bp\n"
        "heavy = sorted(m for m in ('jax', 'pgmpy', 'numba', 'pandas', 'networkx', 'scipy')"
        " if m in sys.modules)\n"
        "assert not heavy, heavy\n"
        "assert set(bp.__all__) <= set(dir(bp))\n"
        "missing = [n for n in bp.__all__ if getattr(bp, n, None) is None]\n"
        "assert not missing, missing\n"
        "print('ok')\n"
    )
    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, "-c", script], cwd=root, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    names = {}
    exec("from bayesprog import *", names)  # the star import resolves every public name
    assert set(bp.__all__) <= set(names)
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        bp.Nope  # noqa: B018
