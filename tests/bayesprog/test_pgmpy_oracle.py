"""Exact answers against pgmpy's VariableElimination on the bnlearn networks (x64, 1e-9).

For each network, random questions — one or two Searched variables, zero to five Known
ones — with Known values drawn by forward-sampling the network (so the evidence has
probability > 0).  Questions are drawn as (Searched, Known) signatures answered for
several sampled evidence rows each: every row is a separate question for pgmpy, and for
the engine a call of the same compiled question with new Known values.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from pgmpy.inference import VariableElimination

import bayesprog as bp
from tests.bayesprog.oracles import pgmpy_bif_reader
from tests.conftest import shared_path

NETWORKS = ["asia", "cancer", "earthquake", "survey", "sachs", "child", "alarm", "insurance"]
QUESTIONS = 100
# Answers are eager (numpy) until compiling pays, so a signature costs its planning and its
# rows; one signature per network is also compiled and checked against its eager answers.
ROWS_PER_SIGNATURE = 10
TOLERANCE = 1e-9


@functools.cache
def _read(path: str):
    return pgmpy_bif_reader(path).get_model()


def _model(name: str):
    """pgmpy's model of a shared BIF file, parsed once per session (parsing takes seconds)."""
    return _read(str(shared_path(f"bif/{name}.bif")))


def _forward_sample(model, rng: np.random.Generator, rows: int) -> list[dict[str, str]]:
    """Ancestral samples of state NAMES, straight from pgmpy's CPDs."""
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(model.nodes())
    g.add_edges_from(model.edges())
    order = list(nx.topological_sort(g))
    cpds = {c.variable: c for c in model.get_cpds()}
    out = []
    for _ in range(rows):
        row: dict[str, str] = {}
        for node in order:
            cpd = cpds[node]
            values = cpd.values
            index = tuple(cpd.state_names[p].index(row[p]) for p in cpd.variables[1:])
            column = values[(slice(None), *index)]
            pick = rng.choice(len(column), p=column / column.sum())
            row[node] = cpd.state_names[node][pick]
        out.append(row)
    return out


def _pgmpy_answer(ve, d: bp.Distribution, searched: list[str], evidence: dict) -> np.ndarray:
    factor = ve.query(searched, evidence=evidence, joint=True, show_progress=False)
    ref = np.zeros(d.probs.shape)
    for idx in np.ndindex(d.probs.shape):
        assignment = {v.name: v.values[i] for v, i in zip(d.variables, idx, strict=True)}
        ref[idx] = factor.get_value(**assignment)
    return ref


@pytest.mark.parametrize("name", NETWORKS)
def test_random_questions_equal_pgmpy_variable_elimination(name: str) -> None:
    model = _model(name)
    program = bp.from_pgmpy(model)
    ve = VariableElimination(model)
    rng = np.random.default_rng(NETWORKS.index(name))
    samples = _forward_sample(model, rng, 400)
    names = [v.name for v in program.variables]
    checked, signatures, worst = 0, 0, 0.0
    compiled = False
    while checked < QUESTIONS:
        n_searched = int(rng.integers(1, 3))
        n_known = int(rng.integers(0, min(5, len(names) - n_searched) + 1))
        chosen = [names[i] for i in rng.permutation(len(names))[: n_searched + n_known]]
        searched, known = chosen[:n_searched], chosen[n_searched:]
        question = program.ask(searched, known)
        signatures += 1
        rows = rng.choice(len(samples), ROWS_PER_SIGNATURE if known else 1, replace=False)
        for r in rows:
            evidence = {k: samples[r][k] for k in known}
            d = question(evidence)
            assert [v.name for v in d.variables] == searched
            ref = _pgmpy_answer(ve, d, searched, evidence)
            err = float(np.max(np.abs(d.probs - ref)))
            assert err <= TOLERANCE, (
                f"{name}: P({searched} | {evidence}) differs from pgmpy by {err:.3g}\n"
                f"ours {d.probs}\npgmpy {ref}"
            )
            worst = max(worst, err)
            checked += 1
        # First answers are eager; a question is compiled at most once whatever its rows.
        assert question.traces <= 1
        if known and not compiled:
            # The jitted function gives the eager answers, to rounding.
            question.compile()
            np.testing.assert_allclose(question(evidence).probs, d.probs, rtol=1e-12,
                                       atol=1e-15)
            assert question.traces == 1 and question.mode == "jit"
            compiled = True
    assert checked >= QUESTIONS
    print(f"{name}: {checked} questions in {signatures} signatures, worst |Δp| = {worst:.2e}")


@pytest.mark.parametrize(
    ("name", "searched", "evidence", "value", "expected"),
    [
        ("asia", "lung", {}, "yes", 0.055),
        ("asia", "lung", {"smoke": "yes", "xray": "yes"}, "yes", 0.6460),
        ("asia", "dysp", {}, "yes", 0.4360),
        ("earthquake", "Burglary", {"JohnCalls": "True", "MaryCalls": "True"}, "True", 0.5565),
    ],
)
def test_hand_values_of_the_data_readme(name, searched, evidence, value, expected) -> None:
    program = bp.from_pgmpy(_model(name))
    d = program.ask(searched, list(evidence))(evidence)
    assert d.prob(**{searched: value}) == pytest.approx(expected, abs=5e-5)


@pytest.mark.parametrize("name", ["asia", "child", "insurance"])
def test_to_pgmpy_gives_back_the_same_network(name: str) -> None:
    model = _model(name)
    back = bp.to_pgmpy(bp.from_pgmpy(model))
    assert set(back.nodes()) == set(model.nodes())
    assert set(back.edges()) == set(model.edges())
    for cpd in model.get_cpds():
        other = back.get_cpds(cpd.variable)
        assert other.variables == cpd.variables
        for v in cpd.variables:
            assert list(other.state_names[v]) == list(cpd.state_names[v])
        np.testing.assert_allclose(other.values, cpd.values, rtol=1e-12, atol=1e-15)


def test_learned_program_answers_like_pgmpy_on_its_exported_network() -> None:
    rng = np.random.default_rng(3)
    a = bp.Discrete("A", ["x", "y", "z"])
    b = bp.Discrete("B", ["0", "1"])
    c = bp.Discrete("C", ["lo", "hi"])
    program = bp.Program(
        [a, b, c],
        [bp.P(a, form=bp.Table()), bp.P(b, given=a, form=bp.Table(alpha=0.5)),
         bp.P(c, given=[a, b], form=bp.Table())],
    )
    data = {
        "A": rng.choice(a.values, 300).tolist(),
        "B": rng.choice(b.values, 300).tolist(),
        "C": rng.choice(c.values, 300).tolist(),
    }
    learned = program.identify(data)
    ve = VariableElimination(bp.to_pgmpy(learned))
    d = learned.ask("A", "C")({"C": "hi"})
    ref = ve.query(["A"], evidence={"C": "hi"}, show_progress=False)
    for i, value in enumerate(a.values):
        assert d.probs[i] == pytest.approx(ref.get_value(A=value), abs=1e-12)


def test_state_order_of_a_parent_is_taken_from_the_parent() -> None:
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    model = DiscreteBayesianNetwork([("R", "W")])
    model.add_cpds(
        TabularCPD("R", 2, [[0.3], [0.7]], state_names={"R": ["dry", "wet"]}),
        # the child's CPD lists R's states the other way round
        TabularCPD("W", 2, [[0.9, 0.2], [0.1, 0.8]], evidence=["R"], evidence_card=[2],
                   state_names={"W": ["no", "yes"], "R": ["wet", "dry"]}),
    )
    program = bp.from_pgmpy(model)
    d = program.ask("W", "R")({"R": "wet"})
    assert d.prob(W="no") == pytest.approx(0.9, abs=1e-12)
    p_wet = program.ask("R", "W")({"W": "yes"}).prob(R="wet")
    assert p_wet == pytest.approx(0.7 * 0.1 / (0.7 * 0.1 + 0.3 * 0.8), abs=1e-12)
