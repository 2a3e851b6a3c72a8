"""Answers of small programs against brute-force enumeration written with numpy/scipy:
continuous Known variables, gridded continuous Unknowns, SetOf terms, sub-programs,
functional and deterministic terms, conjunctions on the left, random discrete programs."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import erf, logsumexp
from scipy.stats import norm

import bayesprog as bp
from tests.bayesprog.oracles import enumerate_posterior

LOC = bp.Discrete("Loc", ["hall", "office", "lab"])
DOOR = bp.Discrete("Door", ["open", "closed"])

P_LOC = np.array([0.5, 0.3, 0.2])
P_DOOR = np.array([[0.9, 0.4, 0.1], [0.1, 0.6, 0.9]])  # (Door, Loc)
MEAN1 = np.array([[0.0, 2.0], [1.0, 3.0], [-1.0, 0.5]])  # (Loc, Door)
STD1 = np.array([[0.5, 0.8], [1.0, 0.3], [0.7, 0.7]])
MEAN2, STD2 = np.array([10.0, 12.0]), np.array([1.5, 0.5])  # (Door,)


def _continuous_program() -> bp.Program:
    y1, y2 = bp.Real("Y1"), bp.Real("Y2")
    return bp.Program(
        [LOC, DOOR, y1, y2],
        [bp.P(LOC, form=bp.Table(P_LOC)),
         bp.P(DOOR, given=LOC, form=bp.Table(P_DOOR)),
         bp.P(y1, given=[LOC, DOOR], form=bp.Gaussian(mean=MEAN1, std=STD1)),
         bp.P(y2, given=DOOR, form=bp.Gaussian(mean=MEAN2, std=STD2))],
    )


def _continuous_log_joint(y1: float, y2: float):
    def log_joint(a: dict) -> float:
        l, d = LOC.index(a["Loc"]), DOOR.index(a["Door"])
        return (math.log(P_LOC[l]) + math.log(P_DOOR[d, l])
                + norm.logpdf(y1, MEAN1[l, d], STD1[l, d]) + norm.logpdf(y2, MEAN2[d], STD2[d]))
    return log_joint


AXES = {"Loc": LOC.values, "Door": DOOR.values}


@pytest.mark.parametrize("searched", [["Loc"], ["Door"], ["Door", "Loc"]])
def test_continuous_known_variables(searched) -> None:
    program = _continuous_program()
    q = program.ask(searched, ["Y1", "Y2"])
    for mode in ("eager", "jit"):
        if mode == "jit":
            q.compile()
        for y1, y2 in [(0.3, 11.0), (2.5, 12.2), (-4.0, 6.0), (40.0, -30.0)]:
            d = q({"Y1": y1, "Y2": y2})
            assert q.mode == mode
            ref = enumerate_posterior(AXES, _continuous_log_joint(y1, y2), searched)
            np.testing.assert_allclose(d.probs, ref, rtol=1e-9, atol=1e-12)
    assert q.traces == 1


def test_log_joint_is_the_unnormalised_sum_over_unknowns() -> None:
    program = _continuous_program()
    q = program.ask("Loc", ["Y1", "Y2"])
    lj = np.asarray(q.log_joint({"Y1": 0.4, "Y2": 11.5}))
    f = _continuous_log_joint(0.4, 11.5)
    ref = [logsumexp([f({"Loc": l, "Door": d}) for d in DOOR.values]) for l in LOC.values]
    np.testing.assert_allclose(lj, ref, rtol=1e-12)


def test_far_conflicting_evidence_stays_exact_in_log_space() -> None:
    # Each Gaussian term alone puts Loc far from the other's favourite: the joint is ~e^-3000,
    # which a probability-space product would flush to zero.
    program = _continuous_program()
    d = program.ask("Loc", ["Y1", "Y2"])({"Y1": 60.0, "Y2": -60.0})
    ref = enumerate_posterior(AXES, _continuous_log_joint(60.0, -60.0), ["Loc"])
    np.testing.assert_allclose(d.probs, ref, rtol=1e-9)


def test_batch_equals_single_calls() -> None:
    q = _continuous_program().ask(["Loc", "Door"], ["Y1", "Y2"])
    rng = np.random.default_rng(0)
    y1, y2 = rng.normal(1, 2, 50), rng.normal(11, 2, 50)
    batch = q.batch({"Y1": y1, "Y2": y2})
    assert batch.probs.shape == (50, 3, 2)
    for i in (0, 17, 49):
        np.testing.assert_allclose(batch.probs[i], q({"Y1": y1[i], "Y2": y2[i]}).probs,
                                   rtol=1e-12)
        np.testing.assert_allclose(batch[i].probs, batch.probs[i])


# -- a continuous Unknown on a grid ---------------------------------------------------------


def test_gridded_unknown_real_is_summed_with_cell_widths() -> None:
    # P(T) Gaussian, P(S | T) a logistic switch; non-uniform grid cells weigh the density.
    grid = np.concatenate([np.linspace(-4, 0, 30, endpoint=False), np.linspace(0, 4, 80)])
    t = bp.Real("T", grid=grid)
    s = bp.Discrete("S", ["off", "on"])

    def switch(s_index, t_value):
        p_on = jax.nn.sigmoid(3.0 * (t_value - 0.5))
        return jnp.where(s_index == 1, jnp.log(p_on), jnp.log1p(-p_on))

    program = bp.Program([t, s], [bp.P(t, form=bp.Gaussian(mean=0.0, std=1.0)),
                                  bp.P(s, given=t, form=bp.Functional(switch))])
    d = program.ask("T", "S")({"S": "on"})
    mid = 0.5 * (grid[1:] + grid[:-1])
    edges = np.concatenate([[grid[0] - (mid[0] - grid[0])], mid,
                            [grid[-1] + (grid[-1] - mid[-1])]])
    w = np.diff(edges)
    post = norm.pdf(grid) * w / (1 + np.exp(-3 * (grid - 0.5)))
    np.testing.assert_allclose(d.probs, post / post.sum(), rtol=1e-9)
    # Summing T out: P(S = on) against the integral by quadrature.
    p_on = program.ask("S")().prob(S="on")
    from scipy.integrate import quad

    exact = quad(lambda x: norm.pdf(x) / (1 + np.exp(-3 * (x - 0.5))), -8, 8)[0]
    assert p_on == pytest.approx(exact, abs=2e-3)


def test_barren_continuous_unknown_is_pruned_without_a_grid() -> None:
    program = _continuous_program()
    q = program.ask("Loc", "Y1")
    assert program.terms.index(next(t for t in program.terms if t.left == ("Y2",))) in \
        q.plan.pruned
    d = q({"Y1": 0.7})
    ref = enumerate_posterior(
        AXES,
        lambda a: (math.log(P_LOC[LOC.index(a["Loc"])])
                   + math.log(P_DOOR[DOOR.index(a["Door"]), LOC.index(a["Loc"])])
                   + norm.logpdf(0.7, MEAN1[LOC.index(a["Loc"]), DOOR.index(a["Door"])],
                                 STD1[LOC.index(a["Loc"]), DOOR.index(a["Door"])])),
        ["Loc"],
    )
    np.testing.assert_allclose(d.probs, ref, rtol=1e-9)


def test_searched_angle_on_bins() -> None:
    heading = bp.Angle("H", bins=36)
    sensor = bp.Real("R")
    program = bp.Program(
        [heading, sensor],
        [bp.P(heading, form=bp.Uniform()),
         bp.P(sensor, given=heading,
              form=bp.Gaussian(mean=lambda h: jnp.cos(h), std=lambda h: 0.5 + 0 * h))],
    )
    d = program.ask("H", "R")({"R": 0.9})
    centres = -math.pi + (np.arange(36) + 0.5) * 2 * math.pi / 36
    post = norm.pdf(0.9, np.cos(centres), 0.5)
    np.testing.assert_allclose(d.probs, post / post.sum(), rtol=1e-9)
    assert d.argmax() == pytest.approx(centres[np.argmax(post)])


# -- SetOf terms ----------------------------------------------------------------------------

WEIGHTS = np.array([[0.6, 0.4], [0.5, 0.5], [1.0, 0.0]])
MEANS = np.array([[3.0, -3.05], [0.0, 1.5], [-2.0, 0.0]])  # a component straddling ±π
SIGMAS = np.array([[0.2, 0.3], [0.5, 0.1], [1.5, 1.0]])


def _mog_logpdf(x: float, loc: int) -> float:
    """eq. 4.3, 4.5, 4.7 written out directly."""
    total = 0.0
    for w, m, s in zip(WEIGHTS[loc], MEANS[loc], SIGMAS[loc], strict=True):
        d = (x - m + math.pi) % (2 * math.pi) - math.pi
        eta = 1.0 / (math.sqrt(2 * math.pi) * s * erf(math.pi / (math.sqrt(2) * s)))
        total += w * eta * math.exp(-d * d / (2 * s * s))
    return math.log(total)


def _localization() -> bp.Program:
    ve, c = bp.Angle("VE"), bp.Angle("C")
    mog = bp.AngleMixture(2, weights=WEIGHTS, means=MEANS, sigmas=SIGMAS)
    return bp.Program(
        [LOC, ve, c],
        [bp.P(LOC, form=bp.Uniform()), bp.P(ve, given=LOC, form=bp.SetOf(mog)),
         bp.P(c, given=LOC, form=bp.SetOf(mog))],
    )


def _localization_oracle(ve, c):
    def log_joint(a: dict) -> float:
        l = LOC.index(a["Loc"])
        return (-math.log(3) + sum(_mog_logpdf(x, l) for x in ve)
                + sum(_mog_logpdf(x, l) for x in c))
    return log_joint


SETS = [
    ([3.1, -3.1, 2.9], [0.1]),
    ([], [1.4, 1.6, 0.0, -0.1]),
    ([-2.0, 0.2, -1.0, 2.5, 3.0], []),
    ([0.0] * 9, [3.14, -3.14]),
]


def test_set_of_mixtures_in_angle_space() -> None:
    q = _localization().ask("Loc", ["VE", "C"])
    for mode in ("eager", "jit"):
        if mode == "jit":
            q.compile()
        for ve, c in SETS:
            d = q({"VE": ve, "C": c})
            assert q.mode == mode
            ref = enumerate_posterior({"Loc": LOC.values}, _localization_oracle(ve, c),
                                      ["Loc"])
            np.testing.assert_allclose(d.probs, ref, rtol=1e-9)
    # sets of 0..8 elements share one padded size: one trace; 9 elements pad to 16
    assert q.traces == 2


def test_set_of_in_a_batch_of_ragged_sets() -> None:
    q = _localization().ask("Loc", ["VE", "C"])
    d = q.batch({"VE": [s[0] for s in SETS], "C": [s[1] for s in SETS]})
    for i, (ve, c) in enumerate(SETS):
        ref = enumerate_posterior({"Loc": LOC.values}, _localization_oracle(ve, c), ["Loc"])
        np.testing.assert_allclose(d.probs[i], ref, rtol=1e-9)


def test_set_of_tables_over_discrete_elements() -> None:
    colour = bp.Discrete("Hue", list("ABCD"))
    table = np.array([[0.4, 0.1, 0.25], [0.3, 0.1, 0.25], [0.2, 0.4, 0.25], [0.1, 0.4, 0.25]])
    program = bp.Program([LOC, colour], [bp.P(LOC, form=bp.Table(P_LOC)),
                                         bp.P(colour, given=LOC, form=bp.SetOf(bp.Table(table)))])
    seen = ["A", "A", "C", "D"]
    d = program.ask("Loc", "Hue")({"Hue": seen})
    ref = enumerate_posterior(
        {"Loc": LOC.values},
        lambda a: math.log(P_LOC[LOC.index(a["Loc"])]) + sum(
            math.log(table[colour.index(h), LOC.index(a["Loc"])]) for h in seen),
        ["Loc"],
    )
    np.testing.assert_allclose(d.probs, ref, rtol=1e-12)


# -- sub-programs -------------------------------------------------------------------------

H = bp.Discrete("H", ["h0", "h1", "h2"])
X = bp.Discrete("X", ["x0", "x1"])
W = bp.Discrete("W", ["w0", "w1"])
Z = bp.Discrete("Z", ["z0", "z1", "z2"])
P_H = np.array([0.2, 0.5, 0.3])
P_X_H = np.array([[0.9, 0.5, 0.2], [0.1, 0.5, 0.8]])
P_W_H = np.array([[0.3, 0.6, 0.95], [0.7, 0.4, 0.05]])
P_X = np.array([0.35, 0.65])
P_Z_W = np.array([[0.6, 0.1], [0.3, 0.3], [0.1, 0.6]])


def _inner_question():
    inner = bp.Program([H, X, W], [bp.P(H, form=bp.Table(P_H)),
                                   bp.P(X, given=H, form=bp.Table(P_X_H)),
                                   bp.P(W, given=H, form=bp.Table(P_W_H))])
    return inner.ask("W", "X")


def _p_w_given_x() -> np.ndarray:
    joint = np.einsum("h,xh,wh->wx", P_H, P_X_H, P_W_H)
    return joint / joint.sum(axis=0, keepdims=True)


def test_sub_program_as_a_term() -> None:
    outer = bp.Program([X, W, Z], [bp.P(X, form=bp.Table(P_X)),
                                   bp.P(W, given=X, form=_inner_question()),
                                   bp.P(Z, given=W, form=bp.Table(P_Z_W))])
    p_w_x = _p_w_given_x()
    for z in Z.values:
        d = outer.ask("X", "Z")({"Z": z})
        ref = enumerate_posterior(
            {"X": X.values, "W": W.values},
            lambda a, z=z: (math.log(P_X[X.index(a["X"])])
                            + math.log(p_w_x[W.index(a["W"]), X.index(a["X"])])
                            + math.log(P_Z_W[Z.index(z), W.index(a["W"])])),
            ["X"],
        )
        np.testing.assert_allclose(d.probs, ref, rtol=1e-12)
    # the sub-program's left variable Known, its right-hand variable summed out
    d = outer.ask("Z", "W")({"W": "w1"})
    np.testing.assert_allclose(d.probs, P_Z_W[:, 1], rtol=1e-12)
    d = outer.ask("X", "W")({"W": "w1"})
    ref = P_X * p_w_x[1]
    np.testing.assert_allclose(d.probs, ref / ref.sum(), rtol=1e-12)


def test_sub_program_must_match_its_term() -> None:
    with pytest.raises(bp.FormError, match=r"P\(W \| Z\): the sub-program question knows \['X'\]"):
        bp.Program([Z, W], [bp.P(Z, form=bp.Uniform()),
                            bp.P(W, given=Z, form=_inner_question())])


# -- functional, deterministic and conjunction terms ------------------------------------------


def test_functional_term_of_an_observation() -> None:
    # the thesis's P(Fp | loc) ∝ 1 / (GA(Fp, fp_loc) + 1), GA here a toy distance
    references = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    fp = bp.Observation("Fp", encode=lambda v: np.asarray(v, dtype=float))

    def inverse_distance(obs, loc):
        ga = jnp.sum(jnp.abs(obs - jnp.asarray(references)[loc]), axis=-1)
        return -jnp.log1p(ga)

    program = bp.Program([LOC, fp], [bp.P(LOC, form=bp.Uniform()),
                                     bp.P(fp, given=LOC, form=bp.Functional(inverse_distance))])
    d = program.ask("Loc", "Fp")({"Fp": [0.8, 0.1]})
    ga = np.abs(np.array([0.8, 0.1]) - references).sum(axis=1)
    np.testing.assert_allclose(d.probs, (1 / (ga + 1)) / (1 / (ga + 1)).sum(), rtol=1e-12)
    batch = program.ask("Loc", "Fp").batch({"Fp": [[0.8, 0.1], [0.0, 0.9]]})
    np.testing.assert_allclose(batch.probs[0], d.probs, rtol=1e-12)


def test_dirac_and_conjunction_on_the_left() -> None:
    a, b, c = (bp.Discrete(n, [0, 1]) for n in "ABC")
    joint = np.array([[0.1, 0.2], [0.3, 0.4]])  # P(A B)
    program = bp.Program(
        [a, b, c],
        [bp.P([a, b], form=bp.Table(joint)),
         bp.P(c, given=[a, b], form=bp.Dirac(fn=lambda i, j: jnp.logical_xor(i, j)))],
    )
    d = program.ask(["A", "B"], "C")({"C": 1})
    ref = joint * np.array([[0, 1], [1, 0]])
    np.testing.assert_allclose(d.probs, ref / ref.sum(), rtol=1e-12)
    d = program.ask("A", ["B", "C"])({"B": 1, "C": 0})
    np.testing.assert_allclose(d.probs, [0.0, 1.0], atol=1e-15)
    assert program.ask("C")().prob(C=1) == pytest.approx(0.5)


# -- random discrete programs: answers sum to one and equal enumeration ---------------------


@st.composite
def _discrete_programs(draw):
    n = draw(st.integers(2, 5))
    sizes = [draw(st.integers(1, 3)) for _ in range(n)]
    parents = [sorted(draw(st.sets(st.integers(0, i - 1), max_size=min(i, 2))))
               if i else [] for i in range(n)]
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    tables = []
    for i in range(n):
        shape = (sizes[i], *(sizes[p] for p in parents[i]))
        t = rng.dirichlet(np.ones(sizes[i]), size=int(np.prod(shape[1:])))
        t[rng.random(t.shape) < 0.1] = 0.0  # some impossible values
        t[:, 0] += t.sum(axis=1) == 0
        t = t / t.sum(axis=1, keepdims=True)
        tables.append(np.moveaxis(t.reshape(*shape[1:], sizes[i]), -1, 0))
    order = list(rng.permutation(n))
    n_searched = draw(st.integers(1, min(2, n)))
    searched = order[:n_searched]
    known = order[n_searched: n_searched + draw(st.integers(0, n - n_searched))]
    values = [int(rng.integers(sizes[k])) for k in known]
    return sizes, parents, tables, searched, known, values


@settings(max_examples=15, deadline=None)
@given(_discrete_programs())
def test_random_discrete_programs_equal_enumeration(case) -> None:
    sizes, parents, tables, searched, known, values = case
    variables = [bp.Discrete(f"V{i}", list(range(s))) for i, s in enumerate(sizes)]
    program = bp.Program(variables, [
        bp.P(variables[i], given=[variables[p] for p in parents[i]], form=bp.Table(tables[i]))
        for i in range(len(sizes))
    ])
    evidence = {f"V{k}": v for k, v in zip(known, values, strict=True)}

    def log_joint(a: dict) -> float:
        if any(a[k] != v for k, v in evidence.items()):
            return -math.inf
        with np.errstate(divide="ignore"):
            return float(sum(np.log(tables[i][(a[f"V{i}"], *(a[f"V{p}"] for p in parents[i]))])
                             for i in range(len(sizes))))

    axes = {f"V{i}": list(range(s)) for i, s in enumerate(sizes)}
    names = [f"V{i}" for i in searched]
    q = program.ask(names, list(evidence))
    with np.errstate(invalid="ignore"):
        ref = enumerate_posterior(axes, log_joint, names)
    if not np.all(np.isfinite(ref)):
        with pytest.raises(bp.ZeroEvidenceError):
            q(evidence)
        return
    d = q(evidence)
    assert d.probs.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(d.probs, ref, atol=1e-12)


def test_sub_program_with_a_continuous_right_hand_variable() -> None:
    # inner: P(W) P(Y | W), asked P(W | Y); outer: P(Y) P(W | Y) = inner, P(Z | W)
    grid = np.linspace(-3.0, 4.0, 71)
    y = bp.Real("Y", grid=grid)
    p_w, means = np.array([0.4, 0.6]), np.array([-0.5, 1.5])
    inner = bp.Program([W, y], [bp.P(W, form=bp.Table(p_w)),
                                bp.P(y, given=W, form=bp.Gaussian(mean=means, std=0.8))])
    outer = bp.Program([y, W, Z], [bp.P(y, form=bp.Gaussian(mean=1.0, std=1.2)),
                                   bp.P(W, given=y, form=inner.ask("W", "Y")),
                                   bp.P(Z, given=W, form=bp.Table(P_Z_W))])

    def p_w_given(y_value):
        joint = p_w * norm.pdf(y_value, means, 0.8)
        return joint / joint.sum()

    d = outer.ask("Z", "Y")({"Y": 0.3})
    np.testing.assert_allclose(d.probs, P_Z_W @ p_w_given(0.3), rtol=1e-12)
    # Y Unknown: summed on its grid through the sub-program, vmapped over the grid values
    weights = norm.pdf(grid, 1.0, 1.2)  # uniform grid: equal cells
    mixture = sum(wt * p_w_given(g) for wt, g in zip(weights, grid, strict=True))
    expected = P_Z_W @ (mixture / weights.sum())
    np.testing.assert_allclose(outer.ask("Z")().probs, expected, rtol=1e-12)


def test_conjunction_with_an_unknown_left_variable_without_children() -> None:
    a, b = bp.Discrete("A", [0, 1, 2]), bp.Discrete("B", [0, 1])
    joint = np.array([[0.1, 0.2], [0.3, 0.1], [0.2, 0.1]])
    program = bp.Program([a, b], [bp.P([a, b], form=bp.Table(joint))])
    np.testing.assert_allclose(program.ask("A")().probs, joint.sum(axis=1), rtol=1e-12)
