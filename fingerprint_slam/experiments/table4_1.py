"""Table 4.1 of the thesis: Bayesian localization of synthetic places by angle mixtures.

Protocol (thesis §4.3.1.6.1): ten synthetic places, each with N vertical-edge bearings
drawn uniformly on the circle; four observations of each place, every bearing disturbed by
Gaussian noise of 5°; one mixture of k Gaussians in angle space fitted by EM to the four
observations of each place (the Fig. 4.4 program with VE only); the 40 observations are
then classified by P(Loc | VE).  A classification is right when the true place has the
highest posterior; the rank is 1 + the number of places scoring higher.  The thesis
classifies the 40 training observations themselves; we report that figure, repeated over
``trials`` independent sets of places, and also the rate on four fresh observations per
place (held out), which the thesis does not give.
"""

from __future__ import annotations

import math

import numpy as np
from tqdm.auto import tqdm

from fingerprint_slam.experiments.report import ResultTable
from programs.localization import localization

__all__ = ["THESIS_RANGES", "classify", "observe", "run", "synthetic_places"]

#: what the thesis reports for Table 4.1 (its text gives ranges over N ∈ {5 … 35})
THESIS_RANGES = {3: (0.815, 0.995), 5: (0.985, 1.0)}

KS = (3, 4, 5)
NS = (5, 10, 15, 20, 25, 30, 35)


def synthetic_places(rng: np.random.Generator, places: int, n: int) -> np.ndarray:
    """The true bearings (radians) of n features at each of ``places`` random places."""
    return rng.uniform(-math.pi, math.pi, (places, n))


def observe(
    rng: np.random.Generator, base: np.ndarray, observations: int, noise_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """``observations`` views of every place of ``base``, each bearing disturbed by Gaussian
    noise of ``noise_deg`` degrees.  Returns labels (places·observations,) and bearings
    (places·observations, n) in radians."""
    places, n = base.shape
    views = base[:, None, :] + rng.normal(0.0, math.radians(noise_deg), (places, observations, n))
    views = np.mod(views + math.pi, 2 * math.pi) - math.pi
    labels = np.repeat(np.arange(places), observations)
    return labels, views.reshape(places * observations, n)


def classify(
    train_labels: np.ndarray, train: np.ndarray, test: np.ndarray, places: int, k: int
) -> np.ndarray:
    """P(Loc | VE) for each row of ``test`` with the Fig. 4.4 program identified on ``train``."""
    names = [f"place{i}" for i in range(places)]
    program = localization(names, features=("VE",), k=k).identify(
        {"Loc": [names[i] for i in train_labels], "VE": list(train)}
    )
    question = program.ask("Loc", known="VE")
    return question.batch({"VE": list(test)}).probs


def _score(probs: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    truth = probs[np.arange(len(labels)), labels]
    ranks = 1 + np.sum(probs > truth[:, None], axis=1)
    return float(np.mean(ranks == 1)), float(np.mean(ranks))


def run(seed: int = 0, quick: bool = False, trials: int | None = None) -> ResultTable:
    """Reproduce Table 4.1 (``quick``: k ∈ {3, 5}, N ∈ {5, 25}, one trial)."""
    ks = (3, 5) if quick else KS
    ns = (5, 25) if quick else NS
    trials = trials or (1 if quick else 5)
    places, views, noise = 10, 4, 5.0
    rng = np.random.default_rng(seed)
    right = {(k, n): [] for k in ks for n in ns}
    rank = {(k, n): [] for k in ks for n in ns}
    held = {(k, n): [] for k in ks for n in ns}
    bar = tqdm(total=trials * len(ns) * len(ks), desc="table4.1", leave=False)
    for _ in range(trials):
        for n in ns:
            base = synthetic_places(rng, places, n)
            labels, train = observe(rng, base, views, noise)
            _, fresh = observe(rng, base, views, noise)
            for k in ks:
                probs = classify(labels, train, np.concatenate([train, fresh]), places, k)
                r, m = _score(probs[: len(labels)], labels)
                h, _ = _score(probs[len(labels):], labels)
                right[(k, n)].append(r)
                rank[(k, n)].append(m)
                held[(k, n)].append(h)
                bar.update()
    bar.close()
    rows = []
    for k in ks:
        lo, hi = THESIS_RANGES.get(k, (math.nan, math.nan))
        thesis = f"{100 * lo:.1f}–{100 * hi:.1f} %" if k in THESIS_RANGES else "–"
        for n in ns:
            rows.append((k, n, float(100 * np.mean(right[(k, n)])), float(np.mean(rank[(k, n)])),
                         float(100 * np.mean(held[(k, n)])), thesis))
    rates = {str(k): {str(n): float(np.mean(right[(k, n)])) for n in ns} for k in ks}
    held_out = {str(k): {str(n): float(np.mean(held[(k, n)])) for n in ns} for k in ks}
    mean_rank = {str(k): {str(n): float(np.mean(rank[(k, n)])) for n in ns} for k in ks}
    protocol = (
        f"{places} synthetic places, N vertical-edge bearings each, {views} observations per "
        f"place with {noise:g}° Gaussian noise, k-component angle mixtures fitted by EM, "
        f"classification by P(Loc | VE) of the Fig. 4.4 program; {trials} independent trial(s) "
        f"of {places * views} observations per cell; seed {seed}."
    )
    def plot():
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
        for k in ks:
            a.plot(ns, [100 * rates[str(k)][str(n)] for n in ns], marker="o", label=f"k = {k}")
            b.plot(ns, [mean_rank[str(k)][str(n)] for n in ns], marker="o", label=f"k = {k}")
        a.set(xlabel="N (feature occurrences)", ylabel="right classifications (%)")
        b.set(xlabel="N (feature occurrences)", ylabel="mean rank")
        a.legend()
        fig.tight_layout()
        return fig

    return ResultTable(
        name="table4.1",
        title="Table 4.1 — Bayesian localization with angle mixtures (synthetic places)",
        header=("k", "N", "right % (training views, thesis protocol)", "mean rank",
                "right % (held-out views)", "thesis (range over N)"),
        rows=tuple(rows),
        protocol=protocol,
        headline={"rates": rates, "mean_rank": mean_rank, "held_out_rates": held_out,
                  "thesis_ranges": {str(k): list(v) for k, v in THESIS_RANGES.items()}},
        plot=plot,
    )
