"""Exact questions on alarm: a compiled bayesprog question against pgmpy's
VariableElimination, measured in the same run.

The question is P(LVFAILURE | HISTORY, CVP, PCWP, BP, HRBP), Known values forward-sampled
from the network.  One row: pgmpy's ``query`` per question against one call of the
already-compiled question (Known labels in, Distribution out), median over rows and
repeats.  Batch: ``question.batch`` on 10,000 rows (label encoding included) per row,
against pgmpy per question.  Every answer compared is checked against pgmpy first.  The
ratios are the last lines.

    python benchmarks/engine.py [--repeats 5] [--rows 10000]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import jax
import numpy as np
from timing import median_time

import bayesprog as bp

SEARCHED = ["LVFAILURE"]
KNOWN = ["HISTORY", "CVP", "PCWP", "BP", "HRBP"]
BIF = Path(__file__).resolve().parents[2] / "shared" / "data" / "bif" / "alarm.bif"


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
    return {n: [program.variable(n).values[i] for i in index[n]] for n in index}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rows", type=int, default=10_000)
    parser.add_argument("--single", type=int, default=50, help="rows timed one by one")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    warnings.filterwarnings("ignore", category=FutureWarning)
    from pgmpy.inference import VariableElimination
    from pgmpy.readwrite import BIFReader

    model = BIFReader(str(BIF)).get_model()
    program = bp.from_pgmpy(model)
    ve = VariableElimination(model)
    rng = np.random.default_rng(0)
    data = forward_sample(program, rng, args.rows)
    rows = [{k: data[k][i] for k in KNOWN} for i in range(args.single)]

    start = time.perf_counter()
    question = program.ask(SEARCHED, KNOWN)
    question(rows[0])
    compile_s = time.perf_counter() - start
    values = program.variable(SEARCHED[0]).values

    def pgmpy_answer(evidence):
        f = ve.query(SEARCHED, evidence=evidence, joint=True, show_progress=False)
        return np.array([f.get_value(**{SEARCHED[0]: v}) for v in values])

    for ev in rows[:10]:
        assert np.max(np.abs(question(ev).probs - pgmpy_answer(ev))) < 1e-9

    def pgmpy_all():
        for ev in rows:
            ve.query(SEARCHED, evidence=ev, joint=True, show_progress=False)

    def ours_all():
        for ev in rows:
            question(ev)

    columns = {k: data[k] for k in KNOWN}
    batch = question.batch(columns)  # compiles the vmapped function
    for i in range(0, args.rows, max(1, args.rows // 10)):
        ev = {k: data[k][i] for k in KNOWN}
        assert np.max(np.abs(batch.probs[i] - pgmpy_answer(ev))) < 1e-9

    t_pgmpy = median_time(pgmpy_all, args.repeats) / len(rows)
    t_ours = median_time(ours_all, args.repeats) / len(rows)
    t_batch = median_time(lambda: question.batch(columns), args.repeats) / args.rows
    encoded, _ = question.encode_known_many(columns)
    t_core = median_time(
        lambda: jax.block_until_ready(question._batch(question.thetas, encoded)), args.repeats
    ) / args.rows

    print(f"alarm, {' '.join(SEARCHED)} | {' '.join(KNOWN)}; {len(question.plan.terms)} active "
          f"terms, {len(question.plan.free)} free variables")
    print(f"compile (plan + trace + XLA) and first call: {compile_s * 1e3:.0f} ms")
    print(f"pgmpy VariableElimination per question:  {t_pgmpy * 1e6:9.1f} us")
    print(f"bayesprog compiled question, one row:     {t_ours * 1e6:9.1f} us")
    print(f"bayesprog batch of {args.rows} rows, per row:  {t_batch * 1e6:9.3f} us "
          f"(of which the compiled function {t_core * 1e6:.3f} us)")
    print(f"ratio single question pgmpy/bayesprog: {t_pgmpy / t_ours:.1f}")
    print(f"ratio per row pgmpy/bayesprog batch: {t_pgmpy / t_batch:.0f}")


if __name__ == "__main__":
    main()
