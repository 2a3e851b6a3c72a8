"""Eager (numpy) and jitted answers: the same numbers, the switch between them, the planned
contraction (elimination path, probability-space steps) against direct computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import bayesprog as bp
import bayesprog.question as question_module
from bayesprog.inference.contract import (
    elimination_path,
    exp_budget,
    largest_step,
    log_contract,
    step_modes,
)
from tests.bayesprog.oracles import enumerate_posterior
from tests.bayesprog.test_enumeration_oracle import (
    _continuous_program,
    _localization,
)
from tests.conftest import shared_path

# Eager and jitted answers run the same operations in the same order; only the order of
# floating-point sums inside one numpy or XLA reduction may differ.
RTOL, ATOL = 1e-13, 1e-16


def _both(q: bp.Question, rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    eager = np.stack([q(r).probs for r in rows])
    assert q.mode == "eager" and q.traces == 0
    q.compile()
    jitted = np.stack([q(r).probs for r in rows])
    assert q.mode == "jit" and q.traces == 1
    return eager, jitted


def test_eager_and_jitted_answers_agree_on_a_bnlearn_network() -> None:
    program = bp.read_bif(shared_path("bif/asia.bif"))
    q = program.ask(["lung", "bronc"], ["smoke", "xray", "dysp"])
    assert q._modes == "prob"  # the tables' spreads allow probability space throughout
    rows = [{"smoke": s, "xray": x, "dysp": d}
            for s in ("yes", "no") for x in ("yes", "no") for d in ("yes", "no")]
    eager, jitted = _both(q, rows)
    np.testing.assert_allclose(jitted, eager, rtol=RTOL, atol=ATOL)
    lj_question = program.ask("either", "xray")
    eager_lj = lj_question.log_joint({"xray": "yes"})
    jit_lj = lj_question.compile().log_joint({"xray": "yes"})
    np.testing.assert_allclose(np.asarray(jit_lj), np.asarray(eager_lj), rtol=RTOL)


def test_eager_and_jitted_answers_agree_with_continuous_and_angle_terms() -> None:
    q = _continuous_program().ask(["Door", "Loc"], ["Y1", "Y2"])
    rows = [{"Y1": y1, "Y2": y2} for y1, y2 in [(0.3, 11.0), (2.5, 12.2), (40.0, -30.0)]]
    eager, jitted = _both(q, rows)
    np.testing.assert_allclose(jitted, eager, rtol=RTOL, atol=ATOL)
    q = _localization().ask("Loc", ["VE", "C"])
    rows = [{"VE": [3.1, -3.1, 2.9], "C": [0.1]}, {"VE": [], "C": [1.4, 1.6]}]
    eager, jitted = _both(q, rows)
    np.testing.assert_allclose(jitted, eager, rtol=RTOL, atol=ATOL)


def test_eager_batch_equals_jitted_batch() -> None:
    q = _continuous_program().ask("Loc", ["Y1", "Y2"])
    columns = {"Y1": [0.3, 2.5, -4.0], "Y2": [11.0, 12.2, 6.0]}
    eager = q.batch(columns).probs
    assert q.traces == 0
    q.compile()
    np.testing.assert_allclose(q.batch(columns).probs, eager, rtol=RTOL, atol=ATOL)
    assert q.traces == 1


def test_a_question_compiles_once_eager_time_reaches_the_compile_estimate(monkeypatch) -> None:
    # Rent or buy, without wall-clock assertions: an estimate of zero seconds means that
    # the first eager answer has already cost more than compiling.
    monkeypatch.setattr(question_module, "_COMPILE_SECONDS_PER_FACTOR", [0.0])
    monkeypatch.setattr(question_module, "MIN_COMPILE_SECONDS", 0.0)
    monkeypatch.setattr(question_module, "JIT_CALL_FLOOR_SECONDS", 0.0)
    q = _continuous_program().ask("Loc", ["Y1", "Y2"])
    first = q({"Y1": 0.3, "Y2": 11.0})
    assert q.mode == "eager" and q.traces == 0
    second = q({"Y1": 0.3, "Y2": 11.0})
    assert q.mode == "jit" and q.traces == 1
    np.testing.assert_allclose(second.probs, first.probs, rtol=RTOL)
    monkeypatch.setattr(question_module, "_COMPILE_SECONDS_PER_FACTOR", [1e9])
    q2 = _continuous_program().ask("Door", ["Y1", "Y2"])
    q2.batch({"Y1": [0.3] * 50, "Y2": [11.0] * 50})
    assert q2.mode == "eager" and q2.traces == 0  # compiling would cost more


def test_functional_terms_are_answered_jitted_from_the_start() -> None:
    x, y = bp.Discrete("X", ["a", "b"]), bp.Real("Y")
    program = bp.Program([x, y], [
        bp.P(x, form=bp.Uniform()),
        bp.P(y, given=x, form=bp.Functional(lambda v, i: -0.5 * (v - i) ** 2)),
    ])
    q = program.ask("X", "Y")
    assert q.mode == "jit"
    d = q({"Y": 0.8})
    np.testing.assert_allclose(d.probs, np.exp([-0.32, -0.02]) / np.exp([-0.32, -0.02]).sum())


def test_plans_are_cached_per_question_and_shared_by_identified_copies() -> None:
    loc, y = bp.Discrete("L", ["a", "b"]), bp.Real("Y")
    program = bp.Program([loc, y], [bp.P(loc, form=bp.Table()),
                                    bp.P(y, given=loc, form=bp.Gaussian())])
    learned = program.identify({"L": ["a", "b", "a", "b"], "Y": [0.0, 1.0, 0.2, 1.4]})
    q = learned.ask("L", "Y")
    again = learned.update({"L": ["a"], "Y": [0.1]}).ask("L", "Y")
    assert again is not q and again.plan is q.plan and again._inference is q._inference
    # the plan and the exact contraction, each once
    assert sorted(key[0] for key in learned._plans) == ["exact", "plan"]


# -- the contraction ------------------------------------------------------------------------


def _random_factors(rng: np.random.Generator, n_vars: int, n_factors: int, spread: float):
    sizes = {chr(97 + i): int(rng.integers(2, 4)) for i in range(n_vars)}
    names = list(sizes)
    labels = []
    for _ in range(n_factors):
        k = int(rng.integers(1, 4))
        labels.append("".join(sorted(rng.choice(names, k, replace=False))))
    factors = [rng.uniform(-spread, 0.0, [sizes[c] for c in lab]) for lab in labels]
    used = sorted({c for lab in labels for c in lab})
    return factors, labels, {c: sizes[c] for c in used}


@pytest.mark.parametrize("seed", range(6))
def test_elimination_path_contractions_equal_a_direct_sum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    factors, labels, sizes = _random_factors(rng, 7, 8, spread=5.0)
    out = "".join(sorted(rng.choice(list(sizes), 2, replace=False)))
    path = elimination_path(labels, sizes, out)
    # the reference: exp, one einsum, log
    ref = np.log(np.einsum(",".join(labels) + "->" + out, *[np.exp(f) for f in factors]))
    assert largest_step(labels, sizes, out, path) <= math.prod(sizes.values())
    whole = step_modes(labels, sizes, out, path, [5.0] * len(labels), 600.0)
    steps = step_modes(labels, sizes, out, path, [5.0] * len(labels), 12.0)
    assert whole == "prob" and set(steps) == {"exp", "log"}
    # every step in log space; probability space throughout; step by step, mixed
    for kinds in (None, whole, steps):
        got = log_contract(factors, labels, out, path, np, kinds)
        np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_steps_whose_spreads_could_underflow_stay_in_log_space() -> None:
    # A chain of binary variables whose tables hold 1e-120: one step's operands may spread
    # over 276 nats each, so a product of two could leave float64 (e^-745) in probability
    # space; those steps must be log-space, and the answer exact.
    tiny = 1e-120
    names = [f"X{i}" for i in range(8)]
    xs = [bp.Discrete(n, ["0", "1"]) for n in names]
    same = np.array([[1 - tiny, tiny], [tiny, 1 - tiny]])
    terms = [bp.P(xs[0], form=bp.Table([0.5, 0.5]))]
    terms += [bp.P(xs[i], given=xs[i - 1], form=bp.Table(same)) for i in range(1, 8)]
    program = bp.Program(xs, terms)
    q = program.ask("X0", "X7")
    assert "log" in q._modes
    d = q({"X7": "1"})
    # Enumeration oracle in log space.
    log_same = np.log(same)

    def log_joint(a: dict) -> float:
        v = [int(a[n]) for n in names[:7]] + [1]
        return math.log(0.5) + sum(log_same[v[i], v[i - 1]] for i in range(1, 8))

    ref = enumerate_posterior({n: ["0", "1"] for n in names[:7]}, log_joint, ["X0"])
    np.testing.assert_allclose(d.probs, ref, rtol=1e-9)
    assert d.probs[1] == pytest.approx(1.0)
    q.compile()
    np.testing.assert_allclose(q({"X7": "1"}).probs, d.probs, rtol=RTOL, atol=ATOL)


def test_the_exp_budget_keeps_products_normal() -> None:
    for dtype in (np.float64, np.float32):
        budget = exp_budget(dtype)
        assert np.exp(np.asarray(-budget, dtype)) > np.finfo(dtype).tiny


def test_answers_skip_the_terms_d_separated_from_the_searched_variables() -> None:
    # X is independent of A, C, E; given A, the factors over C form their own component.
    x, a, c = (bp.Discrete(n, ["0", "1"]) for n in "XAC")
    e = bp.Discrete("E", ["no", "yes"])
    table = np.zeros((2, 2, 2))
    for i in range(2):
        for j in range(2):
            table[int(i or j), i, j] = 1.0  # E = A or C
    program = bp.Program([x, a, c, e], [
        bp.P(x, form=bp.Table([0.3, 0.7])), bp.P(a, form=bp.Table([0.5, 0.5])),
        bp.P(c, form=bp.Table([0.2, 0.8])), bp.P(e, given=[a, c], form=bp.Table(table))])
    q = program.ask("X", ["A", "E"])
    assert [program.terms[q.plan.terms[i]].label for i in q.plan.relevant] == [
        "P(X)", "P(A)"]  # P(C) and P(E | A C) only scale P(X, A, E)
    d = q({"A": "0", "E": "yes"})
    np.testing.assert_allclose(d.probs, [0.3, 0.7])
    # log_joint contracts every active term: log P(X, A=0, E=yes) = log P(X) + log 0.5 + log 0.8
    np.testing.assert_allclose(np.asarray(q.log_joint({"A": "0", "E": "yes"})),
                               np.log([0.3, 0.7]) + math.log(0.5 * 0.8), rtol=1e-12)
