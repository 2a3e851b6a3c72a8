"""Best-rotation global alignment: ours (numba, JAX) against parasail and Biopython.

One observed fingerprint of length 40 against 2,000 stored ones of length 40, every one of
the 40 rotations of the observation: 80,000 global alignments with the Fig. 4.9 costs
(match 0, mismatch 1, occlusion 0.6).  parasail takes integer scores, so it runs the same
problem scaled by 10 (mismatch −10, linear gap 6 with open = extend = 6) with its scan
kernel ``nw_scan_profile_16`` (its striped kernels are wrong when open equals extend), one
profile per rotation, called in a Python loop; it folds case, so the 20 symbols reach it
as 20 upper-case letters.  Biopython's PairwiseAligner runs a subset and is scaled to
alignments per second.  JAX runs in float64 like the numba kernel.  Every peer's
best-rotation costs are checked against ours before any time is reported.  Medians of
repeats; ratios are the last lines (numba with all its threads, 2 on the reference machine).

    python benchmarks/alignment.py [--repeats 5]
"""

from __future__ import annotations

import argparse

import jax
import numba
import numpy as np
import parasail
from Bio import Align
from Bio.Align import substitution_matrices
from timing import median_time

from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import best_rotation, encode_references, top_k
from fingerprint_slam.fingerprint import SYMBOLS

LENGTH = 40
N_REFERENCES = 2000
BIOPYTHON_SUBSET = 100  # references; × 40 rotations = 4,000 alignments
SCALE = 10  # parasail works in integers: costs × 10


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    repeats = parser.parse_args().repeats
    jax.config.update("jax_enable_x64", True)  # float64 everywhere, as in the numba kernel

    rng = np.random.default_rng(0)
    alphabet = "".join(SYMBOLS)
    observed_text = "".join(rng.choice(list(alphabet), LENGTH))
    ref_texts = ["".join(rng.choice(list(alphabet), LENGTH)) for _ in range(N_REFERENCES)]
    rotations = [observed_text[r:] + observed_text[:r] for r in range(LENGTH)]
    n_alignments = LENGTH * N_REFERENCES

    cost = CostModel.plain(gap=0.6, mismatch=1.0)
    observed = Fingerprint.from_string(observed_text)
    references = encode_references([Fingerprint.from_string(t) for t in ref_texts], cost)

    # --- ours ------------------------------------------------------------------------
    ours, _ = best_rotation(observed, references, cost, backend="numba")  # compiles / loads
    t_numba = median_time(lambda: best_rotation(observed, references, cost, backend="numba"),
                          repeats)  # fmt: skip
    ours_jax, _ = best_rotation(observed, references, cost, backend="jax")  # compiles
    t_jax = median_time(lambda: best_rotation(observed, references, cost, backend="jax"),
                        max(3, repeats // 2))  # fmt: skip
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    t_numba_1 = median_time(
        lambda: best_rotation(observed, references, cost, backend="numba"), repeats
    )
    numba.set_num_threads(threads)

    # top_k: on the random references the lower bound prunes little; with 20 noisy copies
    # of the observed place among them (a map that contains it) it prunes most
    t_top = {}
    near = [observed_text[7:] + observed_text[:7]] * 20
    planted = [Fingerprint.from_string(t) for t in ref_texts[:-20]] + [
        Fingerprint.from_string(t[:k] + "n" + t[k + 1 :]) for k, t in enumerate(near)
    ]
    for label, refs in (
        ("random", references),
        ("20 near copies", encode_references(planted, cost)),
    ):
        for prune in (False, True):
            top_k(observed, refs, 10, cost, prune=prune)
            t_top[label, prune] = median_time(
                lambda refs=refs, prune=prune: top_k(observed, refs, 10, cost, prune=prune),
                repeats,
            )

    # --- parasail --------------------------------------------------------------------
    # parasail folds case ('c' would match the hue 'C'): give it 20 upper-case letters
    letters = "ABCDEFGHIJKLMNOPQRST"
    to_parasail = str.maketrans(alphabet, letters)
    p_rotations = [r.translate(to_parasail) for r in rotations]
    p_refs = [t.translate(to_parasail) for t in ref_texts]
    matrix = parasail.matrix_create(letters, 0, -SCALE)
    gap = round(0.6 * SCALE)

    def run_parasail() -> np.ndarray:
        best = np.full(N_REFERENCES, -np.inf)
        for rotated in p_rotations:
            profile = parasail.profile_create_16(rotated, matrix)
            scores = [parasail.nw_scan_profile_16(profile, t, gap, gap).score for t in p_refs]
            best = np.maximum(best, scores)
        return best

    parasail_costs = -run_parasail() / SCALE
    t_parasail = median_time(run_parasail, max(3, repeats // 2))

    # --- Biopython -------------------------------------------------------------------
    aligner = Align.PairwiseAligner(
        mode="global",
        substitution_matrix=substitution_matrices.Array(alphabet, 2, data=-cost.matrix()),
        open_gap_score=-0.6,
        extend_gap_score=-0.6,
    )
    subset = ref_texts[:BIOPYTHON_SUBSET]

    def run_biopython() -> np.ndarray:
        return np.array([max(aligner.score(q, t) for q in rotations) for t in subset])

    bio_costs = -run_biopython()
    t_bio = median_time(run_biopython, 3) * N_REFERENCES / BIOPYTHON_SUBSET

    # --- exactness before speed ------------------------------------------------------
    err_jax = np.abs(ours_jax - ours).max()
    err_parasail = np.abs(parasail_costs - ours).max()
    err_bio = np.abs(bio_costs - ours[:BIOPYTHON_SUBSET]).max()
    assert max(err_jax, err_parasail, err_bio) < 1e-6, (err_jax, err_parasail, err_bio)

    seconds = {
        "ours numba best_rotation": t_numba,
        "ours numba best_rotation, 1 thread": t_numba_1,
        "ours jax best_rotation": t_jax,
        "parasail nw_scan_profile_16": t_parasail,
        f"biopython PairwiseAligner (scaled from {BIOPYTHON_SUBSET} refs)": t_bio,
    }
    rate = {name: n_alignments / t for name, t in seconds.items()}
    print(f"backend {jax.default_backend()}, numba threads {threads}")
    print(
        f"1 observed x {N_REFERENCES} references of length {LENGTH}, all {LENGTH} rotations "
        f"= {n_alignments} alignments; medians of {repeats} repeats"
    )
    print(
        f"max |cost - ours|: jax {err_jax:.1e}, parasail {err_parasail:.1e}, "
        f"biopython {err_bio:.1e}"
    )
    for name, t in seconds.items():
        print(f"{name:52s} {t * 1e3:9.2f} ms {rate[name]:14,.0f} alignments/s")
    for (label, prune), t in t_top.items():
        name = f"ours numba top_k(k=10), {label}, prune={prune}"
        print(f"{name:52s} {t * 1e3:9.2f} ms")
    numba_rate, _, jax_rate, parasail_rate, bio_rate = rate.values()
    print(f"ratio numba / parasail:  {numba_rate / parasail_rate:.2f}")
    print(f"ratio numba / biopython: {numba_rate / bio_rate:.2f}")
    print(f"ratio jax / parasail:    {jax_rate / parasail_rate:.2f}")


if __name__ == "__main__":
    main()
