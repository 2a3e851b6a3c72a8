"""The Fig. 4.4 program against a direct computation of P(Loc | C VE CP)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayesprog.angles import fit_mixture, mixture_logpdf
from programs.localization import localization


def _views(rng, base, count, noise):
    v = base + rng.normal(0.0, noise, (count, *base.shape))
    return list(np.mod(v + math.pi, 2 * math.pi) - math.pi)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    places = ["hall", "office", "lab"]
    rows = {"Loc": [], "C": [], "VE": []}
    for p in places:
        base_c = rng.uniform(-math.pi, math.pi, 4)
        base_v = rng.uniform(-math.pi, math.pi, 6)
        for c, v in zip(_views(rng, base_c, 5, 0.08), _views(rng, base_v, 5, 0.08), strict=True):
            rows["Loc"].append(p)
            rows["C"].append(c)
            rows["VE"].append(v)
    return places, rows


def _place_mixtures(places, rows, k):
    """One mixture per place and feature, fitted place by place on that place's angles."""
    fits = {}
    for p in places:
        for f in ("C", "VE"):
            angles = [a for a, loc in zip(rows[f], rows["Loc"], strict=True) if loc == p]
            fits[p, f] = fit_mixture(np.concatenate(angles), k)
    return fits


def _brute_force(places, fits, observation):
    """Π_f Π_i P_MOG(f_i | loc), normalised over Loc."""
    log_post = []
    for p in places:
        total = 0.0
        for f in ("C", "VE"):
            fit = fits[p, f]
            total += float(np.sum(mixture_logpdf(np.asarray(observation[f]), fit.weights,
                                                 fit.means, fit.sigmas)))
        log_post.append(total)
    log_post = np.array(log_post)
    post = np.exp(log_post - log_post.max())
    return post / post.sum()


def test_posterior_over_places_equals_brute_force(data) -> None:
    places, rows = data
    program = localization(places, features=("C", "VE"), k=2).identify(rows)
    question = program.ask("Loc", known=["C", "VE"])
    fits = _place_mixtures(places, rows, 2)
    for i in (0, 7, 12):
        observation = {"C": rows["C"][i][:3], "VE": rows["VE"][i]}  # a partial view too
        d = question(observation)
        np.testing.assert_allclose(d.probs, _brute_force(places, fits, observation),
                                   rtol=1e-6, atol=1e-12)
        assert d.argmax() == rows["Loc"][i]


def test_batch_of_ragged_sets_equals_single_questions(data) -> None:
    places, rows = data
    program = localization(places, features=("C", "VE"), k=2).identify(rows)
    question = program.ask("Loc", known=["C", "VE"])
    sets_c = [rows["C"][i][: 1 + i % 4] for i in range(6)]
    sets_v = [rows["VE"][i] for i in range(6)]
    batch = question.batch({"C": sets_c, "VE": sets_v}).probs
    for i in range(6):
        np.testing.assert_allclose(batch[i], question({"C": sets_c[i], "VE": sets_v[i]}).probs,
                                   rtol=1e-9)


def test_decomposition_reads_like_fig_4_4() -> None:
    program = localization(["a", "b"])
    assert program.decomposition_string() == (
        "P(Loc C VE CP) = P(Loc) P(C | Loc) P(VE | Loc) P(CP | Loc)"
    )
