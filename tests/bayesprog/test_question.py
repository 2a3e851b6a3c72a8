"""Compiled questions: the Distribution they return, batches, compilation once, embedding in
other jitted code, likelihood weighting, both precisions."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

import bayesprog as bp

RAIN = bp.Discrete("Rain", ["no", "yes"])
SPRINKLER = bp.Discrete("Sprinkler", ["off", "on"])
GRASS = bp.Discrete("Grass", ["dry", "wet"])
P_RAIN = np.array([0.8, 0.2])
P_SPRINKLER = np.array([[0.6, 0.99], [0.4, 0.01]])  # (Sprinkler, Rain)
P_GRASS = np.zeros((2, 2, 2))  # (Grass, Sprinkler, Rain)
P_GRASS[1] = [[0.0, 0.8], [0.9, 0.99]]
P_GRASS[0] = 1 - P_GRASS[1]


def _sprinkler() -> bp.Program:
    return bp.Program(
        [RAIN, SPRINKLER, GRASS],
        [bp.P(RAIN, form=bp.Table(P_RAIN)),
         bp.P(SPRINKLER, given=RAIN, form=bp.Table(P_SPRINKLER)),
         bp.P(GRASS, given=[SPRINKLER, RAIN], form=bp.Table(P_GRASS))],
        name="sprinkler",
    )


def _joint_given_wet() -> np.ndarray:
    joint = np.einsum("r,sr,sr->sr", P_RAIN, P_SPRINKLER, P_GRASS[1])  # (Sprinkler, Rain)
    return joint / joint.sum()


# -- Distribution ---------------------------------------------------------------------------


def test_distribution_of_two_searched_variables() -> None:
    program = _sprinkler()
    d = program.ask([RAIN, "Sprinkler"], GRASS)({"Grass": "wet"})
    expected = _joint_given_wet().T  # axes in the order asked: Rain, Sprinkler
    assert [v.name for v in d.variables] == ["Rain", "Sprinkler"]
    np.testing.assert_allclose(d.probs, expected, rtol=1e-12)
    i, j = np.unravel_index(np.argmax(expected), expected.shape)
    assert d.argmax() == {"Rain": RAIN.values[i], "Sprinkler": SPRINKLER.values[j]}
    top = d.top(2)
    assert top[0] == ((RAIN.values[i], SPRINKLER.values[j]), pytest.approx(expected[i, j]))
    assert top[0][1] >= top[1][1]
    p = expected[expected > 0]
    assert d.entropy() == pytest.approx(float(-(p * np.log(p)).sum()), rel=1e-12)
    rain = d.marginal("Rain")
    np.testing.assert_allclose(rain.probs, expected.sum(axis=1), rtol=1e-12)
    assert d.prob(Rain="yes") == pytest.approx(expected[1].sum())
    assert d.prob({"Rain": "yes", "Sprinkler": "on"}) == pytest.approx(expected[1, 1])
    swapped = d.marginal(["Sprinkler", "Rain"])
    np.testing.assert_allclose(swapped.probs, expected.T)
    assert d.method == "exact" and d.stderr is None


def test_distribution_display() -> None:
    d = _sprinkler().ask("Rain", "Grass")({"Grass": "wet"})
    text = repr(d)
    assert "P(Rain | Grass=wet)" in text and "Rain=yes" in text and "[exact]" in text
    html = d._repr_html_()
    assert "<table>" in html and "Rain=no" in html
    import matplotlib

    matplotlib.use("Agg")
    ax = d.plot()
    assert ax.get_xlabel() == "Rain"
    assert len(ax.patches) == 2


def test_batch_distribution_rows() -> None:
    q = _sprinkler().ask("Rain", ["Sprinkler", "Grass"])
    d = q.batch({"Sprinkler": ["off", "on", "on"], "Grass": ["wet", "wet", "dry"]})
    assert d.batched and len(d) == 3 and d.probs.shape == (3, 2)
    for i, (s, g) in enumerate([("off", "wet"), ("on", "wet"), ("on", "dry")]):
        np.testing.assert_allclose(d[i].probs, q({"Sprinkler": s, "Grass": g}).probs, rtol=1e-12)
    assert d.argmax() == [d[i].argmax() for i in range(3)]
    np.testing.assert_allclose(d.entropy(), [d[i].entropy() for i in range(3)])
    assert "3 rows" in repr(d)


# -- compilation ----------------------------------------------------------------------------


def test_questions_are_cached_and_compiled_once() -> None:
    program = _sprinkler()
    q = program.ask("Rain", ["Grass", "Sprinkler"])
    assert program.ask(RAIN, [SPRINKLER, GRASS]) is q  # names or variables, any Known order
    for s in SPRINKLER.values:
        for g in GRASS.values:
            q({"Sprinkler": s, "Grass": g})
    assert q.traces == 0 and q.mode == "eager"  # first answers do not wait for XLA
    q.compile()
    for s in SPRINKLER.values:
        for g in GRASS.values:
            q({"Sprinkler": s, "Grass": g})
    assert q.traces == 1 and q.mode == "jit"
    q.batch({"Sprinkler": ["on"] * 5, "Grass": ["wet"] * 5})
    q.batch({"Sprinkler": ["off"] * 5, "Grass": ["dry"] * 5})
    assert q.traces == 2  # one trace for the vmapped function, none for new values
    assert q.method == "exact" and "Question(P(Rain | Grass Sprinkler)" in repr(q)


def test_log_joint_fn_embeds_in_a_jitted_scan() -> None:
    # An observation program P(S) P(O | S), asked P(S | O): the Bayes filter's
    # log-likelihood vector, used inside a lax.scan over time.
    state = bp.Discrete("S", ["s0", "s1", "s2"])
    obs = bp.Real("O")
    means = np.array([-1.0, 0.0, 2.0])
    program = bp.Program([state, obs], [bp.P(state, form=bp.Uniform()),
                                        bp.P(obs, given=state,
                                             form=bp.Gaussian(mean=means, std=0.7))])
    q = program.ask("S", "O")
    observations = np.array([0.1, 1.9, -0.8, 2.2])

    @jax.jit
    def run(ys):
        def step(log_belief, y):
            log_belief = log_belief + q.log_joint_fn({"O": y})
            return log_belief - jax.nn.logsumexp(log_belief), log_belief
        return jax.lax.scan(step, jnp.zeros(3) - math.log(3), ys)

    final, _ = run(jnp.asarray(observations))
    post = norm.logpdf(observations[:, None], means, 0.7).sum(axis=0)
    np.testing.assert_allclose(np.exp(final), np.exp(post - np.logaddexp.reduce(post)),
                               rtol=1e-10)
    encoded = q.encode_known({"O": 0.1})
    np.testing.assert_allclose(q.log_joint_fn(encoded), q.log_joint({"O": 0.1}), rtol=1e-12)
    np.testing.assert_allclose(q.log_joint({"O": 0.1}),
                               norm.logpdf(0.1, means, 0.7) - math.log(3), rtol=1e-12)


# -- likelihood weighting -------------------------------------------------------------------


def test_likelihood_weighting_agrees_with_exact_within_its_standard_error() -> None:
    program = _sprinkler()
    exact = program.ask("Rain", "Grass")({"Grass": "wet"})
    q = program.ask("Rain", "Grass", method="likelihood_weighting", samples=20_000)
    d = q({"Grass": "wet"}, key=jax.random.key(0))
    assert q.method == d.method == "likelihood_weighting"
    assert d.stderr is not None and np.all(d.stderr > 0)
    assert np.all(np.abs(d.probs - exact.probs) < 4 * d.stderr + 1e-12)
    assert d.probs.sum() == pytest.approx(1.0)
    again = q({"Grass": "wet"}, key=jax.random.key(0))
    np.testing.assert_array_equal(again.probs, d.probs)
    rows = q.batch({"Grass": ["wet", "dry"]}, key=jax.random.key(1))
    dry = program.ask("Rain", "Grass")({"Grass": "dry"})
    assert np.all(np.abs(rows.probs[1] - dry.probs) < 4 * rows.stderr[1] + 1e-12)


def test_likelihood_weighting_samples_a_continuous_unknown_without_grid() -> None:
    # T ~ N(0, 1) Unknown without a grid, S | T logistic: exact inference refuses,
    # likelihood weighting draws T from its Gaussian.
    t = bp.Real("T")
    s = bp.Discrete("S", ["off", "on"])
    reading = bp.Real("R")

    def switch(s_index, t_value):
        p_on = jax.nn.sigmoid(2.0 * t_value)
        return jnp.where(s_index == 1, jnp.log(p_on), jnp.log1p(-p_on))

    program = bp.Program(
        [t, s, reading],
        [bp.P(t, form=bp.Gaussian(mean=0.0, std=1.0)),
         bp.P(s, given=t, form=bp.Functional(switch)),
         bp.P(reading, given=s, form=bp.Gaussian(mean=[-1.0, 1.0], std=1.0))],
    )
    with pytest.raises(bp.QuestionError, match="Unknown variable T"):
        program.ask("S", "R")
    d = program.ask("S", "R", method="likelihood_weighting", samples=40_000)(
        {"R": 0.4}, key=jax.random.key(3))
    from scipy.integrate import quad

    p_on = quad(lambda x: norm.pdf(x) / (1 + np.exp(-2 * x)), -10, 10)[0]
    like = norm.pdf(0.4, [-1.0, 1.0], 1.0) * np.array([1 - p_on, p_on])
    expected = like / like.sum()
    assert np.all(np.abs(d.probs - expected) < 4 * d.stderr)


# -- both precisions ------------------------------------------------------------------------


def test_engine_works_without_x64() -> None:
    """The suite runs with x64 on; a fresh interpreter checks the float32 path."""
    script = textwrap.dedent(
        """
        import jax, numpy as np
        jax.config.update("jax_enable_x64", False)
        import bayesprog as bp
        x = bp.Discrete("X", ["a", "b"]); y = bp.Real("Y")
        f = bp.Angle("F")
        prog = bp.Program([x, y, f], [
            bp.P(x, form=bp.Table([0.3, 0.7])),
            bp.P(y, given=x, form=bp.Gaussian()),
            bp.P(f, given=x, form=bp.SetOf(bp.AngleMixture(1))),
        ]).identify({"X": ["a", "b", "a", "b"], "Y": [0.0, 2.0, 0.2, 2.4],
                     "F": [[0.1, 0.2], [3.0], [0.0], [-3.1, 3.1]]})
        q = prog.ask("X", ["Y", "F"])
        d = q({"Y": 1.1, "F": [0.05]})
        assert d.probs.dtype == np.float32, d.probs.dtype
        b = q.batch({"Y": [1.1, 5.0], "F": [[0.05], [3.1, 3.0]]})
        np.testing.assert_allclose(b.probs[0], d.probs, rtol=1e-5)
        lw = prog.ask("X", ["Y", "F"], method="likelihood_weighting", samples=4000)
        s = lw({"Y": 1.1, "F": [0.05]}, key=jax.random.key(0))
        assert np.all(np.abs(s.probs - d.probs) < 5 * s.stderr + 1e-6)
        print("ok", d.probs)
        """
    )
    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, "-c", script], cwd=root, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.startswith("ok")


def test_enable_x64_switches_jax_precision() -> None:
    before = jax.config.jax_enable_x64
    try:
        bp.enable_x64(True)
        assert jnp.zeros(()).dtype == jnp.float64
    finally:
        bp.enable_x64(before)


def _chain_of_sums(size: int) -> bp.Program:
    """V_i | V_0..V_{i-1}: V_i = (Σ parents) mod size with probability 0.9; every term
    depends on all earlier variables, so the exact contraction grows as size^6."""
    variables = [bp.Discrete(f"V{i}", list(range(size))) for i in range(6)]

    def noisy_sum(v, *parents):
        target = sum(parents, jnp.zeros((), jnp.int32)) % size
        return jnp.where(v == target, jnp.log(0.9), jnp.log(0.1 / (size - 1)))

    return bp.Program(variables, [
        bp.P(v, given=variables[:i], form=bp.Functional(noisy_sum) if i else bp.Uniform())
        for i, v in enumerate(variables)
    ])


def test_too_large_exact_contraction_points_to_sampling() -> None:
    big = _chain_of_sums(24)
    with pytest.raises(bp.QuestionError, match=r"array of 191,102,976 entries .* use "
                                               r"method='likelihood_weighting'"):
        big.ask(["V0", "V5"])
    d = big.ask(["V0", "V5"], method="likelihood_weighting", samples=2000)(
        key=jax.random.key(2))
    assert d.probs.shape == (24, 24) and d.probs.sum() == pytest.approx(1.0)
    small = _chain_of_sums(3)
    exact = small.ask("V0", "V5")({"V5": 1})
    approx = small.ask("V0", "V5", method="likelihood_weighting", samples=20_000)(
        {"V5": 1}, key=jax.random.key(4))
    assert np.all(np.abs(approx.probs - exact.probs) < 4 * approx.stderr + 1e-12)


def test_known_values_may_be_keyed_by_variables() -> None:
    q = _sprinkler().ask(RAIN, GRASS)
    np.testing.assert_array_equal(q({GRASS: "wet"}).probs, q({"Grass": "wet"}).probs)
    np.testing.assert_array_equal(q.batch({GRASS: ["wet"]}).probs[0], q({"Grass": "wet"}).probs)
