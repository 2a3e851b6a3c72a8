"""The engine against its peers, measured in the same run: loading, first and compiled
answers, batches, identification.  Every answer or parameter compared is checked against
the peer (or a plain reference) first; every time is a median of several runs; the ratios
are the last lines, one per acceptance check, with whether it holds.

- ``import bayesprog`` in a fresh interpreter (limit 0.5 s).
- ``read_bif`` of the bnlearn networks (pgmpy's bundled files and ../shared/data/bif)
  against pgmpy's ``BIFReader`` (alarm, munin), limit 1 s on munin.
- Questions P(S | 5 Known) with Known values forward-sampled from the network (alarm:
  P(LVFAILURE | HISTORY CVP PCWP BP HRBP); the others: six variables drawn with a seeded
  generator, the first Searched): the *first answer* of a new question (planning included:
  the program's caches are emptied before each run) and the *compiled single row*
  (``Question.compile``, one call per row, labels in, Distribution out), against one
  ``VariableElimination.query`` of pgmpy (its VariableElimination built once, outside the
  timing) for the same evidence, the two called alternately.
- alarm batch: ``question.batch`` on 10,000 rows per row, against pgmpy per question.
- EM: ``AngleMixture(k=8)`` identification on 100,000 angles (30 iterations, tol = 0)
  against a plain numpy EM written from eq. 4.12–4.14 with the erf normalisation of eq. 4.7.
- Identification of alarm's 37 tables (maximum likelihood, alpha = 0) from a 100,000-row
  DataFrame sampled from alarm against pgmpy's ``MaximumLikelihoodEstimator``; Gaussian
  identification of 37 root Gaussians against pgmpy's ``LinearGaussianMLE`` (std "mle"),
  and of 37 Gaussians given a discrete parent (no pgmpy counterpart) against a pandas
  groupby.

    python benchmarks/engine.py [--repeats 5] [--rows 10000] [--quick]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script lives in, not an installed copy

import jax  # noqa: E402
import numpy as np  # noqa: E402
from timing import median_time  # noqa: E402

import bayesprog as bp  # noqa: E402

SHARED_BIF = ROOT.parent / "shared" / "data" / "bif"
SEARCHED = ["LVFAILURE"]
KNOWN = ["HISTORY", "CVP", "PCWP", "BP", "HRBP"]
BIF = SHARED_BIF / "alarm.bif"
FIRST_ANSWER = ["asia", "alarm", "hailfinder", "win95pts", "munin", "barley", "mildew", "link",
                "pigs"]
ACCEPT_FIRST = ["asia", "alarm", "hailfinder", "win95pts", "munin"]
ACCEPT_JIT = ["asia", "alarm", "hailfinder", "win95pts", "munin", "barley"]
TOLERANCE = 1e-9

RATIOS: list[str] = []


def ratio(label: str, value: float, holds: bool | None = None, rule: str = "") -> None:
    """Record a ratio line (printed last); ``holds`` for an acceptance check."""
    verdict = "" if holds is None else f"  [{rule}: {'holds' if holds else 'FAILS'}]"
    RATIOS.append(f"ratio {label}: {value:.2f}{verdict}")


def interleaved(ours, theirs, repeats: int) -> tuple[float, float]:
    """Median times of two functions called alternately (ours first, then theirs), with
    Python's garbage collector paused during the calls as ``timeit`` does."""
    a, b = [], []
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            ours()
            a.append(time.perf_counter() - start)
            start = time.perf_counter()
            theirs()
            b.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return float(np.median(a)), float(np.median(b))


def network_path(name: str) -> Path:
    shared = SHARED_BIF / f"{name}.bif"
    if shared.exists():
        return shared
    import pgmpy

    return Path(pgmpy.__file__).parent / "utils" / "example_models" / f"{name}.bif.gz"


def forward_sample(program: bp.Program, rng: np.random.Generator, rows: int) -> dict:
    """Ancestral samples (labels) from the program's own tables."""
    index: dict[str, np.ndarray] = {}
    for t in program.term_order:
        info = program.term_info(t)
        table = np.exp(np.asarray(program.params[t]["theta"]["log_probs"]))
        left = info.left[0]
        if info.right:
            columns = table[(slice(None), *(index[r.name] for r in info.right))]  # (n, rows)
        else:
            columns = np.repeat(table[:, None], rows, axis=1)
        cdf = np.cumsum(columns, axis=0)
        u = rng.random(rows) * cdf[-1]
        index[left.name] = np.minimum((cdf < u).sum(axis=0), left.size - 1)
    values = {n: np.asarray(program.variable(n).values, dtype=object) for n in index}
    return {n: values[n][index[n]].tolist() for n in index}


def pgmpy_reader(path: Path):
    import gzip

    from pgmpy.readwrite import BIFReader

    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        return BIFReader(string=f.read())


def pgmpy_answer(ve, searched: list[str], values: tuple, evidence: dict) -> np.ndarray:
    f = ve.query(searched, evidence=evidence, joint=True, show_progress=False)
    return np.array([f.get_value(**{searched[0]: v}) for v in values])


# -- import and loading -------------------------------------------------------------------


def bench_import(repeats: int) -> None:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import bayesprog"], cwd=ROOT, check=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
        times.append(time.perf_counter() - start)
    interpreter = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        interpreter.append(time.perf_counter() - start)
    t, t0 = float(np.median(times)), float(np.median(interpreter))
    print(f"import bayesprog in a fresh process: {t:.3f} s (a bare interpreter: {t0:.3f} s)")
    ratio("import limit 0.5 s / import bayesprog", 0.5 / t, t <= 0.5, "import <= 0.5 s")


def bench_read_bif(repeats: int, quick: bool) -> None:
    names = ["alarm", "munin"] if quick else [
        "asia", "alarm", "hailfinder", "win95pts", "pigs", "link", "munin", "barley", "mildew",
        "diabetes"]
    print("\nread_bif (median of runs):")
    for name in names:
        path = network_path(name)
        ours = median_time(lambda p=path: bp.read_bif(p), repeats)
        line = f"  {name:10s} bayesprog {ours * 1e3:8.1f} ms"
        if name in ("alarm", "munin"):
            program = bp.read_bif(path)
            reader = pgmpy_reader(path)
            for term in program.terms:  # the same CPDs, to the last bit
                (child,) = term.left
                theirs = np.asarray(reader.variable_cpds[child], dtype=float)
                assert np.array_equal(np.asarray(term.form.probs).reshape(theirs.shape), theirs)
            theirs_t = median_time(lambda p=path: pgmpy_reader(p).get_model(),
                                   max(1, repeats // 2 if name == "munin" else repeats))
            line += f"   pgmpy BIFReader {theirs_t * 1e3:8.1f} ms"
            ratio(f"read_bif pgmpy/bayesprog, {name}", theirs_t / ours)
        if name == "munin":
            ratio("read_bif limit 1 s / bayesprog, munin", 1.0 / ours, ours <= 1.0,
                  "munin read_bif <= 1 s")
        print(line)


# -- questions ----------------------------------------------------------------------------


def _question_of(name: str, program: bp.Program) -> tuple[list[str], list[str]]:
    if name == "alarm":
        return SEARCHED, KNOWN
    names = [v.name for v in program.variables]
    chosen = [str(c) for c in np.random.default_rng(0).choice(names, 6, replace=False)]
    return chosen[:1], chosen[1:]


def bench_questions(repeats: int, quick: bool, names: list[str] | None = None,
                    compiled: bool = True) -> None:
    from pgmpy.inference import VariableElimination

    names = names or (ACCEPT_JIT if quick else FIRST_ANSWER)
    print("\nquestions P(S | 5 Known), medians (pgmpy: VariableElimination.query):")
    for name in names:
        program = bp.read_bif(network_path(name))
        model = bp.to_pgmpy(program)
        ve = VariableElimination(model)
        searched, known = _question_of(name, program)
        data = forward_sample(program, np.random.default_rng(1), 60)
        rows = [{k: data[k][i] for k in known} for i in range(60)]
        values = program.variable(searched[0]).values

        def first(program=program, searched=searched, known=known, row=rows[0]):
            program._plans.clear()
            program._cache.clear()
            return program.ask(searched, known)(row)

        d = first()
        assert np.max(np.abs(d.probs - pgmpy_answer(ve, searched, values, rows[0]))) < TOLERANCE
        # Interleaved, so that both see the same load of the shared machine; five times
        # the repeats (a run takes milliseconds).
        t_first, t_pgmpy = interleaved(
            first, lambda ve=ve, s=searched, r=rows[0]: ve.query(
                s, evidence=r, joint=True, show_progress=False), 5 * repeats)
        q = program.ask(searched, known)
        line = (f"  {name:10s} {len(q.plan.relevant):3d} of {len(program.terms):4d} terms: "
                f"first answer {t_first * 1e3:7.2f} ms, pgmpy {t_pgmpy * 1e3:7.2f} ms")
        accept = name in ACCEPT_FIRST
        ratio(f"first answer pgmpy/bayesprog, {name}", t_pgmpy / t_first,
              (t_first <= t_pgmpy) if accept else None, "first answer <= pgmpy" if accept
              else "")
        if compiled and name in ACCEPT_JIT:
            start = time.perf_counter()
            q.compile(rows[0])
            t_compile = time.perf_counter() - start
            n_check = 10
            for row in rows[:n_check]:
                got = q(row).probs
                assert np.max(np.abs(got - pgmpy_answer(ve, searched, values, row))) < TOLERANCE
            few = rows[:15]
            t_jit, t_ve = interleaved(
                lambda q=q, few=few: [q(r) for r in few],
                lambda ve=ve, s=searched, few=few: [
                    ve.query(s, evidence=r, joint=True, show_progress=False) for r in few],
                repeats)
            t_jit, t_ve = t_jit / len(few), t_ve / len(few)
            line += (f"; compiled (XLA {t_compile:.1f} s) one row {t_jit * 1e3:7.3f} ms, "
                     f"pgmpy {t_ve * 1e3:7.2f} ms")
            ratio(f"compiled single row pgmpy/bayesprog, {name}", t_ve / t_jit, t_jit <= t_ve,
                  "compiled row <= pgmpy")
        print(line)


def bench_batch(repeats: int, rows_n: int) -> None:
    from pgmpy.inference import VariableElimination

    program = bp.read_bif(BIF)
    ve = VariableElimination(bp.to_pgmpy(program))
    data = forward_sample(program, np.random.default_rng(0), rows_n)
    columns = {k: data[k] for k in KNOWN}
    question = program.ask(SEARCHED, KNOWN).compile()
    batch = question.batch(columns)  # compiles the vmapped function
    values = program.variable(SEARCHED[0]).values
    for i in range(0, rows_n, max(1, rows_n // 10)):
        ev = {k: data[k][i] for k in KNOWN}
        assert np.max(np.abs(batch.probs[i] - pgmpy_answer(ve, SEARCHED, values, ev))) < TOLERANCE
    rows = [{k: data[k][i] for k in KNOWN} for i in range(20)]
    t_pgmpy = median_time(lambda: [ve.query(SEARCHED, evidence=r, joint=True,
                                            show_progress=False) for r in rows],
                          repeats) / len(rows)
    t_batch = median_time(lambda: question.batch(columns), repeats) / rows_n
    encoded, _ = question.encode_known_many(columns)
    fn = question._jitted_batch()
    t_core = median_time(lambda: jax.block_until_ready(fn(question._thetas_device(), encoded)),
                         repeats) / rows_n
    print(f"\nalarm batch of {rows_n} rows: {t_batch * 1e6:.3f} us per row (of which the "
          f"compiled function {t_core * 1e6:.3f} us); pgmpy {t_pgmpy * 1e6:.1f} us per question")
    ratio("alarm batch per row pgmpy/bayesprog", t_pgmpy / t_batch)


# -- identification -----------------------------------------------------------------------


def numpy_em(x: np.ndarray, k: int, iters: int, means0: np.ndarray,
             min_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plain EM in angle space: E-step with the components p(x | μ, σ) = η(σ)
    exp(−dist_AS(μ, x)² / 2σ²), η(σ) = 1 / (√(2π) σ erf(π / (√2 σ))) (eq. 4.5, 4.7);
    M-step w = Σ r / n (eq. 4.12), μ ← μ + Σ r dist_AS(μ, x) / Σ r (eq. 4.13),
    σ² = Σ r dist_AS(μ, x)² / Σ r (eq. 4.14)."""
    from scipy.special import erf

    n = x.size
    mu = means0.copy()
    sigma = np.full(k, np.clip(math.pi / (2 * k), min_sigma, 2 * math.pi))
    w = np.full(k, 1.0 / k)
    for _ in range(iters):
        d = np.mod(x[:, None] - mu + math.pi, 2 * math.pi) - math.pi
        log_eta = (-0.5 * math.log(2 * math.pi) - np.log(sigma)
                   - np.log(erf(math.pi / (math.sqrt(2) * sigma))))
        lp = np.log(w) + log_eta - 0.5 * (d / sigma) ** 2
        r = np.exp(lp - lp.max(axis=1, keepdims=True))
        r /= r.sum(axis=1, keepdims=True)
        s = r.sum(axis=0)
        w = s / n
        mu = np.mod(mu + (r * d).sum(axis=0) / s + math.pi, 2 * math.pi) - math.pi
        d = np.mod(x[:, None] - mu + math.pi, 2 * math.pi) - math.pi
        sigma = np.clip(np.sqrt((r * d * d).sum(axis=0) / s), min_sigma, 2 * math.pi)
    return w, mu, sigma


def bench_em(repeats: int) -> None:
    from bayesprog.angles import _initial_means
    from bayesprog.forms._angle_em import fit_groups

    k, n, iters = 8, 100_000, 30
    rng = np.random.default_rng(0)
    centres = np.linspace(-math.pi, math.pi, k, endpoint=False) + 0.3
    x = np.mod(centres[rng.choice(k, n)] + rng.normal(0.0, 0.2, n) + math.pi,
               2 * math.pi) - math.pi
    feature = bp.Angle("F")
    form = bp.AngleMixture(k, max_iter=iters, tol=0.0)
    program = bp.Program([feature], [bp.P(feature, form=form)])
    data = {"F": x}
    theta = program.identify(data).params[0]["theta"]  # compiles the kernel
    fit = fit_groups([feature.encode_many(x)], k, max_iter=iters, tol=0.0,
                     min_sigma=form.min_sigma)
    assert int(fit.iterations[0]) == iters, "EM stopped early: compare equal work"
    ref = numpy_em(feature.encode_many(x), k, iters, _initial_means(feature.encode_many(x), k,
                                                                      None), form.min_sigma)
    for got, want in zip((theta["weights"], theta["means"], theta["sigmas"]), ref, strict=True):
        assert np.max(np.abs(np.asarray(got) - want)) < 1e-6
    t_ours = median_time(lambda: program.identify(data), repeats)
    t_numpy = median_time(lambda: numpy_em(x, k, iters, _initial_means(x, k, None),
                                           form.min_sigma), max(1, repeats // 2 + 1))
    print(f"\nEM, AngleMixture(k={k}) on {n:,} angles, {iters} iterations: identify "
          f"{t_ours * 1e3:.0f} ms ({t_ours / iters * 1e3:.1f} ms/iteration), plain numpy EM "
          f"{t_numpy * 1e3:.0f} ms ({t_numpy / iters * 1e3:.1f} ms/iteration)")
    ratio("EM numpy/bayesprog", t_numpy / t_ours, t_numpy / t_ours >= 3.0, "EM >= 3x numpy")


def bench_identification(repeats: int) -> None:
    import pandas as pd
    from pgmpy.estimators import MaximumLikelihoodEstimator
    from pgmpy.models import DiscreteBayesianNetwork, LinearGaussianBayesianNetwork
    from pgmpy.parameter_estimator import LinearGaussianMLE

    program = bp.read_bif(BIF)
    data = forward_sample(program, np.random.default_rng(0), 100_000)
    frame = pd.DataFrame(data)
    learn = bp.Program(program.variables, [bp.P(t.left, given=t.given, form=bp.Table(alpha=0))
                                           for t in program.terms])
    model = bp.to_pgmpy(program)

    def pgmpy_mle():
        m = DiscreteBayesianNetwork(model.edges())
        m.add_nodes_from(model.nodes())
        return MaximumLikelihoodEstimator(m, frame).get_parameters(n_jobs=1)

    learned = learn.identify(frame)
    cpds = {c.variable: c for c in pgmpy_mle()}
    for i, term in enumerate(learned.terms):
        (child,) = term.left
        cpd = cpds[child]
        ours = np.exp(np.asarray(learned.params[i]["theta"]["log_probs"]))
        names = [child, *term.given]
        theirs = np.asarray(cpd.values).reshape([len(cpd.state_names[v]) for v in cpd.variables])
        theirs = np.transpose(theirs, [list(cpd.variables).index(v) for v in names])
        for axis, v in enumerate(names):  # pgmpy orders states as it found them in the data
            order = [list(cpd.state_names[v]).index(s) for s in program.variable(v).values]
            theirs = np.take(theirs, order, axis=axis)
        assert np.max(np.abs(ours - theirs)) < 1e-12, child
    t_ours = median_time(lambda: learn.identify(frame), repeats)
    t_pgmpy = median_time(pgmpy_mle, max(1, repeats // 2 + 1))
    print(f"\nidentification of alarm's 37 tables from a 100,000-row DataFrame: bayesprog "
          f"{t_ours * 1e3:.0f} ms, pgmpy MaximumLikelihoodEstimator {t_pgmpy * 1e3:.0f} ms")
    ratio("table identification pgmpy MLE/bayesprog", t_pgmpy / t_ours, t_ours <= t_pgmpy,
          "tables >= pgmpy's speed")

    # Gaussians: a reading per alarm variable, R_v = index of v + N(0, 0.3²).
    rng = np.random.default_rng(1)
    codes = {v.name: np.asarray([v.index(s) for s in data[v.name]]) for v in program.variables}
    readings = {f"R_{n}": c + rng.normal(0.0, 0.3, c.size) for n, c in codes.items()}
    reals = [bp.Real(n) for n in readings]
    roots = bp.Program(reals, [bp.P(r, form=bp.Gaussian()) for r in reals])
    real_frame = pd.DataFrame(readings)
    fitted = roots.identify(real_frame)
    lg = LinearGaussianBayesianNetwork()
    lg.add_nodes_from(readings)

    def pgmpy_gaussian():
        return LinearGaussianMLE(std_estimator="mle").fit(lg, real_frame)

    cpd_of = {c.variable: c for c in pgmpy_gaussian().parameters_}
    for i, r in enumerate(reals):
        theta = fitted.params[i]["theta"]
        cpd = cpd_of[r.name]
        assert abs(float(theta["mean"]) - float(np.ravel(cpd.beta)[0])) < 1e-9
        assert abs(float(theta["std"]) - float(cpd.std)) < 1e-9
    t_ours = median_time(lambda: roots.identify(real_frame), repeats)
    t_pgmpy = median_time(pgmpy_gaussian, repeats)
    print(f"identification of 37 root Gaussians from 100,000 rows: bayesprog "
          f"{t_ours * 1e3:.1f} ms, pgmpy LinearGaussianMLE {t_pgmpy * 1e3:.1f} ms")
    ratio("root Gaussian identification pgmpy/bayesprog", t_pgmpy / t_ours, t_ours <= t_pgmpy,
          "Gaussians >= pgmpy's speed")

    conditional = bp.Program(
        [*program.variables, *reals],
        [bp.P(v, form=bp.Table()) for v in program.variables]
        + [bp.P(r, given=v, form=bp.Gaussian()) for r, v in zip(reals, program.variables,
                                                                 strict=True)],
    )
    both = pd.concat([frame, real_frame], axis=1)
    fitted = conditional.identify(both)

    def groupby():
        return {r: both.groupby(v.name)[r.name].agg(["mean", lambda s: s.std(ddof=0)])
                for r, v in zip(reals, program.variables, strict=True)}

    stats = groupby()
    for i, (r, v) in enumerate(zip(reals, program.variables, strict=True)):
        theta = fitted.params[len(program.variables) + i]["theta"]
        table = stats[r].reindex(list(v.values))
        assert np.max(np.abs(np.asarray(theta["mean"]) - table.iloc[:, 0].to_numpy())) < 1e-9
        assert np.max(np.abs(np.asarray(theta["std"]) - table.iloc[:, 1].to_numpy())) < 1e-9
    t_ours = median_time(lambda: conditional.identify(both), repeats)
    t_ref = median_time(groupby, repeats)
    print(f"identification of 37 tables and 37 Gaussians given a discrete parent: bayesprog "
          f"{t_ours * 1e3:.0f} ms, pandas groupby of the Gaussians alone {t_ref * 1e3:.0f} ms")
    ratio("conditional Gaussians (+ tables) pandas groupby/bayesprog", t_ref / t_ours)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rows", type=int, default=10_000)
    parser.add_argument("--quick", action="store_true", help="fewer networks")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    warnings.filterwarnings("ignore", category=FutureWarning)
    warnings.filterwarnings("ignore", category=UserWarning)
    bench_import(args.repeats)
    bench_read_bif(args.repeats, args.quick)
    bench_questions(args.repeats, args.quick)
    bench_batch(args.repeats, args.rows)
    bench_em(args.repeats)
    bench_identification(args.repeats)
    print()
    for line in RATIOS:
        print(line)


if __name__ == "__main__":
    main()
