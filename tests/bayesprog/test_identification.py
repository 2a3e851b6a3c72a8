"""Identification against direct computation: Laplace/Lidstone counts, the mean and standard
deviation of thesis eq. 5.23–5.24, exact incremental updates, EM in angle space."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

import bayesprog as bp
from bayesprog.angles import fit_mixture

LOC = bp.Discrete("Loc", ["a", "b", "c"])
DOOR = bp.Discrete("Door", ["open", "closed"])
OBS = bp.Discrete("O", ["o0", "o1", "o2", "o3"])
Y = bp.Real("Y")


def _data(rng: np.random.Generator, n: int) -> dict:
    loc = rng.choice(3, n, p=[0.5, 0.3, 0.2])
    door = rng.choice(2, n)
    return {
        "Loc": [LOC.values[i] for i in loc],
        "Door": [DOOR.values[i] for i in door],
        "O": [OBS.values[i] for i in rng.choice(4, n)],
        "Y": rng.normal(loc * 2.0 + door, 0.5 + 0.3 * loc),
    }


def _program(alpha: float = 1.0) -> bp.Program:
    return bp.Program(
        [LOC, DOOR, OBS, Y],
        [bp.P(LOC, form=bp.Table(alpha=alpha)),
         bp.P(DOOR, given=LOC, form=bp.Table(alpha=alpha)),
         bp.P(OBS, given=[LOC, DOOR], form=bp.Table(alpha=alpha)),
         bp.P(Y, given=[LOC, DOOR], form=bp.Gaussian())],
    )


def _probs(program: bp.Program, term: int) -> np.ndarray:
    return np.exp(np.asarray(program.params[term]["theta"]["log_probs"]))


@pytest.mark.parametrize("alpha", [1.0, 0.5, 3.0])
def test_tables_are_lidstone_posterior_means(alpha: float) -> None:
    rng = np.random.default_rng(1)
    data = _data(rng, 400)
    learned = _program(alpha).identify(data)
    loc = np.array([LOC.index(v) for v in data["Loc"]])
    door = np.array([DOOR.index(v) for v in data["Door"]])
    obs = np.array([OBS.index(v) for v in data["O"]])
    counts = np.zeros((4, 3, 2))
    np.add.at(counts, (obs, loc, door), 1)
    expected = (counts + alpha) / (counts.sum(axis=0) + 4 * alpha)
    np.testing.assert_allclose(_probs(learned, 2), expected, rtol=1e-12)
    prior = (np.bincount(loc, minlength=3) + alpha) / (400 + 3 * alpha)
    np.testing.assert_allclose(_probs(learned, 0), prior, rtol=1e-12)


def test_gaussians_follow_eq_5_23_and_5_24() -> None:
    rng = np.random.default_rng(2)
    data = _data(rng, 500)
    learned = _program().identify(data)
    theta = learned.params[3]["theta"]
    loc = np.array([LOC.index(v) for v in data["Loc"]])
    door = np.array([DOOR.index(v) for v in data["Door"]])
    for i in range(3):
        for j in range(2):
            o = data["Y"][(loc == i) & (door == j)]
            mu = o.sum() / o.size  # eq. 5.23
            sigma = math.sqrt((o**2).sum() / o.size - mu**2)  # eq. 5.24
            assert float(theta["mean"][i, j]) == pytest.approx(mu, rel=1e-12)
            assert float(theta["std"][i, j]) == pytest.approx(sigma, rel=1e-9)


def test_update_is_exact_incremental_learning() -> None:
    rng = np.random.default_rng(3)
    first, second, third = _data(rng, 200), _data(rng, 150), _data(rng, 1)
    union = {k: np.concatenate([np.asarray(first[k]), np.asarray(second[k]),
                                np.asarray(third[k])]) for k in first}
    program = _program()
    stepwise = program.identify(first).update(second).update(third)
    at_once = program.identify(union)
    for a, b in zip(stepwise.params, at_once.params, strict=True):
        for key in a["theta"]:
            np.testing.assert_allclose(np.asarray(a["theta"][key]), np.asarray(b["theta"][key]),
                                       rtol=1e-12, atol=1e-14)
    # updating a program never identified is identifying it
    from_scratch = program.update(first)
    np.testing.assert_allclose(np.asarray(from_scratch.params[3]["theta"]["std"]),
                               np.asarray(program.identify(first).params[3]["theta"]["std"]))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 60), st.integers(0, 60))
def test_update_after_any_split_equals_identify_on_the_union(seed: int, n1: int, n2: int) -> None:
    rng = np.random.default_rng(seed)
    # every part holds two rows of each (Loc, Door), so that each part alone is learnable
    cover = {"Loc": [l for l in LOC.values for _ in range(4)],
             "Door": [d for _ in LOC.values for d in DOOR.values for _ in range(2)]}
    parts = []
    for n in (n1, n2):
        extra = _data(rng, n)
        y = np.concatenate([rng.normal(0, 1, len(cover["Loc"])), extra["Y"]])
        parts.append({"Loc": cover["Loc"] + extra["Loc"], "Door": cover["Door"] + extra["Door"],
                      "Y": y})
    union = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]}
    program = bp.Program([LOC, DOOR, Y], [bp.P(LOC, form=bp.Table()),
                                          bp.P(DOOR, given=LOC, form=bp.Table(alpha=0.5)),
                                          bp.P(Y, given=[LOC, DOOR], form=bp.Gaussian())])
    stepwise = program.update(parts[0]).update(parts[1])
    at_once = program.identify(union)
    for a, b in zip(stepwise.params, at_once.params, strict=True):
        for key in a["theta"]:
            np.testing.assert_allclose(np.asarray(a["theta"][key]), np.asarray(b["theta"][key]),
                                       rtol=1e-9, atol=1e-12)


def test_identify_returns_a_new_program_and_keeps_given_terms() -> None:
    given = bp.Table([0.2, 0.3, 0.5])
    program = bp.Program([LOC, Y], [bp.P(LOC, form=given), bp.P(Y, given=LOC, form=bp.Gaussian())])
    learned = program.identify({"Loc": ["a", "b", "c"] * 2, "Y": [0.0, 1.0, 2.0, 0.4, 1.5, 2.2]})
    assert program.params[1]["theta"] is None and learned is not program
    np.testing.assert_allclose(_probs(learned, 0), [0.2, 0.3, 0.5])
    assert "[to identify]" in repr(program) and "[to identify]" not in repr(learned)


def test_min_std_floors_a_learned_spread() -> None:
    program = bp.Program([LOC, Y], [bp.P(LOC, form=bp.Uniform()),
                                    bp.P(Y, given=LOC, form=bp.Gaussian(min_std=0.25))])
    learned = program.identify({"Loc": ["a", "b", "c", "c"], "Y": [1.0, 2.0, 3.0, 3.1]})
    np.testing.assert_allclose(np.asarray(learned.params[1]["theta"]["std"]), [0.25, 0.25, 0.25])


def test_conjunction_on_the_left_is_learned_as_a_joint_table() -> None:
    program = bp.Program([LOC, DOOR], [bp.P([LOC, DOOR], form=bp.Table(alpha=0.0))])
    data = {"Loc": ["a", "a", "b", "c"], "Door": ["open", "closed", "open", "open"]}
    learned = program.identify(data)
    expected = np.array([[0.25, 0.25], [0.25, 0.0], [0.25, 0.0]])
    np.testing.assert_allclose(_probs(learned, 0), expected)
    assert learned.ask("Door", "Loc")({"Loc": "a"}).prob(Door="open") == pytest.approx(0.5)


# -- mixtures of Gaussians in angle space ---------------------------------------------------


def _sample_mixture(rng, weights, means, sigmas, n):
    """Draws from P_MOG of eq. 4.3/4.5/4.7: a component, then a normal distance to its mean
    truncated to (−π, π) — the density of eq. 4.5 — wrapped onto [−π, π)."""
    comp = rng.choice(len(weights), n, p=weights)
    d = rng.normal(0.0, np.asarray(sigmas)[comp])
    while np.any(bad := np.abs(d) >= math.pi):
        d[bad] = rng.normal(0.0, np.asarray(sigmas)[comp[bad]])
    return np.mod(np.asarray(means)[comp] + d + math.pi, 2 * math.pi) - math.pi


TRUE = {
    "a": ([0.5, 0.3, 0.2], [3.05, -1.0, 1.2], [0.25, 0.3, 0.2]),  # first straddles ±π
    "b": ([0.6, 0.4], [-3.1, 0.5], [0.15, 0.4]),  # so does this one, from the other side
}


def _circular_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.mod(a - b + math.pi, 2 * math.pi) - math.pi)


def test_angle_mixture_em_recovers_known_mixtures() -> None:
    rng = np.random.default_rng(4)
    loc = bp.Discrete("Loc", ["a", "b"])
    feature = bp.Angle("F")
    rows, locs = [], []
    for name, (w, m, s) in TRUE.items():
        x = _sample_mixture(rng, w, m, s, 2000)
        rows += [list(chunk) for chunk in np.array_split(x, 100)]  # 100 sets of 20 angles
        locs += [name] * 100
    programs = {
        k: bp.Program([loc, feature], [bp.P(loc, form=bp.Uniform()),
                                       bp.P(feature, given=loc,
                                            form=bp.SetOf(bp.AngleMixture(k, n_init=3)))])
        for k in (3, 2)
    }
    for k, program in programs.items():
        theta = program.identify({"Loc": locs, "F": rows}).params[1]["theta"]
        name = "a" if k == 3 else "b"
        i = loc.index(name)
        w_true, m_true, _ = (np.asarray(v) for v in TRUE[name])
        means = np.asarray(theta["means"][i])
        weights = np.asarray(theta["weights"][i])
        order = [int(np.argmin(_circular_error(means, m))) for m in m_true]
        assert sorted(order) == list(range(k))
        assert np.all(np.degrees(_circular_error(means[order], m_true)) < 2.0)
        assert np.all(np.abs(weights[order] - w_true) < 0.03)


def test_angle_mixture_is_fitted_by_the_angle_space_em_and_never_decreases() -> None:
    rng = np.random.default_rng(5)
    w, m, s = TRUE["a"]
    x = _sample_mixture(rng, w, m, s, 600)
    feature = bp.Angle("F")
    program = bp.Program([feature], [bp.P(feature, form=bp.AngleMixture(3))])
    theta = program.identify({"F": x}).params[0]["theta"]
    fit = fit_mixture(x[None], 3)
    # identify runs the same EM in a fused kernel: the same iterates to rounding, so the
    # same fit up to where rounding moves the stopping test (tol = 1e-8) by an iteration.
    np.testing.assert_allclose(np.asarray(theta["means"]), fit.means[0], rtol=1e-8)
    history = fit.history[0][np.isfinite(fit.history[0])]
    assert history.size > 2
    assert np.all(np.diff(history) >= -1e-9 * np.abs(history[1:]))


def test_the_fused_em_kernel_equals_fit_mixture_on_ragged_groups_with_restarts() -> None:
    from bayesprog.forms._angle_em import fit_groups

    rng = np.random.default_rng(7)
    w, m, s = TRUE["a"]
    x = _sample_mixture(rng, w, m, s, 900)
    groups = [x[:40], x[40:700], x[700:]]
    padded = np.zeros((3, 660))
    mask = np.zeros((3, 660), dtype=bool)
    for i, g in enumerate(groups):
        padded[i, : len(g)], mask[i, : len(g)] = g, True
    ref = fit_mixture(padded, 3, mask=mask, n_init=3, seed=2)
    got = fit_groups(groups, 3, max_iter=200, tol=1e-8, min_sigma=math.radians(0.5), n_init=3,
                     seed=2)
    np.testing.assert_allclose(got.log_likelihood, ref.log_likelihood, rtol=1e-10)
    # Restarts that reach one optimum with its components in another order tie to rounding:
    # compare the mixtures, components sorted by mean.
    for i in range(3):
        a, b = np.argsort(got.means[i]), np.argsort(ref.means[i])
        for key in ("weights", "means", "sigmas"):
            np.testing.assert_allclose(getattr(got, key)[i][a], getattr(ref, key)[i][b],
                                       rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("sigma", [0.03, 0.5, 3.0, 20.0])
def test_each_component_density_integrates_to_one_over_the_circle(sigma: float) -> None:
    feature = bp.Angle("F")
    single = bp.Discrete("One", ["only"])
    form = bp.AngleMixture(1, weights=[[1.0]], means=[[2.9]], sigmas=[[sigma]])
    program = bp.Program([single, feature], [bp.P(single, form=bp.Uniform()),
                                             bp.P(feature, given=single, form=form)])
    q = program.ask("One", "F")

    def density(x: float) -> float:
        return float(np.exp(q.log_joint({"F": x})[0]))

    antipode = 2.9 - math.pi
    pieces = [(-math.pi, antipode), (antipode, 2.9), (2.9, math.pi)]
    total = sum(quad(density, lo, hi, epsabs=1e-12, limit=200)[0] for lo, hi in pieces)
    assert total == pytest.approx(1.0, abs=1e-7)
    # and the engine's own quadrature on bins of a Searched angle sums to one as well
    binned = bp.Angle("F", bins=3600)
    program = bp.Program([binned], [bp.P(binned, form=bp.AngleMixture(
        1, weights=[1.0], means=[2.9], sigmas=[sigma]))])
    mass = np.exp(np.asarray(program.ask("F").log_joint({}))).sum()
    assert mass == pytest.approx(1.0, abs=1e-6)


def test_update_of_an_angle_mixture_refits_on_all_the_angles() -> None:
    rng = np.random.default_rng(6)
    w, m, s = TRUE["b"]
    x = _sample_mixture(rng, w, m, s, 400)
    feature = bp.Angle("F")
    program = bp.Program([feature], [bp.P(feature, form=bp.AngleMixture(2))])
    stepwise = program.identify({"F": x[:150]}).update({"F": x[150:]})
    at_once = program.identify({"F": x})
    for key in ("weights", "means", "sigmas"):
        np.testing.assert_allclose(np.asarray(stepwise.params[0]["theta"][key]),
                                   np.asarray(at_once.params[0]["theta"][key]), rtol=1e-9)
