"""Angle-space densities and EM (thesis eq. 4.3–4.14) against direct numerical computation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.special import erf

from bayesprog.angles import angle_diff, fit_mixture, mixture_logpdf, wrapped_normal_logpdf

angles = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(angles, angles)
def test_angle_diff_is_the_shortest_signed_rotation(a: float, b: float) -> None:
    d = float(angle_diff(a, b))
    assert -math.pi - 1e-12 <= d < math.pi + 1e-12
    # a + d lands on b modulo 2π, and no other representative is shorter
    assert math.isclose(math.cos(a + d), math.cos(b), abs_tol=1e-9)
    assert math.isclose(math.sin(a + d), math.sin(b), abs_tol=1e-9)


@pytest.mark.parametrize("sigma", [0.02, 0.3, 1.5, 4.0, 20.0])
@pytest.mark.parametrize("mean", [0.0, 3.1, -3.1])
def test_component_integrates_to_one_over_the_circle(mean: float, sigma: float) -> None:
    def density(x: float) -> float:
        return math.exp(float(wrapped_normal_logpdf(x, mean, sigma)))

    # split at the mean's antipode, where the circular distance has its kink
    points = sorted({-math.pi, float(angle_diff(0.0, mean + math.pi)), mean, math.pi})
    points = [p for p in points if -math.pi <= p <= math.pi]
    total = sum(
        integrate.quad(density, lo, hi, limit=200, epsabs=1e-12)[0]
        for lo, hi in itertools.pairwise(points)
    )
    assert total == pytest.approx(1.0, abs=1e-7)


def test_component_matches_eq_4_5_and_4_7_by_hand() -> None:
    x, mu, sigma = 2.9, -3.0, 0.4
    d = (x - mu + math.pi) % (2 * math.pi) - math.pi  # the short way round: -0.383...
    eta = 1.0 / (math.sqrt(2 * math.pi) * sigma * erf(math.pi / (math.sqrt(2) * sigma)))
    expected = math.log(eta) - d * d / (2 * sigma * sigma)
    assert float(wrapped_normal_logpdf(x, mu, sigma)) == pytest.approx(expected, rel=1e-12)


def test_mixture_is_the_weighted_sum_of_components() -> None:
    rng = np.random.default_rng(1)
    w = np.array([0.2, 0.5, 0.3])
    mu = np.array([-2.0, 0.5, 3.0])
    sd = np.array([0.1, 0.7, 2.0])
    x = rng.uniform(-math.pi, math.pi, 50)
    direct = np.log(
        sum(w[j] * np.exp(np.asarray(wrapped_normal_logpdf(x, mu[j], sd[j]))) for j in range(3))
    )
    np.testing.assert_allclose(np.asarray(mixture_logpdf(x, w, mu, sd)), direct, rtol=1e-10)


def _sample(rng, weights, means_deg, sds_deg, n):
    c = rng.choice(len(weights), n, p=weights)
    x = np.radians(means_deg)[c] + rng.normal(0.0, np.radians(sds_deg)[c])
    return np.mod(x + math.pi, 2 * math.pi) - math.pi


def _matched(fit_means, true_means):
    """Permutation of the fitted components that best matches the true means."""
    best = None
    for perm in itertools.permutations(range(len(true_means))):
        err = np.abs(np.asarray(angle_diff(fit_means[list(perm)], true_means)))
        if best is None or err.max() < best[1].max():
            best = (list(perm), err)
    return best


@pytest.mark.parametrize(
    ("weights", "means", "sds"),
    [
        ([0.5, 0.3, 0.2], [178.0, -60.0, 40.0], [8.0, 10.0, 5.0]),  # one component straddles ±π
        ([0.4, 0.35, 0.25], [-175.0, 175.0 - 90.0, 0.0], [6.0, 12.0, 9.0]),
    ],
)
def test_em_recovers_a_known_wrapped_mixture(weights, means, sds) -> None:
    rng = np.random.default_rng(7)
    x = _sample(rng, weights, means, sds, 2000)
    fit = fit_mixture(x, 3)
    perm, err = _matched(fit.means, np.radians(means))
    assert np.degrees(err).max() < 2.0, np.degrees(fit.means)
    np.testing.assert_allclose(fit.weights[perm], weights, atol=0.03)
    assert np.all(np.diff(fit.history[: int(fit.iterations)]) >= -1e-9 * abs(fit.log_likelihood))


@pytest.mark.parametrize("seed", range(6))
def test_em_log_likelihood_never_decreases(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # hard cases: near-uniform data (wide components hit the η correction), few points, k = 8
    uniform = rng.uniform(-math.pi, math.pi, 150)
    x = np.concatenate([uniform, _sample(rng, [1.0], [170.0], [3.0], 30)])
    fit = fit_mixture(x, 8, max_iter=150, tol=0.0)
    steps = np.diff(fit.history)
    assert np.all(steps >= -1e-9 * abs(fit.log_likelihood)), steps.min()
    # the reported final likelihood is the likelihood of the returned parameters
    ll = np.sum(np.asarray(mixture_logpdf(x, fit.weights, fit.means, fit.sigmas)))
    assert fit.log_likelihood == pytest.approx(ll, rel=1e-6)


def test_batched_ragged_fit_equals_separate_fits() -> None:
    rng = np.random.default_rng(3)
    a = _sample(rng, [0.6, 0.4], [20.0, -120.0], [5.0, 9.0], 60)
    b = _sample(rng, [0.5, 0.5], [170.0, 90.0], [4.0, 4.0], 35)
    x = np.zeros((2, 60))
    mask = np.zeros((2, 60), dtype=bool)
    x[0], mask[0] = a, True
    x[1, :35], mask[1, :35] = b, True
    x[1, 35:] = 99.0  # padding must not matter
    batched = fit_mixture(x, 2, mask=mask)
    for g, data in enumerate([a, b]):
        single = fit_mixture(data, 2)
        np.testing.assert_allclose(batched.means[g], single.means, atol=1e-6)
        np.testing.assert_allclose(batched.sigmas[g], single.sigmas, atol=1e-6)
        np.testing.assert_allclose(batched.weights[g], single.weights, atol=1e-6)


def test_restarts_never_do_worse_than_the_first_start() -> None:
    rng = np.random.default_rng(5)
    x = _sample(rng, [0.3, 0.3, 0.4], [10.0, 130.0, -110.0], [6.0, 6.0, 6.0], 120)
    one = fit_mixture(x, 3)
    many = fit_mixture(x, 3, n_init=4, seed=1)
    assert many.log_likelihood >= one.log_likelihood - 1e-9


def test_bad_input_is_refused_with_a_reason() -> None:
    with pytest.raises(ValueError, match="NaN"):
        fit_mixture(np.array([0.1, np.nan]), 1)
    with pytest.raises(ValueError, match="k >= 1"):
        fit_mixture(np.array([0.1]), 0)
    with pytest.raises(ValueError, match="mask shape"):
        fit_mixture(np.zeros(3), 1, mask=np.ones(2, dtype=bool))


def test_angle_mixture_plot_draws_the_density_per_degree() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import bayesprog as bp

    rng = np.random.default_rng(0)
    x = _sample(rng, [0.6, 0.4], [170.0, -30.0], [6.0, 10.0], 400)
    fit = fit_mixture(x, 2)
    ax = bp.plot_angle_mixture(fit.weights, fit.means, fit.sigmas, samples=x)
    total = ax.lines[-1]
    degrees, density = total.get_xdata(), total.get_ydata()
    # a density per degree integrates to one over the circle
    assert float(np.sum(density[:-1] * np.diff(degrees))) == pytest.approx(1.0, abs=1e-3)
    assert len(ax.lines) == 3  # two components and their mixture
