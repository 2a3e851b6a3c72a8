"""The Fig. 4.14 program against a direct computation of P(Loc | C VE Fp)."""

from __future__ import annotations

import math

import numpy as np

from bayesprog.angles import fit_mixture, mixture_logpdf
from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.likelihood import alignment_likelihood, fingerprint_encoder
from programs.fusion import fusion

PLACES = ["corridor", "office", "kitchen"]
STRINGS = ["cIfvnvcvfnvv", "vvncvnncvBnv", "fvBccEnvcIvf"]


def _training(rng):
    rows = {"Loc": [], "C": [], "VE": []}
    for p in PLACES:
        base_c, base_v = rng.uniform(-math.pi, math.pi, 3), rng.uniform(-math.pi, math.pi, 5)
        for _ in range(4):
            rows["Loc"].append(p)
            rows["C"].append(np.mod(base_c + rng.normal(0, 0.08, 3) + math.pi, 2 * math.pi)
                             - math.pi)
            rows["VE"].append(np.mod(base_v + rng.normal(0, 0.08, 5) + math.pi, 2 * math.pi)
                              - math.pi)
    return rows


def test_fused_posterior_equals_direct_computation() -> None:
    rng = np.random.default_rng(4)
    rows = _training(rng)
    cost = CostModel.plain()
    references = [Fingerprint.from_string(s) for s in STRINGS]
    program = fusion(PLACES, alignment_likelihood(references, cost), fingerprint_encoder(cost),
                     features=("C", "VE"), k=2).identify(rows)
    question = program.ask("Loc", known=["C", "VE", "Fp"])
    observed = Fingerprint.from_string("vncvnncvBnvv")  # a rotated, damaged second place
    sample = {"C": rows["C"][5], "VE": rows["VE"][1], "Fp": observed}
    d = question(sample)

    ga, _ = best_rotation(observed, references, cost)  # the numba kernel: an independent path
    log_post = -np.log1p(np.asarray(ga))
    for i, p in enumerate(PLACES):
        for f in ("C", "VE"):
            mine = [a for a, loc in zip(rows[f], rows["Loc"], strict=True) if loc == p]
            fit = fit_mixture(np.concatenate(mine), 2)
            log_post[i] += float(np.sum(mixture_logpdf(sample[f], fit.weights, fit.means,
                                                       fit.sigmas)))
    expected = np.exp(log_post - log_post.max())
    np.testing.assert_allclose(d.probs, expected / expected.sum(), rtol=1e-6, atol=1e-12)


def test_fingerprint_term_alone_is_one_over_ga_plus_one() -> None:
    cost = CostModel.plain()
    references = [Fingerprint.from_string(s) for s in STRINGS]
    program = fusion(PLACES, alignment_likelihood(references, cost), fingerprint_encoder(cost),
                     features=())
    observed = Fingerprint.from_string("fvBccEnvcIvv")
    d = program.ask("Loc", known="Fp")({"Fp": observed})
    ga, _ = best_rotation(observed, references, cost)
    expected = 1.0 / (1.0 + np.asarray(ga))
    np.testing.assert_allclose(d.probs, expected / expected.sum(), rtol=1e-9)
    assert d.argmax() == "kitchen"
